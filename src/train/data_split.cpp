// The split of a run's motions into training and validation, by source file.
#include "motionspace/train/trainer.h"

#include <ATen/CPUGeneratorImpl.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <stdexcept>

namespace motionspace {

std::vector<int64_t> validation_split(const std::vector<std::string>& sources, double fraction, uint64_t seed) {
  std::vector<std::string> unique(sources.begin(), sources.end());
  std::sort(unique.begin(), unique.end());
  unique.erase(std::unique(unique.begin(), unique.end()), unique.end());
  auto gen = at::detail::createCPUGenerator(seed ^ 0x5eed5ULL);
  auto perm = torch::randperm(static_cast<int64_t>(unique.size()), gen, torch::kLong);
  const int64_t n_val = std::max<int64_t>(1, static_cast<int64_t>(std::llround(fraction * static_cast<double>(unique.size()))));
  std::set<std::string> val;
  for (int64_t i = 0; i < n_val && i < static_cast<int64_t>(unique.size()) - 1; ++i) val.insert(unique[static_cast<size_t>(perm[i].item<int64_t>())]);
  std::vector<int64_t> idx;
  for (size_t i = 0; i < sources.size(); ++i)
    if (val.count(sources[i])) idx.push_back(static_cast<int64_t>(i));
  return idx;
}

std::pair<AnchoredDataset, AnchoredDataset> split_by_source(const AnchoredDataset& data, const TrainConfig& config, BodyModelImpl& body) {
  const auto val = validation_split(data.sources, config.val_fraction, config.seed);
  std::vector<bool> is_val(static_cast<size_t>(data.size()), false);
  for (int64_t i : val) is_val[static_cast<size_t>(i)] = true;
  std::vector<int64_t> tr;
  for (int64_t i = 0; i < data.size(); ++i)
    if (!is_val[static_cast<size_t>(i)]) tr.push_back(i);
  if (tr.empty()) throw std::invalid_argument("train: no training motions left after the validation split");
  AnchoredDataset train_part = data.subset(tr);
  if (config.augment_mirror) train_part = concatenate(train_part, mirror_dataset(train_part, body));
  return {train_part, data.subset(val)};
}

}  // namespace motionspace

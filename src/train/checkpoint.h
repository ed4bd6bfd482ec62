#pragma once
/// @file checkpoint.h
/// Private to the trainer and the run folder (src/train/): where a run is, and the checkpoint
/// files (last.pt, best.pt, phase1_best.pt) that hold it with the model, the optimiser, GradNorm
/// and the random states.
#include <ATen/core/Generator.h>
#include <nlohmann/json.hpp>
#include <torch/optim/adam.h>
#include <torch/serialize.h>

#include <string>

#include "motionspace/train/distributed.h"
#include "motionspace/train/gradnorm.h"
#include "motionspace/train/trainer.h"

namespace motionspace::checkpoint {

/// Everything that defines where a run is: written to last.pt.
struct RunState {
  int phase = 1;           // 1 or 2; 3 = done
  int epoch = 0;           // completed epochs in the current phase
  int64_t step = 0;        // completed steps in the current epoch (resume mid-epoch)
  torch::Tensor permutation;  // of the current epoch
  double best_phase1 = 1e30, best_phase2 = 1e30;
  nlohmann::json log = nlohmann::json::array();
  double step_time[3] = {0, 0, 0}, gradnorm_time[3] = {0, 0, 0}, communication_time[3] = {0, 0, 0};
  int64_t steps[3] = {0, 0, 0};
};

/// Writes `path` (atomically, serialised in memory first) with the model, the optimiser, GradNorm,
/// the run state, the configuration and the random states.
void save_checkpoint(const std::string& path, CvaeImpl& model, torch::optim::Adam& optimizer, const GradNorm& gradnorm,
                     const RunState& st, const TrainConfig& config, at::Generator& shuffle_gen);
/// The checkpoint's metadata (the run state and the configuration as JSON).
/// @throws ParseError when it is corrupt or not a motionspace checkpoint
nlohmann::json read_meta(torch::serialize::InputArchive& a, const std::string& path);
/// Reads checkpoint `path` into `a`. @throws ParseError when it is missing or not a LibTorch archive
void load_archive(torch::serialize::InputArchive& a, const std::string& path);
/// Reads checkpoint `path` into `a`. In a data-parallel job rank 0 reads the file and sends its
/// bytes to the other ranks, which may run on machines without the run folder.
/// @return false when the file does not exist (on rank 0)
bool load_shared_archive(torch::serialize::InputArchive& a, const std::string& path, Communicator* comm);
/// Loads the model's parameters from the archive. @throws ParseError when they do not fit the model
void load_model_from(torch::serialize::InputArchive& a, CvaeImpl& model, const std::string& path);

}  // namespace motionspace::checkpoint

#include "motionspace/data/file_labels.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <sstream>
#include <vector>

namespace motionspace {
namespace {
std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, sep)) out.push_back(item);
  return out;
}
bool is_number(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
}
}  // namespace

FileLabels labels_from_file_name(const std::string& path) {
  std::string stem = std::filesystem::path(path).stem().string();
  FileLabels out;
  auto parts = split(stem, '_');
  // 1. Bandai: dataset-2_walk-turn-left_active_001.
  if (parts.size() == 4 && parts[0].rfind("dataset-", 0) == 0 && is_number(parts[3])) {
    out.label = parts[1];
    out.style = parts[2];
    out.take = parts[3];
    return out;
  }
  // 2. Generic: drop an AMASS "_poses" suffix and trailing numbers.
  if (!parts.empty() && parts.back() == "poses") parts.pop_back();
  std::vector<std::string> numbers;
  while (!parts.empty() && is_number(parts.back())) {
    numbers.insert(numbers.begin(), parts.back());
    parts.pop_back();
  }
  for (size_t i = 0; i < parts.size(); ++i) out.label += (i ? "_" : "") + parts[i];
  for (size_t i = 0; i < numbers.size(); ++i) out.take += (i ? "_" : "") + numbers[i];
  return out;
}

}  // namespace motionspace

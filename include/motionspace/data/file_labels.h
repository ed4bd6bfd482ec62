#pragma once
/// @file file_labels.h
/// Labels parsed from motion file names, shared by the BVH and AMASS importers.
#include <string>

namespace motionspace {

/// What a file name says about its content.
struct FileLabels {
  std::string label;  ///< action/content ("walk", "walk-turn-left", …); empty when unknown
  std::string style;  ///< performance style ("elderly", …); empty when unknown
  std::string take;   ///< take number as written ("001"); empty when unknown
};

/// Bandai Namco Research Motion Dataset names `dataset-<n>_<content>_<style>_<take>.bvh` give all
/// three; other names give the stem without an AMASS `_poses` suffix and without trailing numeric
/// `_NN` parts as the label ("walk_03.bvh" → "walk", "01_01_poses.npz" → ""), the numbers as take.
/// @param[in] path a file path (directories are ignored)
FileLabels labels_from_file_name(const std::string& path);

}  // namespace motionspace

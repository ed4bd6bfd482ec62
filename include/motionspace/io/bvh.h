#pragma once
/// @file bvh.h
/// Biovision Hierarchy (BVH) motion-capture files: a torch-free parser (so the fuzz target in
/// `tests/fuzz/` builds it alone) and its inverse, the writer.
///
/// Supported: any channel order and subset per joint (`Xposition Yposition Zposition Xrotation
/// Yrotation Zrotation`, in any order, at most one of each), position channels on any joint, End
/// Sites, any number of roots' descendants (one ROOT), `Frames:` and `Frame Time:`. Numbers may
/// be split over lines arbitrarily. Malformed input throws `ParseError` naming the file and the
/// line; the parser is iterative (no recursion, so deep hierarchies cannot overflow the stack)
/// and never allocates more than the text can hold.
#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace motionspace {

/// One channel of a BVH joint.
enum class BvhChannel : uint8_t { kXposition, kYposition, kZposition, kXrotation, kYrotation, kZrotation };

/// A joint (or End Site) of the hierarchy, in file order (parents before children).
struct BvhJoint {
  std::string name;                    ///< joint name; End Sites are named "<parent>_end"
  int parent = -1;                     ///< index into BvhFile::joints, −1 for the root
  std::array<double, 3> offset{};      ///< OFFSET, in file units
  std::vector<BvhChannel> channels;    ///< in file order (rotation order = this order)
  int first_channel = 0;               ///< column of the first channel in a frame
  bool end_site = false;               ///< an End Site (no channels)
};

/// A parsed BVH file.
struct BvhFile {
  std::string path;               ///< where it was read from (for messages)
  std::vector<BvhJoint> joints;   ///< hierarchy, parents first
  int num_channels = 0;           ///< C, values per frame
  int64_t num_frames = 0;         ///< T
  double frame_time = 0.0;        ///< seconds per frame
  std::vector<double> frames;     ///< [T*C] row-major motion data

  double fps() const { return 1.0 / frame_time; }
  /// Index of the joint named `name` (End Sites excluded), or −1.
  int find(const std::string& name) const;
  /// Names of the real joints (End Sites excluded), in file order.
  std::vector<std::string> joint_names() const;
};

/// Parses BVH text. @param[in] text the whole file @param[in] path used in error messages
/// @return the hierarchy and motion data @throws ParseError with the line number
BvhFile parse_bvh(std::string_view text, const std::string& path = "");

/// Reads and parses a BVH file. @throws ParseError (also when the file cannot be read)
BvhFile load_bvh(const std::string& path);

/// BVH text of `bvh`: the hierarchy indented by tabs, one frame per line, numbers with 6 decimals
/// (1 µm in metres, 10⁻⁶° in angles). `parse_bvh(format_bvh(b))` gives back `b` up to that
/// rounding. End Sites must follow their parent joint, as `parse_bvh` lists them.
/// @throws std::invalid_argument on an inconsistent file (parents after children, channel counts)
std::string format_bvh(const BvhFile& bvh);

/// Writes `format_bvh(bvh)` to `path` atomically.
void save_bvh(const std::string& path, const BvhFile& bvh);

}  // namespace motionspace

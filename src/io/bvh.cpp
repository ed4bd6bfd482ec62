#include "motionspace/io/bvh.h"

#include <charconv>
#include <cmath>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <tuple>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {
namespace {

constexpr int kMaxJoints = 10000;  // far beyond any rig; bounds memory on hostile input

/// Whitespace tokenizer that tracks line numbers.
class Tokenizer {
 public:
  Tokenizer(std::string_view text, const std::string& path) : text_(text), path_(path) {}

  /// Next token, or an empty view at the end.
  std::string_view next() {
    skip_space();
    const size_t b = pos_;
    token_line_ = line_;
    while (pos_ < text_.size() && !is_space(text_[pos_])) ++pos_;
    return text_.substr(b, pos_ - b);
  }
  /// Next token; throws when the text ends. `what` says what was expected.
  std::string_view expect_token(const char* what) {
    auto t = next();
    if (t.empty()) fail(std::string("unexpected end of file, expected ") + what);
    return t;
  }
  void expect(std::string_view keyword) {
    auto t = expect_token(std::string(keyword).c_str());
    if (t != keyword) fail("expected '" + std::string(keyword) + "', got '" + clip(t) + "'");
  }
  double number(const char* what) {
    auto t = expect_token(what);
    double v = 0;
    const char* b = t.data();
    const char* e = t.data() + t.size();
    if (*b == '+') ++b;  // from_chars does not take a leading '+'
    auto [p, ec] = std::from_chars(b, e, v);
    if (ec != std::errc() || p != e) fail(std::string("expected a number (") + what + "), got '" + clip(t) + "'");
    if (!std::isfinite(v)) fail(std::string("expected a finite number (") + what + "), got '" + clip(t) + "'");
    return v;
  }
  int64_t integer(const char* what, int64_t lo, int64_t hi) {
    auto t = expect_token(what);
    int64_t v = 0;
    auto [p, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
    if (ec != std::errc() || p != t.data() + t.size()) fail(std::string("expected an integer (") + what + "), got '" + clip(t) + "'");
    if (v < lo || v > hi) fail(std::string(what) + " must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + std::to_string(v));
    return v;
  }
  /// Rest of the current line (after the last token), trimmed: joint names may contain spaces.
  std::string_view rest_of_line() {
    while (pos_ < text_.size() && (text_[pos_] == ' ' || text_[pos_] == '\t')) ++pos_;
    const size_t b = pos_;
    while (pos_ < text_.size() && text_[pos_] != '\n' && text_[pos_] != '\r') ++pos_;
    auto s = text_.substr(b, pos_ - b);
    while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
    token_line_ = line_;
    return s;
  }
  bool at_end() {
    skip_space();
    return pos_ >= text_.size();
  }
  size_t remaining() const { return text_.size() - pos_; }
  [[noreturn]] void fail(const std::string& message) const {
    throw ParseError(path_, "line " + std::to_string(token_line_), message);
  }
  static std::string clip(std::string_view t) {
    std::string s(t.substr(0, 40));
    for (char& c : s)
      if (static_cast<unsigned char>(c) < 32 || static_cast<unsigned char>(c) > 126) c = '?';
    return t.size() > 40 ? s + "..." : s;
  }

 private:
  static bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v'; }
  void skip_space() {
    while (pos_ < text_.size() && is_space(text_[pos_])) {
      if (text_[pos_] == '\n') ++line_;
      ++pos_;
    }
  }
  std::string_view text_;
  const std::string& path_;
  size_t pos_ = 0;
  int64_t line_ = 1, token_line_ = 1;
};

BvhChannel parse_channel(Tokenizer& tok) {
  auto t = tok.expect_token("a channel name");
  static const std::pair<std::string_view, BvhChannel> kNames[] = {
      {"Xposition", BvhChannel::kXposition}, {"Yposition", BvhChannel::kYposition}, {"Zposition", BvhChannel::kZposition},
      {"Xrotation", BvhChannel::kXrotation}, {"Yrotation", BvhChannel::kYrotation}, {"Zrotation", BvhChannel::kZrotation}};
  for (const auto& [name, c] : kNames)
    if (t == name) return c;
  tok.fail("expected a channel name (Xposition … Zrotation), got '" + Tokenizer::clip(t) + "'");
}

/// The name after JOINT (to the end of the line); a '{' on the same line is taken too.
/// @return the name and whether the brace was on its line
std::pair<std::string, bool> parse_joint_name(Tokenizer& tok) {
  auto name = tok.rest_of_line();
  bool brace = false;
  if (!name.empty() && name.back() == '{') {  // "JOINT name {" on one line
    brace = true;
    name.remove_suffix(1);
    while (!name.empty() && (name.back() == ' ' || name.back() == '\t')) name.remove_suffix(1);
  }
  if (name.empty()) tok.fail("expected a joint name");
  return {std::string(name), brace};
}

/// CHANNELS n c₁ … cₙ of joint `j`, numbered on from the file's channels so far.
void parse_channels(Tokenizer& tok, BvhJoint& j, BvhFile& bvh) {
  tok.expect("CHANNELS");
  const auto n = tok.integer("channel count", 0, 6);
  bool seen[6] = {false, false, false, false, false, false};
  for (int64_t c = 0; c < n; ++c) {
    const auto ch = parse_channel(tok);
    if (seen[static_cast<int>(ch)]) tok.fail("channel listed twice in joint '" + Tokenizer::clip(j.name) + "'");
    seen[static_cast<int>(ch)] = true;
    j.channels.push_back(ch);
  }
  j.first_channel = bvh.num_channels;
  bvh.num_channels += static_cast<int>(n);
}

/// One ROOT, JOINT or End Site up to its OFFSET and CHANNELS, appended to `bvh` and opened.
/// @param[in,out] open the joints whose '{' is open
void begin_joint(Tokenizer& tok, BvhFile& bvh, std::vector<int>& open, bool end_site) {
  if (bvh.joints.size() >= static_cast<size_t>(kMaxJoints)) tok.fail("more than " + std::to_string(kMaxJoints) + " joints");
  BvhJoint j;
  j.end_site = end_site;
  j.parent = open.empty() ? -1 : open.back();
  bool brace = false;
  if (end_site) {
    auto site = tok.expect_token("'Site'");
    if (site != "Site") tok.fail("expected 'End Site', got 'End " + Tokenizer::clip(site) + "'");
    if (j.parent < 0) tok.fail("End Site outside a joint");
    j.name = bvh.joints[static_cast<size_t>(j.parent)].name + "_end";
  } else {
    std::tie(j.name, brace) = parse_joint_name(tok);
  }
  if (!brace) tok.expect("{");
  tok.expect("OFFSET");
  for (double& v : j.offset) v = tok.number("OFFSET value");
  if (!end_site) parse_channels(tok, j, bvh);
  if (j.parent >= 0 && bvh.joints[static_cast<size_t>(j.parent)].end_site) tok.fail("an End Site cannot have children");
  bvh.joints.push_back(std::move(j));
  open.push_back(static_cast<int>(bvh.joints.size() - 1));
}

/// HIERARCHY … up to MOTION: an explicit stack of open joints instead of recursion.
void parse_hierarchy(Tokenizer& tok, BvhFile& bvh) {
  tok.expect("HIERARCHY");
  tok.expect("ROOT");
  std::vector<int> open;
  begin_joint(tok, bvh, open, false);
  while (!open.empty()) {
    auto t = tok.expect_token("'JOINT', 'End Site' or '}'");
    if (t == "}") {
      open.pop_back();
    } else if (t == "JOINT") {
      if (bvh.joints[static_cast<size_t>(open.back())].end_site) tok.fail("an End Site cannot have children");
      begin_joint(tok, bvh, open, false);
    } else if (t == "End") {
      begin_joint(tok, bvh, open, true);
      tok.expect("}");
      open.pop_back();
    } else if (t == "ROOT") {
      tok.fail("a second ROOT inside the hierarchy (unbalanced braces?)");
    } else {
      tok.fail("expected 'JOINT', 'End Site' or '}', got '" + Tokenizer::clip(t) + "'");
    }
  }
  auto t = tok.expect_token("'MOTION'");
  if (t == "ROOT") tok.fail("files with several ROOT hierarchies are not supported");
  if (t != "MOTION") tok.fail("expected 'MOTION', got '" + Tokenizer::clip(t) + "'");
}

/// Frames:, Frame Time: and the T·C motion values.
void parse_motion(Tokenizer& tok, BvhFile& bvh) {
  tok.expect("Frames:");
  bvh.num_frames = tok.integer("frame count", 1, std::numeric_limits<int32_t>::max());
  tok.expect("Frame");
  tok.expect("Time:");
  bvh.frame_time = tok.number("frame time");
  if (!(bvh.frame_time > 0) || bvh.frame_time > 10) tok.fail("Frame Time must be in (0, 10] seconds, got " + std::to_string(bvh.frame_time));
  // Each number takes at least 2 bytes of text, which bounds the allocation.
  const int64_t C = bvh.num_channels, T = bvh.num_frames;
  if (C == 0) tok.fail("the hierarchy has no channels");
  const int64_t total = T * C;
  if (static_cast<uint64_t>(total) > tok.remaining() / 2 + 1)
    tok.fail("Frames: " + std::to_string(T) + " × " + std::to_string(C) + " channels, but the file is too short to hold them");
  bvh.frames.resize(static_cast<size_t>(total));
  for (int64_t t = 0; t < T; ++t) {
    for (int64_t c = 0; c < C; ++c) {
      if (tok.at_end())
        tok.fail("expected " + std::to_string(T) + " frames of " + std::to_string(C) + " values, the file ends in frame " + std::to_string(t + 1));
      bvh.frames[static_cast<size_t>(t * C + c)] = tok.number("motion value");
    }
  }
  if (!tok.at_end()) {
    tok.next();
    tok.fail("unexpected data after " + std::to_string(T) + " frames (Frames: too small?)");
  }
}

}  // namespace

int BvhFile::find(const std::string& name) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (!joints[i].end_site && joints[i].name == name) return static_cast<int>(i);
  return -1;
}

std::vector<std::string> BvhFile::joint_names() const {
  std::vector<std::string> out;
  for (const auto& j : joints)
    if (!j.end_site) out.push_back(j.name);
  return out;
}

BvhFile parse_bvh(std::string_view text, const std::string& path) {
  Tokenizer tok(text, path);
  BvhFile bvh;
  bvh.path = path;
  parse_hierarchy(tok, bvh);
  parse_motion(tok, bvh);
  return bvh;
}

BvhFile load_bvh(const std::string& path) { return parse_bvh(read_file(path), path); }

namespace {

constexpr const char* kChannelNames[] = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"};

/// What `format_bvh` needs of a file: one root first, parents before children, End Sites without
/// channels or children, the joints' channel columns in joint order, T·C frame values.
void check_writable(const BvhFile& bvh) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("format_bvh: " + what); };
  if (bvh.joints.empty() || bvh.joints[0].parent != -1) fail("the first joint must be the root (parent -1)");
  int column = 0;
  for (size_t j = 0; j < bvh.joints.size(); ++j) {
    const auto& joint = bvh.joints[j];
    if (j > 0 && (joint.parent < 0 || static_cast<size_t>(joint.parent) >= j))
      fail(fmt::format("joint {} ('{}'): parent {} must be an earlier joint", j, joint.name, joint.parent));
    if (j > 0 && bvh.joints[static_cast<size_t>(joint.parent)].end_site) fail(fmt::format("joint {} ('{}'): an End Site cannot have children", j, joint.name));
    if (joint.end_site && !joint.channels.empty()) fail(fmt::format("End Site {} ('{}') has channels", j, joint.name));
    if (!joint.end_site && joint.first_channel != column) fail(fmt::format("joint {} ('{}'): first channel {}, expected {}", j, joint.name, joint.first_channel, column));
    column += static_cast<int>(joint.channels.size());
  }
  if (column != bvh.num_channels) fail(fmt::format("the joints have {} channels, num_channels is {}", column, bvh.num_channels));
  if (bvh.num_frames < 1 || bvh.frames.size() != static_cast<size_t>(bvh.num_frames) * static_cast<size_t>(bvh.num_channels))
    fail(fmt::format("expected {} frames × {} channels of motion data, got {} values", bvh.num_frames, bvh.num_channels, bvh.frames.size()));
  if (!(bvh.frame_time > 0) || !std::isfinite(bvh.frame_time)) fail(fmt::format("frame time must be positive, got {}", bvh.frame_time));
}

/// The HIERARCHY section: the joints depth first, which must be their order in `bvh.joints`.
void format_hierarchy(const BvhFile& bvh, fmt::memory_buffer& out) {
  const size_t J = bvh.joints.size();
  std::vector<std::vector<size_t>> children(J);
  for (size_t j = 1; j < J; ++j) children[static_cast<size_t>(bvh.joints[j].parent)].push_back(j);
  struct Open {
    size_t joint, next_child;
  };
  std::vector<Open> open;
  size_t expected = 0;
  auto begin_joint = [&](size_t j) {
    if (j != expected++) throw std::invalid_argument(fmt::format("format_bvh: joint {} ('{}') is not in depth-first order", j, bvh.joints[j].name));
    const auto& joint = bvh.joints[j];
    const std::string indent(open.size(), '\t');
    const char* keyword = j == 0 ? "ROOT " : joint.end_site ? "End Site" : "JOINT ";
    fmt::format_to(std::back_inserter(out), "{}{}{}\n{}{{\n", indent, keyword, joint.end_site ? "" : joint.name, indent);
    fmt::format_to(std::back_inserter(out), "{}\tOFFSET {:.6f} {:.6f} {:.6f}\n", indent, joint.offset[0], joint.offset[1], joint.offset[2]);
    if (!joint.end_site) {
      fmt::format_to(std::back_inserter(out), "{}\tCHANNELS {}", indent, joint.channels.size());
      for (auto c : joint.channels) fmt::format_to(std::back_inserter(out), " {}", kChannelNames[static_cast<int>(c)]);
      fmt::format_to(std::back_inserter(out), "\n");
    }
    open.push_back({j, 0});
  };
  begin_joint(0);
  while (!open.empty()) {
    Open& top = open.back();
    if (top.next_child < children[top.joint].size()) {
      begin_joint(children[top.joint][top.next_child++]);
    } else {
      fmt::format_to(std::back_inserter(out), "{}}}\n", std::string(open.size() - 1, '\t'));
      open.pop_back();
    }
  }
  if (expected != J) throw std::invalid_argument(fmt::format("format_bvh: {} of {} joints are not reached from the root", J - expected, J));
}

}  // namespace

std::string format_bvh(const BvhFile& bvh) {
  check_writable(bvh);
  fmt::memory_buffer out;
  fmt::format_to(std::back_inserter(out), "HIERARCHY\n");
  format_hierarchy(bvh, out);
  fmt::format_to(std::back_inserter(out), "MOTION\nFrames: {}\nFrame Time: {:.9f}\n", bvh.num_frames, bvh.frame_time);
  const size_t C = static_cast<size_t>(bvh.num_channels);
  for (size_t t = 0; t < static_cast<size_t>(bvh.num_frames); ++t) {
    for (size_t c = 0; c < C; ++c) {
      const double v = bvh.frames[t * C + c];
      if (!std::isfinite(v)) throw std::invalid_argument(fmt::format("format_bvh: frame {} channel {} is {}", t, c, v));
      fmt::format_to(std::back_inserter(out), c == 0 ? "{:.6f}" : " {:.6f}", v);
    }
    out.push_back('\n');
  }
  return fmt::to_string(out);
}

void save_bvh(const std::string& path, const BvhFile& bvh) { write_file_atomically(path, format_bvh(bvh)); }

}  // namespace motionspace

#include "motionspace/io/bvh.h"

#include <charconv>
#include <cmath>
#include <limits>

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
  // 1. Hierarchy: an explicit stack of open joints instead of recursion.
  tok.expect("HIERARCHY");
  tok.expect("ROOT");
  std::vector<int> open;  // joints whose '{' is open
  auto begin_joint = [&](bool end_site) {
    if (bvh.joints.size() >= static_cast<size_t>(kMaxJoints)) tok.fail("more than " + std::to_string(kMaxJoints) + " joints");
    BvhJoint j;
    j.end_site = end_site;
    j.parent = open.empty() ? -1 : open.back();
    if (end_site) {
      auto site = tok.expect_token("'Site'");
      if (site != "Site") tok.fail("expected 'End Site', got 'End " + Tokenizer::clip(site) + "'");
      if (j.parent < 0) tok.fail("End Site outside a joint");
      j.name = bvh.joints[static_cast<size_t>(j.parent)].name + "_end";
    }
    bool brace = false;
    if (!end_site) {
      auto name = tok.rest_of_line();
      if (!name.empty() && name.back() == '{') {  // "JOINT name {" on one line
        brace = true;
        name.remove_suffix(1);
        while (!name.empty() && (name.back() == ' ' || name.back() == '\t')) name.remove_suffix(1);
      }
      if (name.empty()) tok.fail("expected a joint name");
      j.name = std::string(name);
    }
    if (!brace) tok.expect("{");
    tok.expect("OFFSET");
    for (double& v : j.offset) v = tok.number("OFFSET value");
    if (!end_site) {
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
    if (j.parent >= 0 && bvh.joints[static_cast<size_t>(j.parent)].end_site) tok.fail("an End Site cannot have children");
    bvh.joints.push_back(std::move(j));
    open.push_back(static_cast<int>(bvh.joints.size() - 1));
  };
  begin_joint(false);
  while (!open.empty()) {
    auto t = tok.expect_token("'JOINT', 'End Site' or '}'");
    if (t == "}") {
      open.pop_back();
    } else if (t == "JOINT") {
      if (bvh.joints[static_cast<size_t>(open.back())].end_site) tok.fail("an End Site cannot have children");
      begin_joint(false);
    } else if (t == "End") {
      begin_joint(true);
      tok.expect("}");
      open.pop_back();
    } else if (t == "ROOT") {
      tok.fail("a second ROOT inside the hierarchy (unbalanced braces?)");
    } else {
      tok.fail("expected 'JOINT', 'End Site' or '}', got '" + Tokenizer::clip(t) + "'");
    }
  }
  {
    auto t = tok.expect_token("'MOTION'");
    if (t == "ROOT") tok.fail("files with several ROOT hierarchies are not supported");
    if (t != "MOTION") tok.fail("expected 'MOTION', got '" + Tokenizer::clip(t) + "'");
  }
  // 2. Frame count and time.
  tok.expect("Frames:");
  bvh.num_frames = tok.integer("frame count", 1, std::numeric_limits<int32_t>::max());
  tok.expect("Frame");
  tok.expect("Time:");
  bvh.frame_time = tok.number("frame time");
  if (!(bvh.frame_time > 0) || bvh.frame_time > 10) tok.fail("Frame Time must be in (0, 10] seconds, got " + std::to_string(bvh.frame_time));
  // 3. Motion data: T·C numbers (each takes at least 2 bytes of text, which bounds the allocation).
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
  return bvh;
}

BvhFile load_bvh(const std::string& path) { return parse_bvh(read_file(path), path); }

}  // namespace motionspace

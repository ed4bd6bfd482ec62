#include "motionspace/data/motion_dataset.h"

#include <stdexcept>

#include "motionspace/body/body_model.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {
namespace {
constexpr const char* kRawFormat = "motionspace.raw.v1";
constexpr const char* kAnchoredFormat = "motionspace.anchored.v1";

void write_attributes(NpzWriter& w, const std::map<std::string, std::vector<double>>& attrs, size_t S) {
  for (const auto& [name, values] : attrs) {
    if (values.size() != S) throw std::invalid_argument("dataset attribute '" + name + "' has " + std::to_string(values.size()) + " values for " + std::to_string(S) + " motions");
    w.add("attr_" + name, torch::tensor(values, torch::kDouble));
  }
}

std::map<std::string, std::vector<double>> read_attributes(const NpzFile& f, int64_t S) {
  std::map<std::string, std::vector<double>> attrs;
  for (const auto& key : f.keys()) {
    if (key.rfind("attr_", 0) != 0) continue;
    auto t = f.tensor(key, torch::kDouble, {S}).contiguous();
    attrs[key.substr(5)] = std::vector<double>(t.data_ptr<double>(), t.data_ptr<double>() + S);
  }
  return attrs;
}

void write_text_attributes(NpzWriter& w, const std::map<std::string, std::vector<std::string>>& attrs, size_t S) {
  for (const auto& [name, values] : attrs) {
    if (values.size() != S) throw std::invalid_argument("dataset text attribute '" + name + "' has " + std::to_string(values.size()) + " values for " + std::to_string(S) + " motions");
    w.add_strings("tattr_" + name, values);
  }
}

std::vector<std::string> read_strings(const NpzFile& f, const std::string& key, int64_t S) {
  auto v = f.strings(key);
  if (static_cast<int64_t>(v.size()) != S)
    throw ParseError(f.path(), key, "expected " + std::to_string(S) + " entries, got " + std::to_string(v.size()));
  return v;
}

std::map<std::string, std::vector<std::string>> read_text_attributes(const NpzFile& f, int64_t S) {
  std::map<std::string, std::vector<std::string>> attrs;
  for (const auto& key : f.keys())
    if (key.rfind("tattr_", 0) == 0) attrs[key.substr(6)] = read_strings(f, key, S);
  return attrs;
}

void check_format(const NpzFile& f, const std::string& expected) {
  if (!f.has("format")) throw ParseError(f.path(), "format", "missing key (not a motionspace dataset; expected " + expected + ")");
  const auto got = f.string("format");
  if (got != expected) throw ParseError(f.path(), "format", "expected '" + expected + "', got '" + got + "'");
}
}  // namespace

NpzWriter RawDataset::to_npz() const {
  const size_t S = motions.size();
  if (S == 0) throw std::invalid_argument("raw dataset: nothing to save");
  const int64_t J = motions[0].poses.size(1), NB = motions[0].betas.size(0);
  std::vector<torch::Tensor> poses, trans, betas;
  std::vector<int64_t> offsets{0}, start, end;
  std::vector<double> fps;
  std::vector<std::string> labels, sources;
  for (const auto& m : motions) {
    m.validate("raw dataset");
    if (m.poses.size(1) != J || m.betas.size(0) != NB) throw std::invalid_argument("raw dataset: all motions need the same joint and beta counts");
    poses.push_back(m.poses.to(torch::kCPU, torch::kFloat));
    trans.push_back(m.trans.to(torch::kCPU, torch::kFloat));
    betas.push_back(m.betas.to(torch::kCPU, torch::kFloat));
    offsets.push_back(offsets.back() + m.num_frames());
    fps.push_back(m.fps);
    labels.push_back(m.label);
    sources.push_back(m.source);
    start.push_back(m.source_start);
    end.push_back(m.source_end >= 0 ? m.source_end : m.source_start + m.num_frames() - 1);
  }
  NpzWriter w;
  w.add_string("format", kRawFormat);
  w.add("poses", torch::cat(poses, 0));
  w.add("trans", torch::cat(trans, 0));
  w.add("offsets", torch::tensor(offsets, torch::kLong));
  w.add("fps", torch::tensor(fps, torch::kDouble));
  w.add("betas", torch::stack(betas, 0));
  w.add_strings("labels", labels);
  w.add_strings("sources", sources);
  w.add("source_start", torch::tensor(start, torch::kLong));
  w.add("source_end", torch::tensor(end, torch::kLong));
  write_attributes(w, attributes, S);
  write_text_attributes(w, text_attributes, S);
  return w;
}

void RawDataset::save(const std::string& path) const { to_npz().save(path); }

RawDataset RawDataset::load(const std::string& path) { return from_npz(NpzFile::load(path)); }

RawDataset RawDataset::from_npz(const NpzFile& f) {
  check_format(f, kRawFormat);
  auto offsets = f.tensor("offsets", torch::kLong, {-1});
  const int64_t S = offsets.size(0) - 1;
  if (S < 1) throw ParseError(f.path(), "offsets", "expected at least 2 entries, got " + std::to_string(offsets.size(0)));
  auto poses = f.tensor("poses", torch::kFloat, {-1, -1, 3});
  const int64_t total = poses.size(0);
  auto trans = f.tensor("trans", torch::kFloat, {total, 3});
  auto fps = f.tensor("fps", torch::kDouble, {S});
  auto betas = f.tensor("betas", torch::kFloat, {S, -1});
  auto start = f.tensor("source_start", torch::kLong, {S});
  auto end = f.tensor("source_end", torch::kLong, {S});
  const auto labels = read_strings(f, "labels", S), sources = read_strings(f, "sources", S);
  auto off = offsets.accessor<int64_t, 1>();
  if (off[0] != 0 || off[S] != total)
    throw ParseError(f.path(), "offsets", "must start at 0 and end at the frame count " + std::to_string(total) + ", got " + std::to_string(off[0]) + " and " + std::to_string(off[S]));
  RawDataset d;
  for (int64_t s = 0; s < S; ++s) {
    if (off[s + 1] <= off[s]) throw ParseError(f.path(), "offsets", "must be strictly increasing (sequence " + std::to_string(s) + " is empty)");
    RawMotion m;
    m.fps = fps[s].item<double>();
    m.poses = poses.slice(0, off[s], off[s + 1]).clone();
    m.trans = trans.slice(0, off[s], off[s + 1]).clone();
    m.betas = betas[s].clone();
    m.label = labels[static_cast<size_t>(s)];
    m.source = sources[static_cast<size_t>(s)];
    m.source_start = start[s].item<int64_t>();
    m.source_end = end[s].item<int64_t>();
    m.validate(f.path() + " (sequence " + std::to_string(s) + ")");
    d.motions.push_back(std::move(m));
  }
  d.attributes = read_attributes(f, S);
  d.text_attributes = read_text_attributes(f, S);
  return d;
}

AnchoredMotion AnchoredDataset::get(int64_t i) const {
  TORCH_CHECK(i >= 0 && i < size(), "AnchoredDataset::get: index ", i, " outside [0,", size(), ")");
  AnchoredMotion m;
  m.theta = theta[i];
  m.gamma = gamma[i];
  m.tau = tau[i];
  m.betas = betas[i];
  m.label = labels[static_cast<size_t>(i)];
  m.source = sources[static_cast<size_t>(i)];
  m.source_start = source_start[i].item<int64_t>();
  m.source_end = source_end[i].item<int64_t>();
  return m;
}

AnchoredDataset AnchoredDataset::subset(const std::vector<int64_t>& indices) const {
  auto idx = torch::tensor(indices, torch::kLong);
  AnchoredDataset d;
  d.theta = theta.index_select(0, idx.to(theta.device()));
  d.gamma = gamma.index_select(0, idx.to(gamma.device()));
  d.tau = tau.index_select(0, idx.to(tau.device()));
  d.betas = betas.index_select(0, idx.to(betas.device()));
  d.source_start = source_start.index_select(0, idx);
  d.source_end = source_end.index_select(0, idx);
  for (int64_t i : indices) {
    TORCH_CHECK(i >= 0 && i < size(), "AnchoredDataset::subset: index ", i, " outside [0,", size(), ")");
    d.labels.push_back(labels[static_cast<size_t>(i)]);
    d.sources.push_back(sources[static_cast<size_t>(i)]);
  }
  for (const auto& [name, v] : attributes)
    for (int64_t i : indices) d.attributes[name].push_back(v[static_cast<size_t>(i)]);
  for (const auto& [name, v] : text_attributes)
    for (int64_t i : indices) d.text_attributes[name].push_back(v[static_cast<size_t>(i)]);
  return d;
}

AnchoredDataset AnchoredDataset::from_motions(const std::vector<AnchoredMotion>& motions) {
  if (motions.empty()) throw std::invalid_argument("anchored dataset: no motions");
  AnchoredDataset d;
  std::vector<torch::Tensor> th, ga, ta, be;
  std::vector<int64_t> st, en;
  for (const auto& m : motions) {
    th.push_back(m.theta.to(torch::kCPU, torch::kFloat));
    ga.push_back(m.gamma.to(torch::kCPU, torch::kFloat));
    ta.push_back(m.tau.to(torch::kCPU, torch::kFloat));
    be.push_back(m.betas.to(torch::kCPU, torch::kFloat));
    d.labels.push_back(m.label);
    d.sources.push_back(m.source);
    st.push_back(m.source_start);
    en.push_back(m.source_end);
  }
  d.theta = torch::stack(th);
  d.gamma = torch::stack(ga);
  d.tau = torch::stack(ta);
  d.betas = torch::stack(be);
  d.source_start = torch::tensor(st, torch::kLong);
  d.source_end = torch::tensor(en, torch::kLong);
  return d;
}

void AnchoredDataset::validate(const std::string& where) const {
  if (!theta.defined() || theta.dim() != 4 || theta.size(3) != 6)
    throw ParseError(where, "theta", "expected shape [S,N,J,6], got " + (theta.defined() ? shape_to_string(theta.sizes()) : std::string("nothing")));
  const int64_t S = theta.size(0), N = theta.size(1);
  require_shape(gamma, {S, N, 3}, where, "gamma");
  require_shape(tau, {S, N}, where, "tau");
  require_shape(betas, {S, -1}, where, "betas");
  for (const auto& [t, k] : {std::pair{theta, "theta"}, {gamma, "gamma"}, {tau, "tau"}, {betas, "betas"}}) require_finite(t, where, k);
  if (static_cast<int64_t>(labels.size()) != S || static_cast<int64_t>(sources.size()) != S)
    throw ParseError(where, "labels", "expected " + std::to_string(S) + " labels and sources");
  if (N < 2) throw ParseError(where, "tau", "expected at least 2 anchors, got " + std::to_string(N));
  if (tau.select(1, 0).abs().max().item<double>() > 1e-6) throw ParseError(where, "tau", "the first timestamp of every motion must be 0");
  if (!(tau.diff(1, 1) > 0).all().item<bool>()) throw ParseError(where, "tau", "timestamps must increase");
}

NpzWriter AnchoredDataset::to_npz() const {
  validate("anchored dataset");
  NpzWriter w;
  w.add_string("format", kAnchoredFormat);
  w.add("theta", theta);
  w.add("gamma", gamma);
  w.add("tau", tau);
  w.add("betas", betas);
  w.add_strings("labels", labels);
  w.add_strings("sources", sources);
  w.add("source_start", source_start);
  w.add("source_end", source_end);
  write_attributes(w, attributes, static_cast<size_t>(size()));
  write_text_attributes(w, text_attributes, static_cast<size_t>(size()));
  return w;
}

void AnchoredDataset::save(const std::string& path) const {
  validate(path);
  to_npz().save(path);
}

AnchoredDataset AnchoredDataset::load(const std::string& path) { return from_npz(NpzFile::load(path)); }

AnchoredDataset AnchoredDataset::from_npz(const NpzFile& f) {
  check_format(f, kAnchoredFormat);
  AnchoredDataset d;
  d.theta = f.tensor("theta", torch::kFloat, {-1, -1, -1, 6});
  const int64_t S = d.theta.size(0), N = d.theta.size(1);
  d.gamma = f.tensor("gamma", torch::kFloat, {S, N, 3});
  d.tau = f.tensor("tau", torch::kFloat, {S, N});
  d.betas = f.tensor("betas", torch::kFloat, {S, -1});
  d.labels = read_strings(f, "labels", S);
  d.sources = read_strings(f, "sources", S);
  d.source_start = f.tensor("source_start", torch::kLong, {S});
  d.source_end = f.tensor("source_end", torch::kLong, {S});
  d.attributes = read_attributes(f, S);
  d.text_attributes = read_text_attributes(f, S);
  d.validate(f.path());
  return d;
}

AnchoredDataset anchor_dataset(const RawDataset& raw, BodyModelImpl& body, const AnchoringOptions& options) {
  std::vector<AnchoredMotion> out;
  out.reserve(raw.size());
  torch::NoGradGuard no_grad;
  for (const auto& m : raw.motions) {
    if (m.num_frames() < 2) throw std::invalid_argument("anchor: motion '" + m.source + "' has fewer than 2 frames");
    auto betas = m.betas.to(body.device(), torch::kFloat).unsqueeze(0);
    const int64_t nb = std::min<int64_t>(betas.size(1), body.num_betas());
    auto root = body.rest_joints(betas.narrow(1, 0, nb))[0][0].to(torch::kCPU);
    out.push_back(anchor_motion(m, 0, m.num_frames() - 1, root, options));
  }
  auto d = AnchoredDataset::from_motions(out);
  d.attributes = raw.attributes;
  d.text_attributes = raw.text_attributes;
  return d;
}

namespace {

/// "left" ↔ "right" in a label (walk-turn-left, walk_turn_left, left, …).
std::string swap_left_right(const std::string& text) {
  std::string out;
  for (size_t i = 0; i < text.size();) {
    if (text.compare(i, 4, "left") == 0) {
      out += "right";
      i += 4;
    } else if (text.compare(i, 5, "right") == 0) {
      out += "left";
      i += 5;
    } else {
      out += text[i++];
    }
  }
  return out;
}

}  // namespace

AnchoredDataset mirror_dataset(const AnchoredDataset& data, BodyModelImpl& body) {
  torch::NoGradGuard no_grad;
  const int64_t nb = std::min<int64_t>(data.betas.size(1), body.num_betas());
  auto root_offset = body.rest_joints(data.betas.to(body.device()).narrow(1, 0, nb)).select(1, 0).to(data.gamma.device());  // [S,3]
  AnchoredDataset out = data;
  std::tie(out.theta, out.gamma) = mirror_motions(data.theta, data.gamma, root_offset);
  for (auto& label : out.labels) label = swap_left_right(label);
  for (auto& [name, values] : out.text_attributes)
    for (auto& v : values) v = swap_left_right(v);
  if (out.attributes.count("heading_change_deg"))
    for (auto& v : out.attributes["heading_change_deg"]) v = -v;
  return out;
}

AnchoredDataset concatenate(const AnchoredDataset& a, const AnchoredDataset& b) {
  TORCH_CHECK(a.theta.sizes().slice(1) == b.theta.sizes().slice(1) && a.betas.size(1) == b.betas.size(1),
              "concatenate: datasets differ in shape: ", a.theta.sizes(), " vs ", b.theta.sizes());
  AnchoredDataset d;
  d.theta = torch::cat({a.theta, b.theta});
  d.gamma = torch::cat({a.gamma, b.gamma});
  d.tau = torch::cat({a.tau, b.tau});
  d.betas = torch::cat({a.betas, b.betas});
  d.source_start = torch::cat({a.source_start, b.source_start});
  d.source_end = torch::cat({a.source_end, b.source_end});
  d.labels = a.labels;
  d.labels.insert(d.labels.end(), b.labels.begin(), b.labels.end());
  d.sources = a.sources;
  d.sources.insert(d.sources.end(), b.sources.begin(), b.sources.end());
  for (const auto& [name, v] : a.attributes)
    if (b.attributes.count(name)) {
      d.attributes[name] = v;
      d.attributes[name].insert(d.attributes[name].end(), b.attributes.at(name).begin(), b.attributes.at(name).end());
    }
  for (const auto& [name, v] : a.text_attributes)
    if (b.text_attributes.count(name)) {
      d.text_attributes[name] = v;
      d.text_attributes[name].insert(d.text_attributes[name].end(), b.text_attributes.at(name).begin(), b.text_attributes.at(name).end());
    }
  return d;
}

AnchoredDataset load_anchored_or_raw(const std::string& path, BodyModelImpl& body, int anchors) {
  const NpzFile f = NpzFile::load(path);
  const std::string format = f.has("format") ? f.string("format") : "";
  if (format == "motionspace.anchored.v1") return AnchoredDataset::load(path);
  if (format == "motionspace.raw.v1") {
    AnchoringOptions o;
    o.num_anchors = anchors;
    return anchor_dataset(RawDataset::load(path), body, o);
  }
  throw ParseError(path, "format", "expected a motionspace anchored or raw dataset, got '" + format + "'");
}

}  // namespace motionspace

// Latent sequences (docs/long-motions.md): the SEQ.npz format and its checks.
#include "motionspace/model/latent_sequence.h"

#include <algorithm>
#include <fmt/format.h>
#include <torch/csrc/autograd/autograd.h>
#include <torch/optim/adam.h>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "motionspace/body/body_model.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/motion/foot_planting.h"

#include "sequence_parts.h"

namespace motionspace {
namespace {

constexpr const char* kFormat = "motionspace.sequence.v1";

}  // namespace

namespace sequence_detail {

torch::Tensor root_offset(BodyModelImpl& body, const torch::Tensor& betas) {
  auto b = betas.to(body.device(), torch::kFloat).reshape({1, -1});
  b = b.narrow(1, 0, std::min<int64_t>(b.size(1), body.num_betas()));
  return body.rest_joints(b)[0][0].to(torch::kCPU);
}

}  // namespace sequence_detail

int64_t LatentSequence::num_frames() const { return boundaries.defined() && boundaries.numel() > 0 ? boundaries[-1].item<int64_t>() + 1 : 0; }

void LatentSequence::validate(const std::string& where) const {
  auto fail = [&](const std::string& field, const std::string& message) { throw ParseError(where, field, message); };
  if (!z.defined() || z.dim() != 2 || z.size(0) < 1) fail("z", "expected [C,Z] with C >= 1");
  const int64_t C = z.size(0);
  if (!torch::isfinite(z).all().item<bool>()) fail("z", "expected finite values, got NaN or Inf");
  if (!betas.defined() || betas.dim() != 1 || !torch::isfinite(betas).all().item<bool>()) fail("betas", "expected finite [NB]");
  if (!boundaries.defined() || boundaries.dim() != 1 || boundaries.size(0) != C + 1)
    fail("boundaries", "expected [C+1] = [" + std::to_string(C + 1) + "] frames, got " + (boundaries.defined() ? std::to_string(boundaries.numel()) : "none"));
  if (boundaries[0].item<int64_t>() != 0 || !(boundaries.diff() > 0).all().item<bool>()) fail("boundaries", "expected increasing frames from 0");
  if (!offsets.defined() || offsets.sizes() != torch::IntArrayRef({C, 3}) || !torch::isfinite(offsets).all().item<bool>())
    fail("offsets", "expected finite [C,3] = [" + std::to_string(C) + ",3] (heading, x, z)");
  if (!kind.defined() || kind.dim() != 1 || kind.size(0) != C) fail("kind", "expected [C] = [" + std::to_string(C) + "]");
  for (int64_t c = 0; c < C; ++c) {
    const int64_t k = kind[c].item<int64_t>();
    const bool ok = k == 0 || (k == 1 && c == 0) || (k == 2 && c > 0);
    if (!ok) fail("kind", "expected 0 (full), 1 (leading, first only) or 2 (start of a cycle, not first) at cycle " + std::to_string(c) + ", got " + std::to_string(k));
  }
  if (!labels.empty() && static_cast<int64_t>(labels.size()) != C) fail("labels", "expected " + std::to_string(C) + " labels, got " + std::to_string(labels.size()));
  if (!(fps > 0) || !std::isfinite(fps)) fail("fps", "expected a positive frame rate");
}

NpzWriter LatentSequence::to_npz() const {
  NpzWriter w;
  w.add_string("format", kFormat);
  w.add("z", z.to(torch::kFloat));
  w.add("betas", betas.to(torch::kFloat));
  w.add("boundaries", boundaries.to(torch::kLong));
  w.add("offsets", offsets.to(torch::kDouble));
  w.add("kind", kind.to(torch::kLong));
  w.add_strings("labels", labels.empty() ? std::vector<std::string>(static_cast<size_t>(num_cycles())) : labels);
  w.add("fps", torch::tensor(fps, torch::kDouble));
  w.add_string("placement", chained ? "chained" : "recorded");
  w.add_string("source", source);
  if (!cut.empty()) w.add_string("cut", cut);
  return w;
}

LatentSequence LatentSequence::from_npz(const NpzFile& f) {
  const std::string& where = f.path();
  if (!f.has("format") || f.string("format") != kFormat) throw ParseError(where, "format", std::string("expected '") + kFormat + "'");
  for (const char* key : {"z", "betas", "boundaries", "offsets", "kind", "fps"})
    if (!f.has(key)) throw ParseError(where, key, "missing");
  LatentSequence s;
  s.z = f.tensor("z", torch::kFloat, {-1, -1});
  s.betas = f.tensor("betas", torch::kFloat, {-1});
  s.boundaries = f.tensor("boundaries", torch::kLong, {-1});
  s.offsets = f.tensor("offsets", torch::kDouble, {-1, -1});
  s.kind = f.tensor("kind", torch::kLong, {-1});
  if (f.has("labels")) s.labels = f.strings("labels");
  s.fps = f.scalar("fps");
  if (f.has("placement")) {
    const auto placement = f.string("placement");
    if (placement != "chained" && placement != "recorded") throw ParseError(where, "placement", "expected 'recorded' or 'chained', got '" + placement + "'");
    s.chained = placement == "chained";
  }
  if (f.has("source")) s.source = f.string("source");
  if (f.has("cut")) s.cut = f.string("cut");
  s.validate(where);
  return s;
}

void LatentSequence::save(const std::string& path) const {
  validate(path);
  to_npz().save(path);
}

LatentSequence LatentSequence::load(const std::string& path) { return from_npz(NpzFile::load(path)); }

}  // namespace motionspace

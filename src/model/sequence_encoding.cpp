// Encoding a recording as a latent sequence: the cut into cycles (the DTW search, partial cycles at
// both ends), the choice among cuts, and each piece's latent.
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

using sequence_detail::root_offset;

/// β of width `nb`: the first nb values, zero-padded. @param[in] betas [k] @return [nb]
torch::Tensor fit_betas(const torch::Tensor& betas, int64_t nb) {
  auto b = betas.to(torch::kCPU, torch::kFloat).reshape({-1});
  if (b.size(0) >= nb) return b.narrow(0, 0, nb).contiguous();
  return torch::cat({b, torch::zeros({nb - b.size(0)})});
}

/// Pieces covering frames [from, to] that lie before (`leading`) or after a cycle of `cycle_frames`
/// frames: whole cycle lengths next to the cycle, the rest a partial cycle at the recording's end
/// (or added to the last whole piece when at most `tolerance` frames).
std::vector<SequencePiece> cover_end(int64_t from, int64_t to, int64_t cycle_frames, int64_t tolerance, bool leading) {
  std::vector<SequencePiece> pieces;
  int64_t left = to - from;
  int64_t cursor = leading ? to : from;
  while (left >= cycle_frames) {
    pieces.push_back(leading ? SequencePiece{cursor - cycle_frames, cursor, CycleKind::kFull} : SequencePiece{cursor, cursor + cycle_frames, CycleKind::kFull});
    cursor += leading ? -cycle_frames : cycle_frames;
    left -= cycle_frames;
  }
  if (left > tolerance) {
    pieces.push_back(leading ? SequencePiece{from, cursor, CycleKind::kLeading} : SequencePiece{cursor, to, CycleKind::kStart});
  } else if (left > 0 && !pieces.empty()) {
    (leading ? pieces.back().start : pieces.back().end) = leading ? from : to;
  }
  if (leading) std::reverse(pieces.begin(), pieces.end());
  return pieces;
}

/// The pieces of a gap of `gap` frames after frame `from`, behind a cycle of `cycle_frames` (`cover_recording`).
std::vector<SequencePiece> cover_gap(int64_t from, int64_t gap, int64_t cycle_frames) {
  const double ratio = static_cast<double>(gap) / static_cast<double>(std::max<int64_t>(1, cycle_frames));
  const auto whole = static_cast<int64_t>(std::floor(ratio + 0.2));
  const int64_t rest = gap - whole * cycle_frames;
  const bool rest_is_start = rest > cycle_frames / 5;
  const int64_t spanned = rest_is_start ? whole * cycle_frames : gap;
  std::vector<SequencePiece> pieces;
  for (int64_t k = 0; k < whole; ++k) pieces.push_back({from + spanned * k / whole, from + spanned * (k + 1) / whole, CycleKind::kFull});
  if (rest_is_start || whole == 0) pieces.push_back({from + whole * cycle_frames, from + gap, CycleKind::kStart});
  return pieces;
}

/// Fits the z of a partial cycle to its frames: the decoded window, canonicalised at its first
/// frame as the recorded frames are, against them (rotations chordal², pelvis path m²).
/// @param[in] z0 [Z] start @return [Z]
torch::Tensor fit_partial(CvaeImpl& model, const RawMotion& recording, const SequencePiece& piece, const torch::Tensor& z0, const torch::Tensor& betas,
                          const torch::Tensor& J0, const SequenceEncodingOptions& options, torch::Device device) {
  const int64_t F = piece.end - piece.start + 1;
  auto R_rec = axis_angle_to_matrix(recording.poses.narrow(0, piece.start, F).reshape({F, -1, 3}).to(torch::kFloat));
  auto [R_target, t_target] = canonicalise(R_rec, recording.trans.narrow(0, piece.start, F).to(torch::kFloat), J0);
  R_target = R_target.to(device);
  t_target = t_target.to(device);
  auto J0d = J0.to(device);
  auto z = z0.to(device).reshape({1, -1}).clone().set_requires_grad(true);
  auto b = betas.to(device).reshape({1, -1});
  torch::optim::Adam adam({z}, torch::optim::AdamOptions(options.partial_lr));
  auto k = torch::arange(F, torch::TensorOptions().dtype(torch::kFloat).device(device)) / static_cast<float>(recording.fps);
  for (int it = 0; it < options.partial_iterations; ++it) {
    auto m = model.decode(z, b);
    auto tau_end = m.tau.select(1, -1);
    auto times = piece.kind == CycleKind::kLeading ? tau_end - (k.select(0, F - 1) - k) : k;
    auto [R, t] = interpolate_anchor_batch(rotation_6d_to_matrix(m.theta), m.gamma, m.tau, times.unsqueeze(0).clamp_min(0.0));
    auto [R_c, t_c] = canonicalise(R[0], t[0], J0d);
    auto loss = (R_c - R_target).pow(2).sum({-1, -2}).mean() + options.path_weight * (t_c - t_target).pow(2).sum(-1).mean();
    adam.zero_grad();
    z.mutable_grad() = torch::autograd::grad({loss}, {z})[0];
    adam.step();
  }
  return z.detach().reshape({-1}).to(torch::kCPU);
}

}  // namespace

std::vector<SequencePiece> cover_recording(std::vector<Cycle> cycles, int64_t T, int64_t min_frames, int64_t tolerance) {
  std::vector<SequencePiece> middle;
  for (size_t i = 0; i < cycles.size(); ++i) {
    if (i + 1 < cycles.size()) {
      auto& next = cycles[i + 1];
      const int64_t gap = next.start - cycles[i].end;
      if (gap > 0 && gap < min_frames) {
        const int64_t mid = cycles[i].end + gap / 2;
        cycles[i].end = mid;
        next.start = mid;
      }
    }
    middle.push_back({cycles[i].start, cycles[i].end, CycleKind::kFull});
    if (i + 1 < cycles.size() && cycles[i + 1].start > cycles[i].end) {
      const auto gap_pieces = cover_gap(cycles[i].end, cycles[i + 1].start - cycles[i].end, cycles[i].end - cycles[i].start);
      middle.insert(middle.end(), gap_pieces.begin(), gap_pieces.end());
    }
  }
  auto head = cover_end(0, middle.front().start, middle.front().end - middle.front().start, tolerance, true);
  auto tail = cover_end(middle.back().end, T - 1, middle.back().end - middle.back().start, tolerance, false);
  if (head.empty()) middle.front().start = 0;
  if (tail.empty()) middle.back().end = T - 1;
  std::vector<SequencePiece> all = head;
  all.insert(all.end(), middle.begin(), middle.end());
  all.insert(all.end(), tail.begin(), tail.end());
  return all;
}

std::pair<torch::Tensor, torch::Tensor> cut_fit_cost(CvaeImpl& model, const AnchoredDataset& cycles, const torch::Tensor& betas,
                                                     double path_weight, torch::Device device) {
  torch::NoGradGuard no_grad;
  auto mu = encode_dataset(model, cycles, device).first;  // [S,Z]
  const int64_t S = mu.size(0);
  auto decoded = model.decode(mu.to(device), betas.to(device, torch::kFloat).reshape({1, -1}).expand({S, -1}));
  auto R_hat = rotation_6d_to_matrix(decoded.theta), R = rotation_6d_to_matrix(cycles.theta.to(device, torch::kFloat));
  auto rotation_cost = (R_hat - R).pow(2).sum({-1, -2}).mean({1, 2});                                         // [S]
  auto path_cost = (decoded.gamma - cycles.gamma.to(device, torch::kFloat)).pow(2).sum(-1).mean(1);          // [S]
  return {(rotation_cost + path_weight * path_cost).to(torch::kCPU), mu};
}

const OptionTable<SequenceEncodingOptions>& SequenceEncodingOptions::table() {
  static const OptionTable<SequenceEncodingOptions> t = [] {
    OptionTable<SequenceEncodingOptions> t;
    using O = SequenceEncodingOptions;
    t.add_accessor<double>("threshold", [](const O& o) { return o.cycles.threshold; }, [](O& o, double v) { o.cycles.threshold = v; },
                           "DTW distance below which a subsequence is a cycle")
        .above(0);
    t.add("partial_iterations", &O::partial_iterations, "Adam steps fitting each partial cycle's z").at_least(0);
    t.add("partial_lr", &O::partial_lr, "their step size").above(0);
    t.add("path_weight", &O::path_weight, "weight of the pelvis path against the rotations in that fit and in the choice of cut").at_least(0);
    t.add("cut", &O::cut,
          "templates that cut the recording: best (of left-foot-first, right-foot-first, both and the space's own, by how well the space "
          "reconstructs the cycles), both, left, right or space")
        .one_of({"best", "both", "left", "right", "space"});
    return t;
  }();
  return t;
}

void SequenceEncodingOptions::validate() const {
  table().check_all(*this, "encode-sequence");
  cycles.validate();
  if (cut == "space" && space_templates.empty()) throw std::invalid_argument("encode-sequence: the cut 'space' needs the space's templates");
}

namespace {

/// The templates of one cut (`SequenceEncodingOptions::cut`): among the built-in `templates` those
/// whose name ends in "/left" or "/right", or all of them for "both"; the space's for "space".
std::vector<CycleTemplate> cut_templates(std::vector<CycleTemplate> templates, const std::string& cut, const SequenceEncodingOptions& options) {
  if (cut == "space") return options.space_templates;
  if (cut == "both") return templates;
  const std::string suffix = "/" + cut;
  templates.erase(std::remove_if(templates.begin(), templates.end(),
                                 [&](const CycleTemplate& t) {
                                   return t.name.size() < suffix.size() || t.name.compare(t.name.size() - suffix.size(), suffix.size(), suffix) != 0;
                                 }),
                  templates.end());
  return templates;
}

/// The pieces covering every frame of a recording (the DTW cycles of `templates`,
/// `cover_recording`); empty when the recording holds none of their cycles.
std::vector<SequencePiece> recording_pieces(const RawMotion& recording, BodyModelImpl& body, const std::vector<CycleTemplate>& templates,
                                            const CycleExtractionOptions& options) {
  RawDataset raw;
  raw.motions = {recording};
  const auto found = find_cycles(raw, body, templates, options);
  if (found.empty()) return {};
  const double ratio = recording.fps / options.analysis_fps;
  const int64_t tolerance = std::max<int64_t>(1, std::llround(options.overlap_frames * ratio));
  const int64_t min_frames = std::max<int64_t>(2, std::llround(options.min_duration * recording.fps));
  return cover_recording(found, recording.num_frames(), min_frames, tolerance);
}

/// One way of cutting a recording, with the μ of its full pieces and how well they reconstruct.
struct RecordingCut {
  std::string templates;  ///< "left", "right", "both" or "space"
  std::vector<SequencePiece> pieces;
  torch::Tensor mu;  ///< [F,Z] of the full pieces, in order
  double cost = std::numeric_limits<double>::infinity();  ///< `cut_fit_cost` of the full pieces, weighted by their frames
};

/// The full pieces of `pieces` anchored as cycles, encoded, and their cost.
RecordingCut encoded_cut(CvaeImpl& model, const RawMotion& recording, std::vector<SequencePiece> pieces, const torch::Tensor& betas,
                         const torch::Tensor& J0, const SequenceEncodingOptions& options, torch::Device device) {
  RecordingCut cut;
  cut.pieces = std::move(pieces);
  std::vector<AnchoredMotion> anchored;
  std::vector<double> frames;
  for (const auto& p : cut.pieces)
    if (p.kind == CycleKind::kFull) {
      anchored.push_back(anchor_motion(recording, p.start, p.end, J0, options.cycles.anchoring));
      frames.push_back(static_cast<double>(p.end - p.start));
    }
  if (anchored.empty()) return cut;
  auto [cost, mu] = cut_fit_cost(model, AnchoredDataset::from_motions(anchored), betas, options.path_weight, device);
  const auto weights = torch::tensor(frames, torch::kDouble);
  cut.cost = ((cost.to(torch::kDouble) * weights).sum() / weights.sum()).item<double>();
  cut.mu = mu;
  return cut;
}

/// The cut of `options.cut`: one template set, or the best of them (`SequenceEncodingOptions::cut`).
/// @throws ParseError (field "frames") when the recording holds no cycle
RecordingCut choose_cut(CvaeImpl& model, BodyModelImpl& body, const RawMotion& recording, const torch::Tensor& betas, const torch::Tensor& J0,
                        const SequenceEncodingOptions& options) {
  std::vector<std::string> candidates = {options.cut};
  if (options.cut == "best") candidates = {"both", "left", "right"};
  if (options.cut == "best" && !options.space_templates.empty()) candidates.push_back("space");
  const auto templates = default_cycle_templates(body, options.cycles.analysis_fps);
  RecordingCut best;
  for (const auto& name : candidates) {
    auto pieces = recording_pieces(recording, body, cut_templates(templates, name, options), options.cycles);
    if (pieces.empty()) continue;
    auto cut = encoded_cut(model, recording, std::move(pieces), betas, J0, options, body.device());
    cut.templates = name;
    if (best.pieces.empty() || cut.cost < best.cost) best = std::move(cut);
  }
  if (best.pieces.empty())
    throw ParseError(recording.source, "frames",
                     fmt::format("expected at least one gait cycle ({:.1f}–{:.1f} s matching a template), got {} frames ({:.2f} s) without one",
                                 options.cycles.min_duration, options.cycles.max_duration, recording.num_frames(), recording.duration()));
  return best;
}

/// Boundaries, placement (the recording's heading and pelvis at each piece's first frame), kinds
/// and labels (`label_by_motion`) of the pieces, into `s`. @param[in] J0 [3] the pelvis rest offset
void describe_pieces(LatentSequence& s, const std::vector<SequencePiece>& pieces, const RawMotion& recording, BodyModelImpl& body, const torch::Tensor& J0,
                     const CycleExtractionOptions& options) {
  const int64_t C = static_cast<int64_t>(pieces.size()), T = recording.num_frames();
  const auto feet = foot_heights(recording, body);
  auto heading = heading_angle(axis_angle_to_matrix(recording.poses.reshape({T, -1, 3}).select(1, 0).to(torch::kCPU, torch::kDouble)));  // [T]
  auto pelvis = recording.trans.to(torch::kCPU, torch::kDouble) + J0.to(torch::kDouble).view({1, 3});
  s.boundaries = torch::empty({C + 1}, torch::kLong);
  s.offsets = torch::empty({C, 3}, torch::kDouble);
  s.kind = torch::empty({C}, torch::kLong);
  for (int64_t c = 0; c < C; ++c) {
    const auto& p = pieces[static_cast<size_t>(c)];
    s.boundaries[c] = p.start;
    s.offsets[c][0] = heading[p.start];
    s.offsets[c][1] = pelvis[p.start][0];
    s.offsets[c][2] = pelvis[p.start][2];
    s.kind[c] = static_cast<int64_t>(p.kind);
    s.labels.push_back(label_by_motion(describe_cycle(recording, feet, p.start, p.end, options.flight_clearance), options));
  }
  s.boundaries[C] = pieces.back().end;
}

/// z [C,Z] of the pieces: the cut's μ for each full piece; each partial starts from its
/// neighbour's μ and is fitted to its frames (`fit_partial`).
torch::Tensor piece_latents(CvaeImpl& model, const RawMotion& recording, const RecordingCut& cut, const torch::Tensor& betas,
                            const torch::Tensor& J0, const SequenceEncodingOptions& options, torch::Device device) {
  const auto& pieces = cut.pieces;
  const size_t C = pieces.size();
  std::vector<torch::Tensor> z(C);
  for (size_t c = 0, next = 0; c < C; ++c)
    if (pieces[c].kind == CycleKind::kFull) z[c] = cut.mu[static_cast<int64_t>(next++)];
  for (size_t c = 0; c < C; ++c) {
    if (pieces[c].kind == CycleKind::kFull) continue;
    const auto& neighbour = z[pieces[c].kind == CycleKind::kLeading ? c + 1 : c - 1];
    torch::AutoGradMode grad(true);
    z[c] = fit_partial(model, recording, pieces[c], neighbour, betas, J0, options, device);
  }
  return torch::stack(z);
}

}  // namespace

std::vector<CycleTemplate> space_cycle_templates(CvaeImpl& model, const LatentPrior& prior, int64_t count, double fps) {
  TORCH_CHECK(count >= 1 && fps > 0, "space_cycle_templates: expected count >= 1 and fps > 0, got ", count, " and ", fps);
  if (prior.is_standard_normal() || (!prior.has_posteriors() && prior.components() == 0)) return {};
  torch::NoGradGuard no_grad;
  model.eval();
  const auto device = model.parameters().front().device();
  const auto& codes = prior.has_posteriors() ? prior.posterior_mu() : prior.means();
  const auto z = latent_prototypes(codes.to(torch::kFloat), count).to(device);  // [K,Z]
  const auto betas = (prior.has_betas() ? prior.mean_betas() : torch::zeros({model.options().beta_dim()})).to(device, torch::kFloat);
  const auto decoded = model.decode(z, betas.unsqueeze(0).expand({z.size(0), -1}));
  std::vector<CycleTemplate> templates;
  for (int64_t k = 0; k < z.size(0); ++k) {
    AnchoredMotion cycle;
    cycle.theta = decoded.theta[k].to(torch::kCPU);
    cycle.gamma = decoded.gamma[k].to(torch::kCPU);
    cycle.tau = decoded.tau[k].to(torch::kCPU);
    cycle.betas = betas.to(torch::kCPU);
    cycle.source = "the space's prototype " + std::to_string(k + 1);
    CycleTemplate t;
    t.name = "space/" + std::to_string(k + 1);
    t.motion = playback(cycle, fps);
    templates.push_back(std::move(t));
  }
  return templates;
}

LatentSequence encode_sequence(CvaeImpl& model, BodyModelImpl& body, const RawMotion& recording, const SequenceEncodingOptions& options) {
  options.validate();
  recording.validate(recording.source);
  torch::NoGradGuard no_grad;
  model.eval();
  const auto J0 = root_offset(body, recording.betas);
  LatentSequence s;
  s.betas = fit_betas(recording.betas, body.num_betas());
  const RecordingCut cut = choose_cut(model, body, recording, s.betas, J0, options);
  describe_pieces(s, cut.pieces, recording, body, J0, options.cycles);
  s.z = piece_latents(model, recording, cut, s.betas, J0, options, body.device());
  s.cut = cut.templates;
  s.fps = recording.fps;
  s.source = recording.source;
  s.validate(recording.source);
  return s;
}
}  // namespace motionspace

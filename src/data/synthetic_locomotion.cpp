#include "motionspace/data/synthetic_locomotion.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

#include "motionspace/body/body_model.h"
#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/geometry/rotation.h"

namespace motionspace {
namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kFlightClearance = 0.03;  ///< m: height from which a foot pushing off counts as in the air

/// Deterministic random numbers (same sequence on every platform).
class Rng {
 public:
  explicit Rng(uint64_t seed) : gen_(seed) {}
  double uniform(double a, double b) { return a + (b - a) * static_cast<double>(gen_() >> 11) * 0x1.0p-53; }
  double normal() {
    const double u1 = std::max(uniform(0, 1), 1e-300), u2 = uniform(0, 1);
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2 * kPi * u2);
  }
  int index(int n) { return std::min(n - 1, static_cast<int>(uniform(0, n))); }

 private:
  std::mt19937_64 gen_;
};

/// Periodic bump centred at c with width w on the phase circle. φ, result [T].
torch::Tensor bump(const torch::Tensor& phi, double c, double w) {
  auto d = torch::remainder(phi - c + 0.5, 1.0) - 0.5;
  return torch::exp(-0.5 * d * d / (w * w));
}
torch::Tensor cos2pi(const torch::Tensor& phi) { return torch::cos(2 * kPi * phi); }

/// Smooth step on [c − h, c + h] (0 before, 1 after, zero slope at both ends). φ, result [T].
torch::Tensor smooth_step(const torch::Tensor& phi, double c, double h) {
  auto x = torch::clamp((phi - (c - h)) / (2 * h), 0.0, 1.0);
  return x * x * (3 - 2 * x);
}
/// Legs apart: opens over [0.25 ± h] and closes over [0.75 ± h], flat (feet planted) in between.
torch::Tensor open_close(const torch::Tensor& phi, double h) { return smooth_step(phi, 0.25, h) - smooth_step(phi, 0.75, h); }

torch::Tensor rot(const torch::Tensor& angle, int axis) {
  auto z = torch::zeros_like(angle);
  std::vector<torch::Tensor> c = {z, z, z};
  c[static_cast<size_t>(axis)] = angle;
  return axis_angle_to_matrix(torch::stack(c, -1));
}
torch::Tensor rx(const torch::Tensor& a) { return rot(a, 0); }
torch::Tensor ry(const torch::Tensor& a) { return rot(a, 1); }
torch::Tensor rz(const torch::Tensor& a) { return rot(a, 2); }

/// Joint-angle curves of one action, all [T] (radians) — see the header for their meaning.
struct Curves {
  torch::Tensor flex_l, flex_r, knee_l, knee_r, dorsi_l, dorsi_r, abd_l, abd_r;
  torch::Tensor swing_l, swing_r, arm_down_l, arm_down_r, elbow_l, elbow_r;
  torch::Tensor heading, lean, pelvis_yaw, pelvis_roll, spine_yaw, hop;
  bool lock_feet = true;
};

struct Draw {
  double duration, amplitude, arm_swing, hop_height, turn;
};

Curves walk_curves(const torch::Tensor& phi, double A, double S) {
  Curves c;
  auto z = torch::zeros_like(phi);
  auto flex = [&](const torch::Tensor& p) { return A * cos2pi(p) + 0.05; };
  auto knee = [&](const torch::Tensor& p) { return 0.2 * bump(p, 0.12, 0.06) + (0.75 + 0.8 * A) * bump(p, 0.7, 0.1); };
  auto dorsi = [&](const torch::Tensor& p) { return 0.05 * bump(p, 0.0, 0.05) - 0.3 * bump(p, 0.6, 0.06) + 0.3 * bump(p, 0.8, 0.08); };
  c.flex_l = flex(phi); c.flex_r = flex(phi + 0.5);
  c.knee_l = knee(phi); c.knee_r = knee(phi + 0.5);
  c.dorsi_l = dorsi(phi); c.dorsi_r = dorsi(phi + 0.5);
  c.abd_l = z; c.abd_r = z;
  c.swing_l = -S * cos2pi(phi); c.swing_r = S * cos2pi(phi);
  c.elbow_l = 0.25 + 0.25 * S * (1 - cos2pi(phi + 0.5)); c.elbow_r = 0.25 + 0.25 * S * (1 - cos2pi(phi));
  c.heading = z; c.lean = z + 0.03; c.hop = z;
  c.pelvis_yaw = -0.2 * A * cos2pi(phi); c.spine_yaw = 0.25 * A * cos2pi(phi);
  c.pelvis_roll = 0.04 * torch::cos(4 * kPi * phi);
  return c;
}

/// Walking while steadying an object on the head (Fig. 4(d)): upper arms raised sideways above
/// the horizontal, elbows flexed so the hands meet over the head, almost no arm swing.
Curves arms_raised_curves(const torch::Tensor& phi, double A, double S) {
  auto z = torch::zeros_like(phi);
  Curves c = walk_curves(phi, A, 0.15 * S);
  c.arm_down_l = z - (kPi / 2 + 1.05);
  c.arm_down_r = c.arm_down_l;
  c.elbow_l = z + 1.5; c.elbow_r = z + 1.5;
  c.swing_l = c.swing_l + 0.2; c.swing_r = c.swing_r + 0.2;
  c.spine_yaw = 0.5 * c.spine_yaw;
  return c;
}

/// Running: more flexion, knees high in the swing, a flight after each push-off.
Curves run_curves(const torch::Tensor& phi, double A, double S, double hop_height) {
  auto z = torch::zeros_like(phi);
  Curves c;
  auto flex = [&](const torch::Tensor& p) { return A * cos2pi(p) + 0.15; };
  auto knee = [&](const torch::Tensor& p) { return 0.5 * bump(p, 0.15, 0.07) + (1.2 + A) * bump(p, 0.68, 0.11); };
  auto dorsi = [&](const torch::Tensor& p) { return 0.15 * bump(p, 0.1, 0.06) - 0.45 * bump(p, 0.45, 0.07) + 0.2 * bump(p, 0.8, 0.08); };
  c.flex_l = flex(phi); c.flex_r = flex(phi + 0.5);
  c.knee_l = knee(phi); c.knee_r = knee(phi + 0.5);
  c.dorsi_l = dorsi(phi); c.dorsi_r = dorsi(phi + 0.5);
  c.abd_l = z; c.abd_r = z;
  c.swing_l = -S * cos2pi(phi) + 0.1; c.swing_r = S * cos2pi(phi) + 0.1;
  c.elbow_l = 1.3 + 0.2 * S * cos2pi(phi); c.elbow_r = 1.3 - 0.2 * S * cos2pi(phi);
  c.heading = z; c.lean = z + 0.12;
  c.pelvis_yaw = -0.25 * A * cos2pi(phi); c.spine_yaw = 0.3 * A * cos2pi(phi);
  c.pelvis_roll = 0.05 * torch::cos(4 * kPi * phi);
  // Flight after each push-off.
  c.hop = hop_height * (torch::relu(torch::sin(4 * kPi * (phi - 0.3))));
  return c;
}

/// Side steps to the left or right: the legs spread and close, the leading leg lifted first.
Curves side_step_curves(const torch::Tensor& phi, double A, double S, bool left) {
  auto z = torch::zeros_like(phi);
  Curves c;
  // The spread changes only while the swinging foot is lifted, so the feet stay put in double
  // support (a spread that grows all cycle long slides the stance-to-be foot sideways).
  auto s = open_close(phi, 0.08);
  c.abd_l = A * s; c.abd_r = A * s;
  auto lead = 1.0 * bump(phi, 0.25, 0.11), trail = 1.0 * bump(phi, 0.75, 0.11);
  c.knee_l = (left ? lead : trail) + 0.05; c.knee_r = (left ? trail : lead) + 0.05;
  c.flex_l = 0.5 * c.knee_l; c.flex_r = 0.5 * c.knee_r;
  c.dorsi_l = z; c.dorsi_r = z;
  c.swing_l = z + 0.05 * S; c.swing_r = z + 0.05 * S;
  c.elbow_l = z + 0.3; c.elbow_r = z + 0.3;
  c.heading = z; c.lean = z + 0.02; c.hop = z;
  c.pelvis_yaw = z; c.spine_yaw = z;
  // No pelvis roll: a roll that follows the spread holds the landed foot above the floor, and the
  // lower foot, which carries the body, would then be the one that slides.
  c.pelvis_roll = z;
  c.arm_down_l = -S * s;  // arms lift a little with the step (added to the abduction below)
  c.arm_down_r = -S * s;
  return c;
}

/// Skipping: walking with a hop and a high knee on every step.
Curves skip_curves(const torch::Tensor& phi, double A, double S, double hop_height) {
  auto z = torch::zeros_like(phi);
  Curves c = walk_curves(phi, A, S);
  c.flex_r = c.flex_r + 0.7 * bump(phi, 0.25, 0.08); c.knee_r = c.knee_r + 1.1 * bump(phi, 0.25, 0.08);
  c.flex_l = c.flex_l + 0.7 * bump(phi, 0.75, 0.08); c.knee_l = c.knee_l + 1.1 * bump(phi, 0.75, 0.08);
  c.swing_l = c.swing_l + 0.6 * bump(phi, 0.25, 0.1); c.swing_r = c.swing_r + 0.6 * bump(phi, 0.75, 0.1);
  c.elbow_l = c.elbow_l + 0.6; c.elbow_r = c.elbow_r + 0.6;
  c.hop = hop_height * (bump(phi, 0.25, 0.07) + bump(phi, 0.75, 0.07));
  // Toes up while the stepping foot comes down after the hop, so it does not skim the floor.
  c.dorsi_r = c.dorsi_r + 0.5 * bump(phi, 0.4, 0.07); c.dorsi_l = c.dorsi_l + 0.5 * bump(phi, 0.9, 0.07);
  c.lean = z + 0.06;
  return c;
}

/// Jumping jacks: legs spread and arms go overhead in the air; no travel.
Curves jumping_jacks_curves(const torch::Tensor& phi, double A, double hop_height) {
  auto z = torch::zeros_like(phi);
  Curves c;
  // Feet move apart and together only in the air (the hops at 0.25 and 0.75), as in a real jack.
  auto s = open_close(phi, 0.07);
  c.abd_l = A * s; c.abd_r = A * s;
  c.knee_l = 0.25 * (bump(phi, 0.0, 0.06) + bump(phi, 0.5, 0.06)); c.knee_r = c.knee_l;
  c.flex_l = 0.5 * c.knee_l; c.flex_r = c.flex_l;
  c.dorsi_l = z; c.dorsi_r = z;
  c.swing_l = z; c.swing_r = z;
  c.arm_down_l = -(kPi / 2 + 1.2) * s;  // from hanging to overhead (added to the rest below)
  c.arm_down_r = c.arm_down_l;
  c.elbow_l = 0.15 + 0.2 * s; c.elbow_r = c.elbow_l;
  c.heading = z; c.lean = z; c.pelvis_yaw = z; c.spine_yaw = z; c.pelvis_roll = z;
  c.hop = hop_height * (bump(phi, 0.25, 0.08) + bump(phi, 0.75, 0.08));
  c.lock_feet = false;  // both feet leave the ground: no horizontal travel
  return c;
}

Curves action_curves(const std::string& action, const torch::Tensor& phi, const torch::Tensor& cycles_phase, const Draw& d) {
  const double A = d.amplitude, S = d.arm_swing;
  if (action == "walk") return walk_curves(phi, A, S);
  if (action == "walk_backward") {
    Curves c = walk_curves(1.0 - phi, A, S);  // time-reversed walking
    c.lean = torch::zeros_like(phi) - 0.04;
    return c;
  }
  if (action == "walk_turn_left" || action == "walk_turn_right") {
    Curves c = walk_curves(phi, A, S);
    c.heading = (action == "walk_turn_left" ? 1.0 : -1.0) * d.turn * cycles_phase;
    return c;
  }
  if (action == "walk_arms_raised") return arms_raised_curves(phi, A, S);
  if (action == "run") return run_curves(phi, A, S, d.hop_height);
  if (action == "side_step_left" || action == "side_step_right") return side_step_curves(phi, A, S, action == "side_step_left");
  if (action == "skip") return skip_curves(phi, A, S, d.hop_height);
  if (action == "jumping_jacks") return jumping_jacks_curves(phi, A, d.hop_height);
  throw std::invalid_argument("synthetic: unknown action '" + action + "'");
}

struct ActionRanges {
  double dur_lo, dur_hi, amp_lo, amp_hi, swing_lo, swing_hi, hop_lo, hop_hi;
};
ActionRanges ranges(const std::string& a) {
  if (a == "walk" || a == "walk_arms_raised") return {0.95, 1.3, 0.36, 0.48, 0.15, 0.45, 0, 0};
  if (a == "run") return {0.6, 0.8, 0.5, 0.68, 0.4, 0.7, 0.04, 0.08};
  if (a == "walk_backward") return {1.0, 1.4, 0.26, 0.36, 0.1, 0.3, 0, 0};
  if (a == "side_step_left" || a == "side_step_right") return {0.9, 1.3, 0.25, 0.4, 0.05, 0.25, 0, 0};
  if (a == "skip") return {0.7, 0.95, 0.35, 0.5, 0.3, 0.55, 0.08, 0.12};
  if (a == "jumping_jacks") return {0.9, 1.4, 0.18, 0.3, 0, 0, 0.08, 0.12};
  return {1.0, 1.4, 0.32, 0.42, 0.15, 0.4, 0, 0};  // turns
}

/// Leg length (hip→knee→ankle) [B] and waist girth (mean radius of the waist band) [B].
std::pair<torch::Tensor, torch::Tensor> morphology(BodyModelImpl& body, const torch::Tensor& betas, const torch::Tensor& band) {
  auto J = body.rest_joints(betas);
  auto leg = (J.select(1, 1) - J.select(1, 4)).norm(2, -1) + (J.select(1, 4) - J.select(1, 7)).norm(2, -1);
  auto v = body.shaped_vertices(betas).index_select(1, band);  // [B,K,3]
  auto xz = v.index({torch::indexing::Slice(), torch::indexing::Slice(), torch::tensor({0, 2})});
  auto c = xz.mean(1, true);
  return {leg, (xz - c).norm(2, -1).mean(1)};
}

/// Vertex regions of the template body (β = 0) the generator measures and plants.
struct TemplateRegions {
  torch::Tensor band;            ///< torso vertices between the navel and the hips (the waist)
  torch::Tensor feet_l, feet_r;  ///< sole vertices (below the ankles), left (+X) and right
  double leg_mean = 0, girth_mean = 0;
};

TemplateRegions template_regions(BodyModelImpl& body, int64_t NB, const torch::TensorOptions& options) {
  TemplateRegions t;
  auto vt = body.shaped_vertices(torch::zeros({1, NB}, options))[0];
  t.band = torch::nonzero((vt.select(1, 1) > -0.13) & (vt.select(1, 1) < -0.05) & (vt.select(1, 0).abs() < 0.2)).squeeze(1);
  auto [leg0, girth0] = morphology(body, torch::zeros({1, NB}, options), t.band);
  t.leg_mean = leg0.item<double>();
  t.girth_mean = girth0.item<double>();
  auto sole = vt.select(1, 1) < vt.select(1, 1).min() + 0.06;
  t.feet_l = torch::nonzero(sole & (vt.select(1, 0) > 0)).squeeze(1);
  t.feet_r = torch::nonzero(sole & (vt.select(1, 0) < 0)).squeeze(1);
  return t;
}

/// One sample's draw: its action, body and the action's parameters (the random numbers in a
/// fixed order, so that a seed keeps its dataset).
struct SampleDraw {
  std::string action;
  torch::Tensor betas;  ///< [1,NB]
  double leg = 0, girth = 0, abduction = 0;
  Draw d;
};

SampleDraw draw_sample(Rng& rng, BodyModelImpl& body, const SyntheticOptions& o, const std::vector<std::string>& actions, const TemplateRegions& t,
                       int64_t NB, const torch::TensorOptions& options) {
  SampleDraw s;
  s.action = actions[static_cast<size_t>(rng.index(static_cast<int>(actions.size())))];
  const ActionRanges r = ranges(s.action);
  std::vector<float> b(static_cast<size_t>(NB));
  for (auto& x : b) x = static_cast<float>(std::clamp(rng.normal() * o.beta_std, -2.5 * o.beta_std, 2.5 * o.beta_std));
  s.betas = torch::tensor(b, options).view({1, NB});
  auto [leg_t, girth_t] = morphology(body, s.betas, t.band);
  s.leg = leg_t.item<double>();
  s.girth = girth_t.item<double>();
  s.d.duration = rng.uniform(r.dur_lo, r.dur_hi);
  s.d.amplitude = rng.uniform(r.amp_lo, r.amp_hi);
  s.d.arm_swing = rng.uniform(r.swing_lo, r.swing_hi);
  s.d.hop_height = rng.uniform(r.hop_lo, r.hop_hi);
  s.d.turn = rng.uniform(0.5, 1.4);
  if (o.coupling) s.d.amplitude *= std::sqrt(s.leg / t.leg_mean);
  s.abduction = o.coupling ? std::clamp(0.10 + 1.5 * (s.girth / t.girth_mean - 1.0), 0.03, 0.5) : 0.10;
  return s;
}

/// Joint rotations [T,24,3,3] of the curves (SMPL local frames; see docs/synthetic-data.md for the axes).
torch::Tensor joint_rotations(const Curves& c, double abduction, int64_t T, const torch::TensorOptions& options) {
  const double hang = kPi / 2 - abduction;
  auto eye = torch::eye(3, options.dtype(torch::kDouble)).expand({T, 3, 3});
  std::vector<torch::Tensor> R(kSmplJoints, eye);
  R[0] = torch::matmul(ry(c.heading), torch::matmul(rx(c.lean), torch::matmul(ry(c.pelvis_yaw), rz(c.pelvis_roll))));
  R[1] = torch::matmul(rz(c.abd_l), rx(-c.flex_l));
  R[2] = torch::matmul(rz(-c.abd_r), rx(-c.flex_r));
  R[4] = rx(c.knee_l);
  R[5] = rx(c.knee_r);
  R[7] = torch::matmul(rz(-c.abd_l), rx(-c.dorsi_l));  // keep the sole flat when the hip abducts
  R[8] = torch::matmul(rz(c.abd_r), rx(-c.dorsi_r));
  R[9] = ry(c.spine_yaw);
  R[6] = rx(-0.5 * c.lean);
  R[16] = torch::matmul(rx(-c.swing_l), rz(-(hang + c.arm_down_l)));
  R[17] = torch::matmul(rx(-c.swing_r), rz(hang + c.arm_down_r));
  R[18] = ry(-c.elbow_l);
  R[19] = ry(c.elbow_r);
  R[15] = ry(-0.5 * c.spine_yaw);
  return torch::stack(R, 1).to(torch::kFloat);
}

/// Horizontal root steps [T-1,3]: the lowest vertex of the stance (lower) foot does not slide,
/// i.e. the same vertex keeps its ground position from one frame to the next (rolling contact).
/// In flight (running, skipping) the body keeps the mean velocity of the contact frames. The foot
/// stays planted until it has left the ground by kFlightClearance: a foot that travels with the
/// body while still skimming the floor slides. @param[in] verts [T,V,3] posed at the origin
torch::Tensor planted_root_steps(const torch::Tensor& verts, const TemplateRegions& t, const Curves& c, const Draw& d) {
  const int64_t T = verts.size(0);
  auto yl = verts.index_select(1, t.feet_l).select(2, 1), yr = verts.index_select(1, t.feet_r).select(2, 1);  // [T,K]
  auto [ml, il] = yl.min(1);
  auto [mr, ir] = yr.min(1);
  auto stance_l = (ml <= mr).narrow(0, 0, T - 1);  // the lower foot carries the body
  auto k = torch::where(stance_l, t.feet_l.index_select(0, il.narrow(0, 0, T - 1)), t.feet_r.index_select(0, ir.narrow(0, 0, T - 1)));
  auto frames = torch::arange(T - 1, k.options());
  auto now = verts.index({frames, k}), next = verts.index({frames + 1, k});  // [T-1,3]
  auto step = now - next;
  step.select(1, 1).zero_();
  auto flight = (c.hop.narrow(0, 0, T - 1) > std::max(0.15 * d.hop_height, kFlightClearance)).to(torch::kFloat).unsqueeze(1).to(verts.device());
  if (d.hop_height > 0 && flight.sum().item<double>() > 0 && flight.sum().item<double>() < T - 1) {
    auto mean_step = (step * (1 - flight)).sum(0, true) / (1 - flight).sum();
    step = step * (1 - flight) + mean_step * flight;
  }
  return step;
}

/// The root translation [T,3]: planted steps horizontally; vertically the lowest vertex on the
/// ground, plus flight. @param[in] verts [T,V,3] posed at the origin
torch::Tensor root_translation(const torch::Tensor& verts, const TemplateRegions& t, const Curves& c, const Draw& d) {
  const int64_t T = verts.size(0);
  auto root = torch::zeros({T, 3}, verts.options());
  if (c.lock_feet && T > 1) root.narrow(0, 1, T - 1).copy_(torch::cumsum(planted_root_steps(verts, t, c, d), 0));
  auto lowest = std::get<0>(verts.select(2, 1).min(1));
  root.select(1, 1).copy_(-lowest + c.hop.to(torch::kFloat));
  return root;
}

/// Appends one sample's attributes to the dataset's columns.
void record_attributes(RawDataset& out, const SampleDraw& s, double cycle, double stride, double phase0, int cycles) {
  out.attributes["duration"].push_back(cycle);
  out.attributes["stride"].push_back(stride);
  out.attributes["speed"].push_back(stride / cycle);
  out.attributes["arm_swing"].push_back(s.d.arm_swing);
  out.attributes["arm_abduction"].push_back(s.abduction);
  out.attributes["hip_amplitude"].push_back(s.d.amplitude);
  out.attributes["leg_length"].push_back(s.leg);
  out.attributes["girth"].push_back(s.girth);
  out.attributes["cycles"].push_back(cycles);
  out.attributes["phase_offset"].push_back(phase0);
}

}  // namespace

const std::vector<std::string>& synthetic_actions() {
  static const std::vector<std::string> a = {"walk", "run", "walk_backward", "side_step_left", "side_step_right",
                                             "skip", "jumping_jacks", "walk_turn_left", "walk_turn_right",
                                             "walk_arms_raised"};
  return a;
}

void SyntheticOptions::validate() const {
  if (count < 1) throw std::invalid_argument("synth: count must be >= 1, got " + std::to_string(count));
  if (!(fps >= 5 && fps <= 1000)) throw std::invalid_argument("synth: fps must be in [5, 1000], got " + std::to_string(fps));
  if (cycles < 1 || cycles > 20) throw std::invalid_argument("synth: cycles must be in [1, 20], got " + std::to_string(cycles));
  if (!(beta_std >= 0 && beta_std <= 3)) throw std::invalid_argument("synth: beta_std must be in [0, 3]");
  if (num_betas < 0) throw std::invalid_argument("synth: num_betas must be >= 0");
  if (!(phase_jitter >= 0 && phase_jitter < 0.5) || !(time_warp >= 0 && time_warp < 0.5))
    throw std::invalid_argument("synth: phase_jitter and time_warp must be in [0, 0.5)");
  for (const auto& a : actions)
    if (std::find(synthetic_actions().begin(), synthetic_actions().end(), a) == synthetic_actions().end())
      throw std::invalid_argument("synth: unknown action '" + a + "'");
}

RawDataset synthesize_locomotion(BodyModelImpl& body, const SyntheticOptions& o) {
  o.validate();
  TORCH_CHECK(body.num_joints() == kSmplJoints, "synthesize_locomotion: needs a 24-joint SMPL-layout body, got ", body.num_joints(), " joints");
  torch::NoGradGuard no_grad;
  const auto float_options = torch::TensorOptions().dtype(torch::kFloat).device(body.device());
  const int64_t NB = o.num_betas > 0 ? std::min<int64_t>(o.num_betas, body.num_betas()) : body.num_betas();
  const auto& actions = o.actions.empty() ? synthetic_actions() : o.actions;
  Rng rng(o.seed);
  const TemplateRegions regions = template_regions(body, NB, float_options);
  RawDataset out;
  for (const char* k : {"duration", "stride", "speed", "arm_swing", "arm_abduction", "hip_amplitude", "leg_length", "girth", "cycles", "phase_offset"})
    out.attributes[k] = {};
  for (int s = 0; s < o.count; ++s) {
    // 1. The sample's action, body and parameters; 2. frames and phase (whole frames per cycle).
    const SampleDraw draw = draw_sample(rng, body, o, actions, regions, NB, float_options);
    const int64_t per_cycle = std::max<int64_t>(2, std::llround(draw.d.duration * o.fps));
    const int64_t T = per_cycle * o.cycles + 1;
    const double cycle = static_cast<double>(per_cycle) / o.fps;  // realised duration of one cycle
    auto t = torch::arange(T, float_options.dtype(torch::kDouble)) / o.fps;
    const double phase0 = rng.uniform(-o.phase_jitter, o.phase_jitter);
    const double warp = rng.uniform(-o.time_warp, o.time_warp), warp_phase = rng.uniform(0, 2 * kPi);
    auto cycles_phase = phase0 + t / cycle + warp * (torch::sin(2 * kPi * t / cycle + warp_phase) - std::sin(warp_phase)) / (2 * kPi);
    auto phi = torch::remainder(cycles_phase, 1.0);
    cycles_phase = cycles_phase - phase0;  // heading and turns start at 0
    Curves c = action_curves(draw.action, phi, cycles_phase, draw.d);
    if (!c.arm_down_l.defined()) c.arm_down_l = c.arm_down_r = torch::zeros_like(phi);
    // 3. Joint rotations; 4. the root, planted on the stance foot.
    auto rotations = joint_rotations(c, draw.abduction, T, float_options);  // [T,24,3,3]
    auto verts = body.forward(draw.betas.expand({T, NB}), rotations, torch::zeros({T, 3}, float_options)).vertices;  // [T,V,3]
    auto root = root_translation(verts, regions, c, draw.d);
    // 5. Record.
    RawMotion m;
    m.fps = o.fps;
    m.poses = matrix_to_axis_angle(rotations).to(torch::kCPU);
    m.trans = root.to(torch::kCPU);
    m.betas = draw.betas[0].to(torch::kCPU);
    m.label = draw.action;
    m.source = "synthetic:" + std::to_string(o.seed) + ":" + std::to_string(s);
    m.source_start = 0;
    m.source_end = T - 1;
    const double stride = (root[T - 1] - root[0]).index({torch::tensor({0, 2})}).norm().item<double>() / o.cycles;
    record_attributes(out, draw, cycle, stride, phase0, o.cycles);
    out.motions.push_back(std::move(m));
  }
  return out;
}

}  // namespace motionspace

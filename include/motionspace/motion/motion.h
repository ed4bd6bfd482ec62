#pragma once
/// @file motion.h
/// The motion representation of Section 3.1.
///
/// A raw motion is what a capture gives: per-frame SMPL-layout axis-angle pose, global
/// translation, a body shape β and a frame rate. Anchoring resamples one segment of it to n anchor
/// frames spread uniformly in time, with timestamps τ in seconds from the segment start
/// (τ₁ = 0, τₙ = duration), canonicalised so the root starts above the origin of the ground plane
/// facing +Z. χ = [Θ (6D rotations), Γ (translations), 𝒯 (timestamps)], β kept apart.
#include <torch/types.h>

#include <string>

namespace motionspace {

class BodyModelImpl;

/// A raw motion sequence (any number of frames at a fixed rate).
struct RawMotion {
  double fps = 30.0;          ///< frames per second
  torch::Tensor poses;        ///< [T,J,3] axis-angle, SMPL joint order
  torch::Tensor trans;        ///< [T,3] global translation (metres, Y up)
  torch::Tensor betas;        ///< [NB] body shape
  std::string label;          ///< action label ("walk", …), may be empty
  std::string source;         ///< provenance: source file or generator name
  int64_t source_start = 0;   ///< first frame of this motion in its source
  int64_t source_end = -1;    ///< last frame (inclusive) in its source; −1 = start + T − 1

  int64_t num_frames() const { return poses.defined() ? poses.size(0) : 0; }
  double duration() const { return num_frames() > 1 ? static_cast<double>(num_frames() - 1) / fps : 0.0; }
  /// Checks shapes (J may be any count), fps > 0, finiteness; throws ParseError naming `where`.
  void validate(const std::string& where = "") const;
};

/// χ of one motion (Section 3.1) plus its shape and provenance.
struct AnchoredMotion {
  torch::Tensor theta;  ///< Θ [N,J,6] continuous 6D joint rotations
  torch::Tensor gamma;  ///< Γ [N,3] global translation
  torch::Tensor tau;    ///< 𝒯 [N] timestamps in seconds, τ₁ = 0
  torch::Tensor betas;  ///< β [NB]
  std::string label, source;
  int64_t source_start = 0, source_end = 0;

  int64_t num_anchors() const { return tau.size(0); }
  double duration() const { return tau[-1].item<double>(); }
};

/// A batch of motions χ̂ in the decoder's layout (what `CvaeImpl::decode` and the baselines return).
struct DecodedMotion {
  torch::Tensor theta;  ///< [B,N,J,6]
  torch::Tensor gamma;  ///< [B,N,3]
  torch::Tensor tau;    ///< [B,N], τ₁ = 0, increasing
};

/// Options of `anchor_motion`.
struct AnchoringOptions {
  int num_anchors = 100;    ///< n, the paper's default
  bool canonicalise = true; ///< root over the origin, initial heading +Z
  /// Throws std::invalid_argument when num_anchors < 2.
  void validate() const;
};

/// Rotates and shifts a motion about the vertical so that the pelvis of the first frame lies above
/// the origin and its heading (the root's +Z projected on the ground) faces +Z. The rotation is
/// about the vertical line through the origin, so trans is corrected by the pelvis rest offset.
/// @param[in] rotations   [T,J,3,3] (only the root changes)
/// @param[in] trans       [T,3]
/// @param[in] root_offset [3] rest location of the root joint J₀(β)
/// @return {rotations, trans} canonicalised
std::pair<torch::Tensor, torch::Tensor> canonicalise(const torch::Tensor& rotations, const torch::Tensor& trans,
                                                     const torch::Tensor& root_offset);

/// The left–right mirror image of motions: the reflection x → −x of the canonical frame (the
/// subject's left is +X), so a left turn becomes a right turn and the left leg's swing the right
/// one's. Joint rotations become S·R·S (S = diag(−1, 1, 1)) and move to the mirrored joint
/// (left_hip ↔ right_hip, …); the pelvis path is reflected, p' = S·(γ + J₀) − J₀. Exact for a
/// body whose rest skeleton is mirror-symmetric, as SMPL's and the procedural body's are.
/// Used to double the training motions (`TrainConfig::augment_mirror`).
/// @param[in] theta       [...,N,24,6] SMPL layout
/// @param[in] gamma       [...,N,3]
/// @param[in] root_offset [...,3] rest location J₀(β) of each motion's root
/// @return {theta, gamma} mirrored, same shapes
std::pair<torch::Tensor, torch::Tensor> mirror_motions(const torch::Tensor& theta, const torch::Tensor& gamma,
                                                       const torch::Tensor& root_offset);

/// Heading angle (radians about +Y) of root rotations. @param[in] root_rotations [...,3,3] @return [...]
torch::Tensor heading_angle(const torch::Tensor& root_rotations);

/// Resamples frames [start, end] of `motion` to n anchors (SLERP for rotations, linear for
/// translation) and builds χ. `root_offset` is J₀(β) of the body (zeros when unknown).
AnchoredMotion anchor_motion(const RawMotion& motion, int64_t start, int64_t end, const torch::Tensor& root_offset,
                             const AnchoringOptions& options = {});

/// Samples a piecewise motion at arbitrary times by interpolating between anchors (SLERP on joint
/// rotations, linear on translation), "constant motion between anchor meshes" (Section 3.2).
/// @param[in] rotations [N,J,3,3] @param[in] trans [N,3] @param[in] tau [N] increasing
/// @param[in] times [T] seconds (clamped to [τ₁, τₙ]) @return {rotations [T,J,3,3], trans [T,3]}
std::pair<torch::Tensor, torch::Tensor> interpolate_anchors(const torch::Tensor& rotations, const torch::Tensor& trans,
                                                            const torch::Tensor& tau, const torch::Tensor& times);

/// The same for B motions at once, each at its own times.
/// @param[in] rotations [B,N,J,3,3] @param[in] trans [B,N,3] @param[in] tau [B,N] increasing per motion
/// @param[in] times [B,T] seconds (clamped to each motion's [τ₁, τₙ]) @return {rotations [B,T,J,3,3], trans [B,T,3]}
std::pair<torch::Tensor, torch::Tensor> interpolate_anchor_batch(const torch::Tensor& rotations, const torch::Tensor& trans,
                                                                 const torch::Tensor& tau, const torch::Tensor& times);

/// Frame times of B anchored motions played back at one rate, padded to the longest:
/// times [B,T] = 0, 1/fps, … (continuing past a motion's end) and valid [B,T] (t ≤ τₙ), with
/// T = max(⌊max τₙ·fps⌋ + 1, 4) (the valid ones are the frames `playback` gives each motion).
/// @param[in] tau [B,N] finite
std::pair<torch::Tensor, torch::Tensor> playback_times(const torch::Tensor& tau, double fps);

/// Resamples a raw motion to another frame rate (SLERP on joint rotations, linear on translation,
/// via `interpolate_anchors`): frames at 0, 1/fps, … ≤ duration. Provenance frames are renumbered at the
/// new rate (source_start scaled, source_end = source_start + T − 1). @param[in] fps target rate > 0
RawMotion resample(const RawMotion& motion, double fps);

/// Plays an anchored motion back at a frame rate: frames at 0, 1/fps, … ≤ τₙ as a RawMotion.
RawMotion playback(const AnchoredMotion& motion, double fps);

/// The inverse view of `playback`: a raw motion as an anchored one with one anchor per frame
/// (τ = t / fps), so the exporters write recordings and decoded sequences as they write cycles.
AnchoredMotion frames_as_anchors(const RawMotion& motion);

/// F(χ, β): the timestamped anchor meshes, batched.
/// @param[in] body  body model (device of the inputs)
/// @param[in] theta [B,N,J,6] @param[in] gamma [B,N,3] @param[in] betas [B,NB]
/// @param[in] vertex_ids optional [K]: only these vertices
/// @return vertices [B,N,V,3] (or [B,N,K,3])
torch::Tensor anchor_meshes(BodyModelImpl& body, const torch::Tensor& theta, const torch::Tensor& gamma,
                            const torch::Tensor& betas, const torch::Tensor& vertex_ids = {});

/// Σ over anchors and vertices of ‖M − M̂‖² between the anchor meshes of two motions of the same
/// bodies (L_spatial of Section 3.3), per motion. Without pose correctives a mesh is linear in the
/// stacked joint transforms, M = K̃Ã (lbs.h), so the sum is tr(ΔÃᵀ G ΔÃ) with G = K̃ᵀK̃
/// (`BodyModelImpl::skinning_gram`): exact, and no mesh is formed; with correctives both are skinned.
/// @param[in] theta, gamma          [B,N,J,6], [B,N,3] one motion per body
/// @param[in] theta_hat, gamma_hat  [B,N,J,6], [B,N,3] the other
/// @param[in] betas                 [B,NB]
/// @param[in] vertex_ids            optional [K]: sum over these vertices only
/// @return                          [B]
torch::Tensor anchor_mesh_squared_error(BodyModelImpl& body, const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& theta_hat,
                                        const torch::Tensor& gamma_hat, const torch::Tensor& betas, const torch::Tensor& vertex_ids = {});

}  // namespace motionspace

#pragma once
/// @file motion_export.h
/// Writing decoded motions for other tools:
///  * an AMASS-style npz (`poses [T,72]`, `trans [T,3]`, `betas`, `gender`, `mocap_framerate`, plus
///    `anchor_tau [N]`, `anchor_poses [N,72]`, `anchor_trans [N,3]`, `up_axis`), played back at a
///    frame rate from the anchors, so SMPL tools open it;
///  * an animated, skinned glTF 2.0 binary (`.glb`): the shaped rest mesh, the 24-joint skeleton,
///    and one keyframe per anchor at its timestamp (rotations and root translation, LINEAR), which
///    plays in Blender and three.js at the decoded timing;
///  * per-anchor meshes (OBJ/PLY, see mesh_io.h).
#include <string>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/motion/motion.h"

namespace motionspace {

/// AMASS-style npz at `fps` (axis-angle SMPL layout, Y up as everywhere in motionspace).
void write_amass_npz(const std::string& path, const AnchoredMotion& motion, double fps);

/// Skinned, animated glb of a motion on `body` (24-joint SMPL-layout models). Vertex influences
/// are the four largest skinning weights, renormalised, as glTF requires.
void write_glb(const std::string& path, BodyModelImpl& body, const AnchoredMotion& motion, const std::string& name = "motion");

/// Which files `write_motions` writes per motion.
struct MotionOutputOptions {
  double fps = 30.0;    ///< AMASS-style npz playback rate
  bool glb = true;      ///< animated skinned glb per motion
  std::string meshes;   ///< "", "obj" or "ply": every anchor mesh
};

/// Writes `DIR/PREFIX_000.npz` (+ `.glb`, + `PREFIX_000_anchors/anchor_000.obj|ply`) per motion
/// of `m` on `body` (creating `dir`), as the CLI's sample, decode, interpolate and complete do.
/// @param[in] m       decoded motions [S,…]  @param[in] betas [S,NB]
/// @param[in] labels  per motion (missing ones empty)  @return the paths written (folders end in /)
std::vector<std::string> write_motions(const std::string& dir, const std::string& prefix, const DecodedMotion& m,
                                       const torch::Tensor& betas, const std::vector<std::string>& labels, BodyModelImpl& body,
                                       const MotionOutputOptions& options = {});

/// Writes a continuous motion (a recording, a decoded or generated sequence) frame by frame as
/// `DIR/STEM.npz` (AMASS-style at its own rate) and, with `glb`, `DIR/STEM.glb` (one keyframe per
/// frame), creating `dir`. @return the paths written
std::vector<std::string> write_recording(const std::string& dir, const std::string& stem, const RawMotion& motion, BodyModelImpl& body,
                                         bool glb = true);

}  // namespace motionspace

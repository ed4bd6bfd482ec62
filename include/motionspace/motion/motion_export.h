#pragma once
/// @file motion_export.h
/// Writing decoded motions for other tools:
///  * an AMASS-style npz (`poses [T,72]`, `trans [T,3]`, `betas`, `gender`, `mocap_framerate`, plus
///    `anchor_tau [N]`, `anchor_poses [N,72]`, `anchor_trans [N,3]`, `up_axis`), played back at a
///    frame rate from the anchors, so SMPL tools open it;
///  * an animated, skinned glTF 2.0 binary (`.glb`): the shaped rest mesh, the 24-joint skeleton,
///    and one keyframe per anchor at its timestamp (rotations and root translation, LINEAR), which
///    plays in Blender and three.js at the decoded timing;
///  * BVH on the body's skeleton, frame by frame (animation tools without glTF, retargeting rigs);
///  * per-anchor meshes (OBJ/PLY, see mesh_io.h).
#include <string>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/io/bvh.h"
#include "motionspace/motion/motion.h"

namespace motionspace {

/// AMASS-style npz at `fps` (axis-angle SMPL layout, Y up as everywhere in motionspace).
void write_amass_npz(const std::string& path, const AnchoredMotion& motion, double fps);

/// Skinned, animated glb of a motion on `body` (24-joint SMPL-layout models). Vertex influences
/// are the four largest skinning weights, renormalised, as glTF requires.
void write_glb(const std::string& path, BodyModelImpl& body, const AnchoredMotion& motion, const std::string& name = "motion");

/// How `motion_to_bvh` writes lengths.
struct BvhExportOptions {
  std::string unit = "m";  ///< "m" (SMPL's and Blender's unit) or "cm" (MotionBuilder, Mixamo, most mocap)
  /// Throws std::invalid_argument naming the field.
  void validate() const;
};

/// A motion as BVH on `body`'s skeleton (24-joint SMPL-layout models), one frame per frame of
/// `motion` at its rate:
///  * joints named as SMPL's (`pelvis` … `right_hand`), listed depth first, each leaf (head,
///    hands, feet) closed by an End Site half its bone's length beyond it;
///  * OFFSETs from the body at the motion's β: J(β)_j − J(β)_parent, the root's 0;
///  * the root's channels `Xposition Yposition Zposition Zrotation Xrotation Yrotation`, the
///    others' `Zrotation Xrotation Yrotation`: R = R_Z·R_X·R_Y (intrinsic ZXY, degrees), the
///    SMPL local rotations, whose rest frames are the world's axes as BVH's are; Z and Y angles
///    unwrapped over time (no 360° jumps); the root position is J(β)_0 + trans;
///  * Y up, the body facing +Z, as everywhere in motionspace (Blender's BVH importer turns Y up
///    to its Z up by default).
/// Forward kinematics of the file (`bvh_forward_kinematics`) gives the body's joints.
/// @param[in] motion poses [T,24,3] axis-angle, trans [T,3], betas  @return the file, ready for `save_bvh`
BvhFile motion_to_bvh(BodyModelImpl& body, const RawMotion& motion, const BvhExportOptions& options = {});

/// `save_bvh(path, motion_to_bvh(body, motion, options))`.
void write_bvh(const std::string& path, BodyModelImpl& body, const RawMotion& motion, const BvhExportOptions& options = {});

/// Which files `write_motions` writes per motion.
struct MotionOutputOptions {
  double fps = 30.0;    ///< AMASS-style npz playback rate (and the BVH's)
  bool glb = true;      ///< animated skinned glb per motion
  bool bvh = false;     ///< BVH per motion, played back at `fps` (`motion_to_bvh`)
  BvhExportOptions bvh_format;  ///< its unit
  std::string meshes;   ///< "", "obj" or "ply": every anchor mesh
};

/// Writes `DIR/PREFIX_000.npz` (+ `.glb`, + `.bvh`, + `PREFIX_000_anchors/anchor_000.obj|ply`) per motion
/// of `m` on `body` (creating `dir`), as the CLI's sample, decode, interpolate and complete do.
/// @param[in] m       decoded motions [S,…]  @param[in] betas [S,NB]
/// @param[in] labels  per motion (missing ones empty)  @return the paths written (folders end in /)
std::vector<std::string> write_motions(const std::string& dir, const std::string& prefix, const DecodedMotion& m,
                                       const torch::Tensor& betas, const std::vector<std::string>& labels, BodyModelImpl& body,
                                       const MotionOutputOptions& options = {});

/// Writes a continuous motion (a recording, a decoded or generated sequence) frame by frame as
/// `DIR/STEM.npz` (AMASS-style at its own rate), with `glb` `DIR/STEM.glb` (one keyframe per
/// frame) and with `bvh` `DIR/STEM.bvh` (metres), creating `dir`. @return the paths written
std::vector<std::string> write_recording(const std::string& dir, const std::string& stem, const RawMotion& motion, BodyModelImpl& body,
                                         bool glb = true, bool bvh = false);

}  // namespace motionspace

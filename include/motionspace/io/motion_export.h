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

#include "motionspace/body/body_model.h"
#include "motionspace/motion/motion.h"

namespace motionspace {

/// AMASS-style npz at `fps` (axis-angle SMPL layout, Y up as everywhere in motionspace).
void write_amass_npz(const std::string& path, const AnchoredMotion& motion, double fps);

/// Skinned, animated glb of a motion on `body` (24-joint SMPL-layout models). Vertex influences
/// are the four largest skinning weights, renormalised, as glTF requires.
void write_glb(const std::string& path, BodyModelImpl& body, const AnchoredMotion& motion, const std::string& name = "motion");

}  // namespace motionspace

#pragma once
/// @file procedural_parts.h
/// Private to the procedural body (src/body/): the steps of `make_procedural_body` — the
/// skeleton, the signed distance field of the body, its surface-nets mesh, the rig (skinning
/// weights and joint regressor) and the semantic shape deformations — and the small double
/// vectors they are built with (geometry construction only; all evaluation later is tensor code).
#include <torch/types.h>

#include <array>
#include <cmath>
#include <vector>

#include "motionspace/body/smpl_skeleton.h"

namespace motionspace::procedural {

/// A point or direction (m).
struct V3 {
  double x = 0, y = 0, z = 0;
};
inline V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline V3 operator-(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline V3 operator*(double s, V3 a) { return {s * a.x, s * a.y, s * a.z}; }
inline double dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline double norm(V3 a) { return std::sqrt(dot(a, a)); }
inline V3 mirror(V3 a) { return {-a.x, a.y, a.z}; }

// 3x3 matrix, row-major.
struct M3 {
  std::array<double, 9> m{};
};
inline V3 operator*(const M3& A, V3 v) {
  return {A.m[0] * v.x + A.m[1] * v.y + A.m[2] * v.z, A.m[3] * v.x + A.m[4] * v.y + A.m[5] * v.z,
          A.m[6] * v.x + A.m[7] * v.y + A.m[8] * v.z};
}

/// The SMPL joints by name (kSmplJointNames' order).
enum Joint : int {
  kPelvis, kLHip, kRHip, kSpine1, kLKnee, kRKnee, kSpine2, kLAnkle, kRAnkle, kSpine3, kLFoot, kRFoot,
  kNeck, kLCollar, kRCollar, kHead, kLShoulder, kRShoulder, kLElbow, kRElbow, kLWrist, kRWrist, kLHand, kRHand
};

constexpr double kGroundY = -1.19;  // sole height in the rest pose

/// Rest joint locations of the template (SMPL-like proportions, metres, left = +X). Right side mirrored.
std::array<V3, kSmplJoints> rest_joints();
/// End point of each joint's bone segment (its child, or a tip for leaves).
std::array<V3, kSmplJoints> bone_ends(const std::array<V3, kSmplJoints>& J);

/// One part of the body: an ellipsoid or a rounded cone, blended into the rest.
struct Primitive {
  bool ellipsoid = true;
  V3 a, b;             // ellipsoid: centre a, radii b; cone: end points a, b
  double ra = 0, rb = 0;
  int owner = 0;       // joint that owns the part (for skinning)
  double blend = 0.02; // smooth-min radius with the rest of the body
  bool sole = false;   // clipped by the ground plane (feet)
};

/// The body's parts around the rest joints `J`.
std::vector<Primitive> body_primitives(const std::array<V3, kSmplJoints>& J);

/// The body's signed distance (m, negative inside): the primitives' smooth union.
struct Field {
  std::vector<Primitive> prims;
  double operator()(V3 q) const;
  /// Central differences of the distance.
  V3 gradient(V3 q) const;
  /// The joint that owns the nearest primitive (the part a surface point belongs to).
  int owner(V3 q) const;
};

/// A triangle mesh.
struct Mesh {
  std::vector<V3> v;
  std::vector<std::array<int64_t, 3>> f;
};

/// Surface nets (Gibson 1998) of the field's zero level at grid spacing `h` (m): a vertex per
/// crossed cell, a quad of the four cells around every grid edge the surface crosses, facing out
/// of the body.
Mesh surface_nets(const Field& field, double h);
/// Each vertex's neighbours along the mesh's edges.
std::vector<std::vector<int64_t>> vertex_neighbours(const Mesh& m);
/// Projects the vertices onto the surface, then `iterations` rounds of Laplacian smoothing, each
/// projected back.
void relax(Mesh& m, const Field& field, const std::vector<std::vector<int64_t>>& nb, int iterations);

/// Skinning weights [V][J]: inverse fourth power of the distance to each bone segment among the
/// joints near the vertex's owner, `smoothing` rounds of neighbour averaging, negligible weights
/// dropped.
std::vector<std::array<double, kSmplJoints>> skinning_weights(const Mesh& m, const Field& field,
                                                              const std::array<V3, kSmplJoints>& J,
                                                              const std::array<V3, kSmplJoints>& E,
                                                              const std::vector<std::vector<int64_t>>& nb, int smoothing);
/// Joint regressor [J,V]: minimum-norm affine vertex weights reproducing each rest joint.
torch::Tensor joint_regressor(const Mesh& m, const std::array<V3, kSmplJoints>& J);

}  // namespace motionspace::procedural

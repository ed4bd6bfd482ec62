// The procedural body's signed distance field: ellipsoids and rounded cones in a smooth union.
#include "procedural_parts.h"

#include <algorithm>

namespace motionspace::procedural {
namespace {

double primitive_distance(const Primitive& p, V3 q) {
  double d;
  if (p.ellipsoid) {
    const V3 r = p.b, l = q - p.a;
    const double k0 = norm({l.x / r.x, l.y / r.y, l.z / r.z});
    const double k1 = norm({l.x / (r.x * r.x), l.y / (r.y * r.y), l.z / (r.z * r.z)});
    d = k1 > 1e-12 ? k0 * (k0 - 1.0) / k1 : -std::min({r.x, r.y, r.z});
  } else {
    const V3 ba = p.b - p.a;
    const double t = std::clamp(dot(q - p.a, ba) / dot(ba, ba), 0.0, 1.0);
    d = norm(q - (p.a + t * ba)) - (p.ra + t * (p.rb - p.ra));
  }
  if (p.sole) d = std::max(d, kGroundY - q.y);
  return d;
}

double smooth_min(double a, double b, double k) {
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - 0.25 * h * h * k;
}

}  // namespace

std::vector<Primitive> body_primitives(const std::array<V3, kSmplJoints>& J) {
  std::vector<Primitive> P;
  auto ell = [&](V3 c, V3 r, int owner, double blend = 0.03) {
    Primitive p;
    p.a = c; p.b = r; p.owner = owner; p.blend = blend;
    P.push_back(p);
  };
  auto cone = [&](V3 a, double ra, V3 b, double rb, int owner, double blend = 0.025, bool sole = false) {
    Primitive p;
    p.ellipsoid = false; p.a = a; p.b = b; p.ra = ra; p.rb = rb; p.owner = owner; p.blend = blend; p.sole = sole;
    P.push_back(p);
  };
  // Torso.
  ell({0.0, -0.235, 0.0}, {0.165, 0.115, 0.115}, kPelvis, 0.04);
  ell({0.0, -0.09, 0.015}, {0.145, 0.14, 0.11}, kSpine1, 0.05);
  ell({0.0, 0.04, 0.0}, {0.15, 0.12, 0.105}, kSpine2, 0.05);
  ell({0.0, 0.15, -0.005}, {0.165, 0.13, 0.11}, kSpine3, 0.05);
  // Neck and head.
  cone({0.0, 0.22, -0.02}, 0.062, {0.0, 0.38, 0.0}, 0.05, kNeck, 0.04);
  ell({0.0, 0.445, 0.015}, {0.078, 0.1, 0.095}, kHead, 0.03);
  ell({0.0, 0.39, 0.045}, {0.06, 0.05, 0.06}, kHead, 0.03);
  ell({0.0, 0.43, 0.105}, {0.014, 0.024, 0.02}, kHead, 0.012);
  for (int side = 0; side < 2; ++side) {
    auto s = [&](V3 v) { return side == 0 ? v : mirror(v); };
    const int o = side;  // right joints follow left ones in SMPL order
    // Buttocks and chest.
    ell(s({0.075, -0.30, -0.055}), {0.085, 0.1, 0.075}, kPelvis, 0.04);
    ell(s({0.075, 0.15, 0.06}), {0.075, 0.065, 0.05}, kSpine3, 0.04);
    // Shoulder girdle, deltoid, arm, hand.
    cone(s({0.02, 0.235, -0.02}), 0.065, J[static_cast<size_t>(kLShoulder + o)], 0.055, kLCollar + o, 0.04);
    ell(s({0.19, 0.225, -0.02}), {0.07, 0.06, 0.058}, kLShoulder + o, 0.035);
    cone(J[static_cast<size_t>(kLShoulder + o)], 0.056, J[static_cast<size_t>(kLElbow + o)], 0.042, kLShoulder + o, 0.03);
    cone(J[static_cast<size_t>(kLElbow + o)], 0.041, J[static_cast<size_t>(kLWrist + o)], 0.029, kLElbow + o, 0.02);
    ell(s({0.75, 0.218, -0.03}), {0.055, 0.021, 0.047}, kLWrist + o, 0.015);
    ell(s({0.83, 0.215, -0.03}), {0.055, 0.017, 0.045}, kLHand + o, 0.015);
    cone(s({0.715, 0.212, 0.0}), 0.018, s({0.775, 0.208, 0.05}), 0.016, kLWrist + o, 0.012);
    // Leg and foot.
    cone(J[static_cast<size_t>(kLHip + o)], 0.092, J[static_cast<size_t>(kLKnee + o)], 0.058, kLHip + o, 0.02);
    cone(J[static_cast<size_t>(kLKnee + o)], 0.056, J[static_cast<size_t>(kLAnkle + o)], 0.037, kLKnee + o, 0.02);
    ell(s({0.105, -0.83, -0.025}), {0.05, 0.12, 0.05}, kLKnee + o, 0.03);
    cone(s({0.11, -1.15, -0.065}), 0.042, s({0.125, -1.158, 0.135}), 0.034, kLAnkle + o, 0.025, true);
  }
  return P;
}

double Field::operator()(V3 q) const {
  double d = primitive_distance(prims[0], q);
  for (size_t i = 1; i < prims.size(); ++i) d = smooth_min(d, primitive_distance(prims[i], q), prims[i].blend);
  return d;
}
V3 Field::gradient(V3 q) const {
  const double e = 1e-4;
  return {((*this)({q.x + e, q.y, q.z}) - (*this)({q.x - e, q.y, q.z})) / (2 * e),
          ((*this)({q.x, q.y + e, q.z}) - (*this)({q.x, q.y - e, q.z})) / (2 * e),
          ((*this)({q.x, q.y, q.z + e}) - (*this)({q.x, q.y, q.z - e})) / (2 * e)};
}
int Field::owner(V3 q) const {
  int best = 0;
  double bd = 1e30;
  for (const auto& p : prims) {
    const double d = primitive_distance(p, q);
    if (d < bd) { bd = d; best = p.owner; }
  }
  return best;
}

}  // namespace motionspace::procedural

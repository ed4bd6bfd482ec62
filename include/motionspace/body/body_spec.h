#pragma once
/// @file body_spec.h
/// Body SPEC strings of the CLI: `procedural` (built in) or `smpl:PATH.npz` (any SMPL-family or
/// motionspace-written model.npz; a bare `PATH.npz` is accepted too).
#include <string>

#include "motionspace/body/body_model.h"

namespace motionspace {

/// The data of the body a SPEC names. The procedural body is built once per process and cached.
/// Throws ParseError for an unknown SPEC or an unreadable file.
BodyModelData load_body_data(const std::string& spec);

/// `load_body_data` wrapped in a BodyModel on `device`.
BodyModel load_body(const std::string& spec, torch::Device device = torch::kCPU);

}  // namespace motionspace

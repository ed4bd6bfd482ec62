#pragma once
/// @file pose_spec.h
/// Pose SPEC strings of the CLI (`body export|render --pose`): one pose of a body from a name or a file.
#include <torch/types.h>

#include <string>
#include <utility>

#include "motionspace/body/body_model.h"

namespace motionspace {

/// Local joint rotations [1,24,3,3] and translation [1,3] (on the body's device) of a pose SPEC:
/// `tpose`, `apose`, `walk`, `run` (a frame of the synthetic generator, by default a quarter
/// cycle), a motionspace raw dataset `FILE.npz` (motion `motion`, frame `frame`) or an
/// AMASS-style npz with `poses [T,72|156|165]` (frame `frame`). `frame` < 0 takes the default.
/// @throws ParseError naming the file and what is out of range
std::pair<torch::Tensor, torch::Tensor> load_pose(const std::string& spec, BodyModelImpl& body, int64_t motion = 0, int64_t frame = -1);

}  // namespace motionspace

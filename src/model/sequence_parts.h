#pragma once
/// @file sequence_parts.h
/// Private to the latent sequences (src/model/): what encoding (sequence_encoding.cpp) and
/// decoding (sequence_decoding.cpp) share, defined in latent_sequence.cpp.
#include <torch/types.h>

#include "motionspace/body/body_model.h"

namespace motionspace::sequence_detail {

/// J₀(β): the rest location of the pelvis [3] (float, CPU).
torch::Tensor root_offset(BodyModelImpl& body, const torch::Tensor& betas);

}  // namespace motionspace::sequence_detail

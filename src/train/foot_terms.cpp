#include "motionspace/train/foot_terms.h"

namespace motionspace {

torch::Tensor foot_contact_loss(const torch::Tensor& joints, const torch::Tensor& tau, const torch::Tensor& foot_joints) {
  const int64_t N = joints.size(1);
  auto feet = joints.index_select(2, foot_joints);  // [B,N,4,3]
  auto height = feet.select(3, 1).detach();
  height = height - std::get<0>(height.min(1, true));
  auto down = torch::exp(-(height.narrow(2, 0, 2) + height.narrow(2, 2, 2)) / 0.01);  // [B,N,2] per foot
  auto w = torch::cat({down, down}, 2);                                                // ankles, then feet
  auto w_step = torch::minimum(w.narrow(1, 1, N - 1), w.narrow(1, 0, N - 1));
  auto dt = (tau.narrow(1, 1, N - 1) - tau.narrow(1, 0, N - 1)).detach().clamp_min(1e-4).unsqueeze(-1);
  auto step = feet.narrow(1, 1, N - 1) - feet.narrow(1, 0, N - 1);
  auto horizontal_sq = step.select(3, 0).pow(2) + step.select(3, 2).pow(2);
  return (w_step * horizontal_sq / dt).sum({1, 2}).mean();
}

torch::Tensor foot_skate_loss(const torch::Tensor& joints, const torch::Tensor& tau, const torch::Tensor& foot_joints) {
  const int64_t N = joints.size(1);
  const int64_t B = joints.size(0);
  auto lowest = std::get<0>(joints.select(3, 1).detach().flatten(1).min(1)).view({B, 1, 1});  // [B,1,1]
  auto toes = joints.index_select(2, foot_joints.narrow(0, 2, 2));                           // [B,N,2,3]
  auto height = toes.select(3, 1) - lowest;                                                    // [B,N,2]
  auto step_height = torch::maximum(height.narrow(1, 1, N - 1), height.narrow(1, 0, N - 1));
  auto low = torch::sigmoid((0.05 - step_height) / 0.01);
  auto dt = (tau.narrow(1, 1, N - 1) - tau.narrow(1, 0, N - 1)).detach().clamp_min(1e-4).unsqueeze(-1);
  auto step = toes.narrow(1, 1, N - 1) - toes.narrow(1, 0, N - 1);
  auto speed = (step.select(3, 0).pow(2) + step.select(3, 2).pow(2) + 1e-12).sqrt() / dt;  // [B,N-1,2]
  return (low * torch::relu(speed - 0.5).pow(2) * dt).sum({1, 2}).mean();
}

torch::Tensor foot_stance_loss(const torch::Tensor& feet, const torch::Tensor& data_feet, const torch::Tensor& tau) {
  const int64_t B = feet.size(0), N = feet.size(1);
  auto height = data_feet.select(3, 1).detach();                                        // [B,N,K]
  height = height - std::get<0>(height.flatten(1).min(1)).view({B, 1, 1});
  auto step_height = torch::maximum(height.narrow(1, 1, N - 1), height.narrow(1, 0, N - 1));
  auto w = torch::exp(-step_height / 0.01);                                             // [B,N-1,K]
  auto dt = (tau.narrow(1, 1, N - 1) - tau.narrow(1, 0, N - 1)).detach().clamp_min(1e-4).unsqueeze(-1);
  auto step = feet.narrow(1, 1, N - 1) - feet.narrow(1, 0, N - 1);
  auto horizontal_sq = step.select(3, 0).pow(2) + step.select(3, 2).pow(2);
  return (w * horizontal_sq / dt).mean(2).sum(1).mean();
}

}  // namespace motionspace

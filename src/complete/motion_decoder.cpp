// The spaces a completion searches (the CVAE's decoder, the PCA baseline's) and the rigid
// transform it folds into their motions.
#include "motionspace/complete/completion.h"

#include "motionspace/geometry/rotation.h"

namespace motionspace {

DecodedMotion apply_rigid(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas, const torch::Tensor& yaw,
                          const torch::Tensor& translation) {
  auto R = rotation_about_y(yaw.reshape({1})).reshape({1, 1, 3, 3});             // [1,1,3,3]
  auto root = rotation_6d_to_matrix(m.theta.select(2, 0));                         // [B,N,3,3]
  auto theta = m.theta.clone();
  theta.select(2, 0).copy_(matrix_to_rotation_6d(torch::matmul(R, root)));
  auto J0 = body.rest_joints(betas).select(1, 0).unsqueeze(1);                    // [B,1,3]
  auto gamma = torch::matmul(m.gamma + J0, R.reshape({3, 3}).t()) - J0 + translation.reshape({1, 1, 3});
  return {theta, gamma, m.tau};
}

MotionDecoder MotionDecoder::from_cvae(CvaeImpl& model, int64_t num_betas) {
  MotionDecoder d;
  d.latent_dim = model.options().latent_dim();
  d.beta_dim = std::min<int64_t>(model.options().beta_dim(), num_betas);
  d.decode = [&model](const torch::Tensor& z, const torch::Tensor& betas) { return model.decode(z, betas); };
  d.encode = [&model](const DecodedMotion& chi, const torch::Tensor&) { return model.encode(chi.theta, chi.gamma, chi.tau).first; };
  return d;
}

MotionDecoder MotionDecoder::from_pca(const PcaBaseline& pca, int64_t beta_dim) {
  MotionDecoder d;
  d.latent_dim = pca.components();
  d.beta_dim = beta_dim;
  d.decode = [&pca](const torch::Tensor& z, const torch::Tensor&) { return pca.decode(z * pca.coefficient_std()); };
  d.encode = [&pca](const DecodedMotion& chi, const torch::Tensor& betas) {
    return (pca.project(chi.theta, chi.gamma, chi.tau, betas) / pca.coefficient_std()).to(torch::kFloat);
  };
  return d;
}

}  // namespace motionspace

#pragma once
/// @file train_step.h
/// One optimisation step of the two training phases (Section 3.3): the function `train` runs for
/// every batch and `bench/` times, so a benchmark of it is a benchmark of training.
#include <torch/types.h>

#include <map>
#include <memory>
#include <string>

#include "motionspace/body/body_model.h"
#include "motionspace/model/cvae.h"
#include "motionspace/train/distributed.h"
#include "motionspace/train/fused_adam.h"
#include "motionspace/train/gradnorm.h"

namespace motionspace {

struct TrainConfig;

/// A batch of anchored motions on the training device.
struct MotionBatch {
  torch::Tensor theta;  ///< [B,N,J,6]
  torch::Tensor gamma;  ///< [B,N,3]
  torch::Tensor tau;    ///< [B,N]
  torch::Tensor betas;  ///< [B,NB]
};

/// What one step computed, as device scalars (reading them is the caller's host sync).
struct StepLosses {
  torch::Tensor total;                          ///< Σ ωᵢ Lᵢ + ω_KL L_KL
  std::map<std::string, torch::Tensor> parts;   ///< kl, time and pose, trans (phase 1) or spatial (phase 2)
  /// The loss or a gradient was NaN/Inf: nothing was updated (the step is skipped).
  bool skipped = false;
};

/// The step of both phases with its optimiser and GradNorm state:
///  phase 1: L_init = ω_pose L_pose + ω_trans L_trans + ω_time L_time + ω_KL L_KL on χ in units of
///           each feature's training-set standard deviation;
///  phase 2: L = ω_spatial L_spatial + ω_time L_time + ω_KL L_KL, L_spatial the squared vertex
///           error of the anchor meshes (on `spatial_vertices` rows, rescaled to the full mesh).
/// Each squared error is summed over a motion's elements and averaged over the batch. One backward
/// of the weighted sum serves both the update and GradNorm: the model records the gradient each
/// output head sends to the shared layer (`SharedLayerTap`), and each term's gradient norm on
/// the layer follows from its heads' share, so nothing is differentiated twice.
///
/// With a `Communicator` (data-parallel training) each rank computes its `BatchShard` of the
/// global batch, weighting its loss by its share of the rows, and the gradients, GradNorm's
/// per-term gradients at the shared layer and the loss values are summed over the ranks before
/// the update: every rank then holds the global batch's gradient and takes the same step.
class TrainStep {
 public:
  /// @param[in] model  the CVAE (its statistics set)  @param[in] body the body model
  /// @param[in] config training configuration  @param[in] stats the training set's statistics
  /// (their standard deviations are phase 1's units)  @param[in] device where the batches live
  /// @param[in] communicator the data-parallel job this process is a rank of (null: one process)
  TrainStep(Cvae model, BodyModelImpl& body, const TrainConfig& config, const MotionStats& stats, torch::Device device,
            std::shared_ptr<Communicator> communicator = nullptr);
  ~TrainStep();

  /// Fresh Adam at the phase's initial learning rate and fresh GradNorm weights for `phase` (1 or 2).
  void start_phase(int phase);
  /// Sets the learning rate of the current optimiser (the cosine schedule).
  void set_learning_rate(double lr);
  /// One step on the global `batch`: forward (of this rank's shard), losses, backward, the sum
  /// over ranks, GradNorm update, clipping and Adam; skipped (`StepLosses::skipped`) when the
  /// loss or a gradient is not finite. @return the global batch's losses
  StepLosses run(const MotionBatch& batch);
  /// Seconds the last step spent on GradNorm's own work: the terms' gradient norms and the update.
  double last_gradnorm_seconds() const { return last_gradnorm_seconds_; }
  /// Seconds the last step waited for the sum over ranks (0 in one process).
  double last_communication_seconds() const { return last_communication_seconds_; }

  int phase() const { return phase_; }
  torch::optim::Adam& optimizer() { return *optimizer_; }
  GradNorm& gradnorm() { return *gradnorm_; }
  /// Names of the GradNorm-weighted terms of the current phase, in weight order.
  std::vector<std::string> weighted_terms() const;
  /// The vertex rows L_spatial is evaluated on (undefined = all).
  const torch::Tensor& spatial_vertex_ids() const { return spatial_ids_; }

 private:
  StepLosses phase1_losses(const CvaeOutput& out, const MotionBatch& batch);
  StepLosses phase2_losses(const CvaeOutput& out, const MotionBatch& batch);
  /// The gradients at the shared layer of each weighted term, from the heads its outputs leave by.
  std::vector<torch::Tensor> term_shared_gradients();
  /// Sums over ranks of the parameters' gradients, `term_gradients` and the losses (each rank's
  /// share-weighted), in place.
  void reduce_across_ranks(StepLosses& losses, double share, std::vector<torch::Tensor>& term_gradients);
  /// GradNorm's update from the step's losses and the norms of the terms' gradients at the shared layer.
  void update_gradnorm(const StepLosses& losses, const std::vector<torch::Tensor>& norms);

  Cvae model_;
  BodyModel body_;
  std::unique_ptr<TrainConfig> config_;
  torch::Tensor theta_std_, gamma_std_, tau_std_;  // [N,J,6], [N,3], [N]
  torch::Tensor spatial_ids_;                      // [K] or undefined
  torch::Tensor foot_joints_;                      // [4] the ankle and foot joints of the contact term
  torch::Tensor foot_vertex_ids_;                  // [K] the foot surface of the stance term (when weighted)
  double vertex_scale_ = 1.0;                      // V / K
  int phase_ = 1;
  std::unique_ptr<FusedAdam> optimizer_;
  std::unique_ptr<GradNorm> gradnorm_;
  torch::Device device_;
  std::shared_ptr<Communicator> communicator_;
  double last_gradnorm_seconds_ = 0, last_communication_seconds_ = 0;
};

}  // namespace motionspace

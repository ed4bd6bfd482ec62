#pragma once
// motionspace.MotionSpace, shared by the files that add its methods.
#include <string>

#include "bindings.h"
#include "motionspace/complete/completion.h"
#include "motionspace/train/trainer.h"

namespace motionspace::python {

/// A trained run with its body, on one device.
struct MotionSpace {
  std::string run_dir;
  TrainedModel trained;
  BodyModel body{nullptr};
  torch::Device device = torch::kCPU;

  int64_t latent_dim() const { return trained.config.model.latent_dim(); }
  int64_t num_anchors() const { return trained.config.model.num_anchors(); }
};

/// β [count, NB] for a trained space: None gives the mean of its training bodies (zeros for a run
/// that keeps none), a tensor [NB] is repeated, [count,k] zero-padded.
torch::Tensor betas_for(const MotionSpace& s, const py::object& betas, int64_t count);
/// An anchored dataset argument: a dict (as load_dataset gives) or a path (raw files are anchored).
AnchoredDataset to_anchored(MotionSpace& s, const py::object& data);

/// The completion's candidate starts from the run's training motions (as `motionspace complete`):
/// `count` prototypes of the training codes of `train_data` (None: the run's record).
void add_candidate_starts(MotionSpace& s, const py::object& train_data, int64_t count, CompletionInput& in);
/// The observations as `motionspace complete` reads them, from tensors or from its files.
Observations observations(const MotionSpace& s, const py::object& scans, const py::object& markers, const py::object& marker_vertices,
                          const py::object& times, const py::object& frames);

/// Adds encode_sequence, decode_sequence, generate, complete_sequence, sequence_error and sequence_continuity.
void bind_sequence(py::class_<MotionSpace>& space);

}  // namespace motionspace::python

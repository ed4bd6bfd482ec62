#pragma once
/// @file distributed.h
/// Data-parallel training on LibTorch's own distributed engine, c10d: one process per rank, a
/// `c10d::TCPStore` hosted by rank 0 for the rendezvous, Gloo for CPU tensors and NCCL for CUDA
/// tensors when built against a CUDA LibTorch (`distributed_backends()` tells which this build has).
///
/// The C++ frontend has no DistributedDataParallel module: `train` computes its share of each
/// global batch, then all-reduces the flattened gradients in buckets (`Communicator::all_reduce_sum`)
/// before the optimiser step, so every rank takes the same step (docs/distributed.md).
#include <torch/types.h>

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace motionspace {

/// Where a rank is in its job; read the torchrun way (`from_environment`), flags may override.
struct DistributedOptions {
  std::string master_addr = "127.0.0.1";  ///< host of rank 0, which serves the TCPStore (MASTER_ADDR)
  int master_port = 29500;                ///< its port (MASTER_PORT)
  int world_size = 1;                     ///< processes in the job (WORLD_SIZE); 1 = not distributed
  int rank = 0;                           ///< this process, 0 … world_size − 1 (RANK)
  int local_rank = 0;                     ///< this process on its machine: picks cuda:LOCAL_RANK (LOCAL_RANK)
  /// "gloo", "nccl" or "auto": NCCL for a CUDA device when this build has it, Gloo otherwise.
  std::string backend = "auto";
  /// Seconds a collective waits for a peer before it fails: a rank that dies or hangs ends the
  /// others with an error instead of a hang.
  double timeout_s = 300;
  /// Seconds the ranks wait for each other to join (ranks of a job start at different times).
  double rendezvous_timeout_s = 300;
  /// Largest gradient bucket all-reduced at once (MB), as DistributedDataParallel's bucket_cap_mb.
  double bucket_mb = 25;

  /// MASTER_ADDR, MASTER_PORT, WORLD_SIZE, RANK, LOCAL_RANK over the defaults. Throws
  /// std::invalid_argument naming the variable whose value is not a number.
  static DistributedOptions from_environment();
  bool enabled() const { return world_size > 1; }
  void validate() const;  ///< throws std::invalid_argument
};

/// The backends this build can use: {"gloo"} on a CPU LibTorch, {"gloo", "nccl"} with USE_C10D_NCCL.
std::vector<std::string> distributed_backends();

/// A failed collective or rendezvous: a peer died, hung past the timeout, or disagrees.
class DistributedError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// One rank's connection to its job: the store and the process group. Every collective is called
/// by all ranks in the same order; each throws DistributedError when a peer fails or times out.
class Communicator {
 public:
  /// Joins the job (blocks until all `world_size` ranks arrived or the timeout passed).
  /// @param[in] options the rank and rendezvous  @param[in] device where the tensors to reduce live
  Communicator(const DistributedOptions& options, torch::Device device);
  ~Communicator();

  int rank() const { return options_.rank; }
  int world_size() const { return options_.world_size; }
  const DistributedOptions& options() const { return options_; }
  const std::string& backend() const { return backend_; }

  /// Σ over ranks, in place, of float tensors on the device: flattened into buckets of at most
  /// `bucket_mb`, all buckets in flight together. Every rank ends with the same bytes.
  void all_reduce_sum(const std::vector<torch::Tensor>& tensors);
  /// Overwrites `tensors` (in place) with rank 0's values.
  void broadcast(const std::vector<torch::Tensor>& tensors);
  /// Rank 0's bytes on every rank (other ranks' `bytes` are ignored).
  std::string broadcast_bytes(const std::string& bytes);
  /// Whether any rank passed true (a stop request seen by one rank stops all at the same step).
  bool any(bool value);
  /// Every rank's value, by rank.
  std::vector<int64_t> all_gather(int64_t value);
  /// Throws DistributedError naming `what` and the first rank whose `value` differs from rank 0's.
  void check_same_on_all_ranks(int64_t value, const std::string& what);

 private:
  struct Impl;
  DistributedOptions options_;
  std::string backend_;
  torch::Device device_;
  std::unique_ptr<Impl> impl_;
  bool failed_ = false;  ///< a collective failed: the group is not joined at destruction
};

/// A TCP port on 127.0.0.1 that nothing listens on now (the kernel's pick), for a one-machine job.
int free_loopback_port();

/// A 64-bit fingerprint of the tensors' bytes (contents and shapes): equal fingerprints mean
/// bit-identical tensors but for a 2⁻⁶⁴ chance. Ranks compare their parameters with it.
uint64_t tensor_fingerprint(const std::vector<torch::Tensor>& tensors);

/// The rows [begin, begin + count) of a global batch of `global_count` rows that `rank` of
/// `world_size` computes: contiguous, sizes differing by at most one.
struct BatchShard {
  int64_t begin = 0, count = 0;
  static BatchShard of(int64_t global_count, int rank, int world_size);
};

}  // namespace motionspace

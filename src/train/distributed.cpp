#include "motionspace/train/distributed.h"

#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#ifdef USE_C10D_NCCL
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#endif

#include <fmt/format.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <stdexcept>

namespace motionspace {
namespace {

int env_int(const char* name, int fallback) {
  const char* text = std::getenv(name);
  if (!text || !*text) return fallback;
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(text, &end, 10);
  if (*end != '\0' || errno == ERANGE || v < std::numeric_limits<int>::min() || v > std::numeric_limits<int>::max())
    throw std::invalid_argument(fmt::format("environment {}: expected an integer, got '{}'", name, text));
  return static_cast<int>(v);
}

std::string first_line(const std::string& text) { return text.substr(0, text.find('\n')); }

std::chrono::milliseconds to_milliseconds(double seconds) { return std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000)); }

bool is_loopback(const std::string& host) { return host == "127.0.0.1" || host == "localhost" || host == "::1"; }

/// The network device Gloo's ranks connect through: GLOO_SOCKET_IFNAME as torch.distributed
/// reads it, loopback for a one-machine job on 127.0.0.1, else the interface of this host's name.
std::shared_ptr<::gloo::transport::Device> gloo_device(const DistributedOptions& o) {
  if (const char* ifname = std::getenv("GLOO_SOCKET_IFNAME"); ifname && *ifname)
    return c10d::ProcessGroupGloo::createDeviceForInterface(ifname);
  if (is_loopback(o.master_addr)) return c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1");
  return c10d::ProcessGroupGloo::createDefaultDevice();
}

}  // namespace

DistributedOptions DistributedOptions::from_environment() {
  DistributedOptions o;
  if (const char* addr = std::getenv("MASTER_ADDR"); addr && *addr) o.master_addr = addr;
  o.master_port = env_int("MASTER_PORT", o.master_port);
  o.world_size = env_int("WORLD_SIZE", o.world_size);
  o.rank = env_int("RANK", o.rank);
  o.local_rank = env_int("LOCAL_RANK", o.local_rank);
  return o;
}

void DistributedOptions::validate() const {
  auto fail = [](const std::string& m) { throw std::invalid_argument("distributed: " + m); };
  if (world_size < 1) fail(fmt::format("world size must be >= 1, got {}", world_size));
  if (rank < 0 || rank >= world_size) fail(fmt::format("rank must be in [0, {}), got {}", world_size, rank));
  if (local_rank < 0) fail(fmt::format("local rank must be >= 0, got {}", local_rank));
  if (master_port < 1 || master_port > 65535) fail(fmt::format("master port must be in [1, 65535], got {}", master_port));
  if (master_addr.empty()) fail("master address is empty");
  if (backend != "auto" && backend != "gloo" && backend != "nccl") fail("backend must be auto, gloo or nccl, got '" + backend + "'");
  if (!(timeout_s > 0) || !(rendezvous_timeout_s > 0)) fail(fmt::format("timeouts must be > 0 s, got {} and {}", timeout_s, rendezvous_timeout_s));
  if (!(bucket_mb > 0)) fail(fmt::format("bucket size must be > 0 MB, got {}", bucket_mb));
}

std::vector<std::string> distributed_backends() {
#ifdef USE_C10D_NCCL
  return {"gloo", "nccl"};
#else
  return {"gloo"};
#endif
}

BatchShard BatchShard::of(int64_t global_count, int rank, int world_size) {
  const int64_t base = global_count / world_size, extra = global_count % world_size;
  BatchShard s;
  s.begin = rank * base + std::min<int64_t>(rank, extra);
  s.count = base + (rank < extra ? 1 : 0);
  return s;
}

int free_loopback_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw DistributedError(std::string("free_loopback_port: socket: ") + std::strerror(errno));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof addr;
  const bool ok = ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0;
  ::close(fd);
  if (!ok) throw DistributedError(std::string("free_loopback_port: bind: ") + std::strerror(errno));
  return ntohs(addr.sin_port);
}

uint64_t tensor_fingerprint(const std::vector<torch::Tensor>& tensors) {
  // FNV-1a over 64-bit words: fast enough for a model's parameters once per epoch.
  uint64_t h = 1469598103934665603ull;
  auto mix = [&h](uint64_t word) {
    h ^= word;
    h *= 1099511628211ull;
  };
  for (const auto& t : tensors) {
    const auto c = t.detach().to(torch::kCPU).contiguous();
    for (int64_t d : c.sizes()) mix(static_cast<uint64_t>(d));
    const auto* bytes = static_cast<const unsigned char*>(c.data_ptr());
    const size_t n = c.numel() * c.element_size();
    size_t i = 0;
    for (; i + 8 <= n; i += 8) {
      uint64_t word;
      std::memcpy(&word, bytes + i, 8);
      mix(word);
    }
    for (; i < n; ++i) mix(bytes[i]);
  }
  return h;
}

struct Communicator::Impl {
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::ProcessGroup> group;
};

Communicator::Communicator(const DistributedOptions& options, torch::Device device)
    : options_(options), device_(device), impl_(std::make_unique<Impl>()) {
  options_.validate();
  const bool have_nccl = distributed_backends().size() > 1;
  backend_ = options_.backend == "auto" ? (device.is_cuda() && have_nccl ? "nccl" : "gloo") : options_.backend;
  if (backend_ == "nccl" && !have_nccl)
    throw std::invalid_argument("distributed: this build has no NCCL (LibTorch without CUDA); use the gloo backend");
  const std::string where = fmt::format("rank {} of {}, store {}:{}", options_.rank, options_.world_size, options_.master_addr, options_.master_port);
  try {
    c10d::TCPStoreOptions store_options;
    store_options.port = static_cast<uint16_t>(options_.master_port);
    store_options.isServer = options_.rank == 0;
    store_options.numWorkers = static_cast<size_t>(options_.world_size);
    store_options.waitWorkers = true;
    store_options.timeout = to_milliseconds(options_.rendezvous_timeout_s);
    impl_->store = c10::make_intrusive<c10d::TCPStore>(options_.master_addr, store_options);
#ifdef USE_C10D_NCCL
    if (backend_ == "nccl") {
      auto nccl_options = c10d::ProcessGroupNCCL::Options::create();
      nccl_options->timeout = to_milliseconds(options_.timeout_s);
      impl_->group = c10::make_intrusive<c10d::ProcessGroupNCCL>(impl_->store, options_.rank, options_.world_size, nccl_options);
    }
#endif
    if (backend_ == "gloo") {
      // The store above waits the rendezvous timeout for the ranks to join; the group's timeout
      // is every collective's (Gloo 1.13 reads it rather than the per-call options).
      auto gloo_options = c10d::ProcessGroupGloo::Options::create(to_milliseconds(options_.timeout_s));
      gloo_options->devices.push_back(gloo_device(options_));
      impl_->group = c10::make_intrusive<c10d::ProcessGroupGloo>(impl_->store, options_.rank, options_.world_size, gloo_options);
    }
  } catch (const std::exception& e) {
    throw DistributedError(fmt::format("distributed rendezvous failed ({}, timeout {} s): {}", where, options_.rendezvous_timeout_s, first_line(e.what())));
  }
}

Communicator::~Communicator() {
  // After a failed collective the group's threads may still wait on a dead or hung peer, and its
  // destructor would join them: leave the group to the process's end instead.
  if (failed_) {
    impl_->group.release();
    impl_->store.release();
  }
}

namespace {

/// Waits for every work; a failed one becomes a DistributedError that says what to suspect.
void wait_all(const std::vector<c10::intrusive_ptr<c10d::Work>>& works, const Communicator& c, bool& failed, const char* what) {
  try {
    for (const auto& w : works) w->wait();
  } catch (const std::exception& e) {
    failed = true;
    throw DistributedError(fmt::format("distributed {} failed on rank {} of {} ({}): a peer rank died, hung for more than {} s "
                                       "or left the job: {}",
                                       what, c.rank(), c.world_size(), c.backend(), c.options().timeout_s, first_line(e.what())));
  }
}

}  // namespace

void Communicator::all_reduce_sum(const std::vector<torch::Tensor>& tensors) {
  torch::NoGradGuard no_grad;
  const int64_t bucket_bytes = std::max<int64_t>(1, static_cast<int64_t>(options_.bucket_mb * 1e6));
  std::vector<std::vector<torch::Tensor>> buckets;  // members of each bucket
  std::vector<std::vector<at::Tensor>> flats;       // what is reduced: the bucket's concatenation
  int64_t filled = 0;
  for (const auto& t : tensors) {
    const int64_t bytes = t.numel() * static_cast<int64_t>(t.element_size());
    // A bucket holds one dtype (it is reduced as one tensor).
    if (buckets.empty() || filled + bytes > bucket_bytes || buckets.back().back().scalar_type() != t.scalar_type()) {
      buckets.emplace_back();
      filled = 0;
    }
    buckets.back().push_back(t);
    filled += bytes;
  }
  std::vector<c10::intrusive_ptr<c10d::Work>> works;
  flats.reserve(buckets.size());
  for (const auto& members : buckets) {
    std::vector<torch::Tensor> views;
    for (const auto& m : members) views.push_back(m.reshape({-1}));
    // A lone contiguous tensor is reduced where it lies; a group travels as one flat copy.
    flats.push_back({members.size() == 1 && members[0].is_contiguous() ? members[0] : torch::cat(views)});
    c10d::AllreduceOptions reduce_options;
    reduce_options.timeout = to_milliseconds(options_.timeout_s);
    works.push_back(impl_->group->allreduce(flats.back(), reduce_options));
  }
  wait_all(works, *this, failed_, "all-reduce");
  for (size_t b = 0; b < buckets.size(); ++b) {
    if (buckets[b].size() == 1 && flats[b][0].data_ptr() == buckets[b][0].data_ptr()) continue;
    int64_t offset = 0;
    for (const auto& m : buckets[b]) {
      m.copy_(flats[b][0].narrow(0, offset, m.numel()).view_as(m));
      offset += m.numel();
    }
  }
}

void Communicator::broadcast(const std::vector<torch::Tensor>& tensors) {
  torch::NoGradGuard no_grad;
  std::vector<std::vector<at::Tensor>> sent;
  sent.reserve(tensors.size());
  std::vector<c10::intrusive_ptr<c10d::Work>> works;
  for (const auto& t : tensors) {
    sent.push_back({t.is_contiguous() ? t : t.contiguous()});
    c10d::BroadcastOptions broadcast_options;
    broadcast_options.timeout = to_milliseconds(options_.timeout_s);
    works.push_back(impl_->group->broadcast(sent.back(), broadcast_options));
  }
  wait_all(works, *this, failed_, "broadcast");
  for (size_t i = 0; i < tensors.size(); ++i)
    if (sent[i][0].data_ptr() != tensors[i].data_ptr()) tensors[i].copy_(sent[i][0]);
}

std::string Communicator::broadcast_bytes(const std::string& bytes) {
  auto size = torch::full({1}, static_cast<int64_t>(bytes.size()), torch::TensorOptions().dtype(torch::kLong).device(device_));
  broadcast({size});
  const int64_t n = size.item<int64_t>();
  auto data = torch::empty({n}, torch::TensorOptions().dtype(torch::kByte));
  if (options_.rank == 0) std::memcpy(data.data_ptr(), bytes.data(), bytes.size());
  data = data.to(device_);
  broadcast({data});
  data = data.to(torch::kCPU);
  return std::string(static_cast<const char*>(data.data_ptr()), static_cast<size_t>(n));
}

bool Communicator::any(bool value) {
  auto flag = torch::full({1}, value ? 1.0f : 0.0f, torch::TensorOptions().device(device_));
  all_reduce_sum({flag});
  return flag.item<float>() > 0;
}

std::vector<int64_t> Communicator::all_gather(int64_t value) {
  const auto opts = torch::TensorOptions().dtype(torch::kLong).device(device_);
  std::vector<at::Tensor> input{torch::full({1}, value, opts)};
  std::vector<std::vector<at::Tensor>> output(1);
  for (int r = 0; r < options_.world_size; ++r) output[0].push_back(torch::empty({1}, opts));
  c10d::AllgatherOptions gather_options;
  gather_options.timeout = to_milliseconds(options_.timeout_s);
  wait_all({impl_->group->allgather(output, input, gather_options)}, *this, failed_, "all-gather");
  std::vector<int64_t> values;
  for (const auto& t : output[0]) values.push_back(t.item<int64_t>());
  return values;
}

void Communicator::check_same_on_all_ranks(int64_t value, const std::string& what) {
  const auto values = all_gather(value);
  for (size_t r = 1; r < values.size(); ++r)
    if (values[r] != values[0])
      throw DistributedError(fmt::format("distributed: {} on rank {} differs from rank 0's ({:#x} vs {:#x})", what, r,
                                         static_cast<uint64_t>(values[r]), static_cast<uint64_t>(values[0])));
}

}  // namespace motionspace

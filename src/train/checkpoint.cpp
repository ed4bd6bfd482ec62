// The checkpoint files of a training run.
#include "checkpoint.h"

#include <ATen/CPUGeneratorImpl.h>

#include <filesystem>

#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"

namespace motionspace::checkpoint {
namespace {
namespace fs = std::filesystem;

torch::Tensor string_to_tensor(const std::string& s) {
  return torch::from_blob(const_cast<char*>(s.data()), {static_cast<int64_t>(s.size())}, torch::kByte).clone();
}
std::string tensor_to_string(const torch::Tensor& t) {
  auto c = t.contiguous();
  return std::string(reinterpret_cast<const char*>(c.data_ptr<uint8_t>()), static_cast<size_t>(c.numel()));
}

}  // namespace

using json = nlohmann::json;

void save_checkpoint(const std::string& path, CvaeImpl& model, torch::optim::Adam& optimizer, const GradNorm& gradnorm,
                     const RunState& st, const TrainConfig& config, at::Generator& shuffle_gen) {
  torch::serialize::OutputArchive a;
  torch::serialize::OutputArchive m;
  model.save(m);
  a.write("model", m);
  torch::serialize::OutputArchive o;
  optimizer.save(o);
  a.write("optimizer", o);
  gradnorm.save(a);
  json meta = {{"format", "motionspace.checkpoint.v1"}, {"phase", st.phase}, {"epoch", st.epoch}, {"step", st.step},
               {"best_phase1", st.best_phase1}, {"best_phase2", st.best_phase2}, {"log", st.log}, {"config", config.to_json()},
               {"step_time", st.step_time}, {"gradnorm_time", st.gradnorm_time},
               {"communication_time", st.communication_time}, {"steps", st.steps}};
  a.write("meta", string_to_tensor(meta.dump()));
  a.write("rng_global", at::detail::getDefaultCPUGenerator().get_state());
  a.write("rng_shuffle", shuffle_gen.get_state());
  a.write("permutation", st.permutation.defined() ? st.permutation.to(torch::kCPU) : torch::empty({0}, torch::kLong));
  // Serialised in memory and written by us: LibTorch's file writer aborts the process (an error
  // thrown from its destructor) when a write fails half-way, e.g. at a file-size limit.
  std::string bytes;
  a.save_to([&bytes](const void* data, size_t size) {
    bytes.append(static_cast<const char*>(data), size);
    return size;
  });
  write_file_atomically(path, bytes);
}

json read_meta(torch::serialize::InputArchive& a, const std::string& path) {
  torch::Tensor t;
  a.read("meta", t);
  json meta;
  try {
    meta = json::parse(tensor_to_string(t));
  } catch (const std::exception& e) {
    throw ParseError(path, "meta", std::string("corrupt checkpoint metadata: ") + e.what());
  }
  if (meta.value("format", "") != "motionspace.checkpoint.v1") throw ParseError(path, "meta", "not a motionspace checkpoint");
  return meta;
}

void load_archive(torch::serialize::InputArchive& a, const std::string& path) {
  if (!fs::exists(path)) throw ParseError(path, "", "checkpoint not found");
  try {
    a.load_from(path);
  } catch (const c10::Error& e) {
    throw ParseError(path, "", "corrupt checkpoint (cannot be read as a LibTorch archive)");
  }
}

bool load_shared_archive(torch::serialize::InputArchive& a, const std::string& path, Communicator* comm) {
  if (!comm) {
    if (!fs::exists(path)) return false;
    load_archive(a, path);
    return true;
  }
  std::string message;  // 'm' missing, 'e' + error, 'o' + the file's bytes
  if (comm->rank() == 0) {
    try {
      message = fs::exists(path) ? "o" + read_file(path) : "m";
    } catch (const std::exception& e) {
      message = std::string("e") + e.what();
    }
  }
  message = comm->broadcast_bytes(message);
  if (message[0] == 'm') return false;
  if (message[0] == 'e') throw ParseError(path, "", "rank 0 cannot read the checkpoint: " + message.substr(1));
  try {
    a.load_from(message.data() + 1, message.size() - 1);
  } catch (const c10::Error& e) {
    throw ParseError(path, "", "corrupt checkpoint (cannot be read as a LibTorch archive)");
  }
  return true;
}

void load_model_from(torch::serialize::InputArchive& a, CvaeImpl& model, const std::string& path) {
  try {
    torch::serialize::InputArchive m;
    a.read("model", m);
    model.load(m);
  } catch (const c10::Error& e) {
    std::string what = e.what_without_backtrace();
    throw ParseError(path, "model", "checkpoint does not match the configured model: " + what.substr(0, what.find('\n')));
  }
}

}  // namespace motionspace::checkpoint

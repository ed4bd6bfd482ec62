// libFuzzer targets for motionspace's file parsers, chosen by the environment variable
// FUZZ_TARGET (npz, npy, ply, obj, xyz, markers_csv, train_config, checkpoint): any input
// must load or throw ParseError / std::invalid_argument (a clear message) — never crash, hang,
// read out of bounds, overflow (UBSan) or throw anything else. The loaders read paths, so each
// input is written to a file in /dev/shm first. Built and run by tests/fuzz/run.sh.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "motionspace/io/mesh_io.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/io/point_cloud.h"
#include "motionspace/train/trainer.h"

namespace {

/// The input as a file named `name` in this process's scratch folder.
std::string as_file(const uint8_t* data, size_t size, const std::string& name) {
  static const std::string dir = "/dev/shm/motionspace-fuzz-" + std::to_string(::getpid());
  static const bool made = [] { return std::system(("mkdir -p " + dir).c_str()) == 0; }();
  (void)made;
  const std::string path = dir + "/" + name;
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return path;
}

/// Every accessor on every entry, as the commands read them.
void read_every_entry(const motionspace::NpzFile& f) {
  for (const auto& key : f.keys()) {
    for (auto read : {+[](const motionspace::NpzFile& g, const std::string& k) { (void)g.tensor(k); },
                      +[](const motionspace::NpzFile& g, const std::string& k) { (void)g.tensor(k, torch::kFloat, {-1, 3}); },
                      +[](const motionspace::NpzFile& g, const std::string& k) { (void)g.strings(k); },
                      +[](const motionspace::NpzFile& g, const std::string& k) { (void)g.scalar(k); }}) {
      try {
        read(f, key);
      } catch (const motionspace::ParseError&) {
      }
    }
  }
}

void run_target(const uint8_t* data, size_t size) {
  using namespace motionspace;
  static const std::string target = [] {
    const char* name = std::getenv("FUZZ_TARGET");
    return std::string(name ? name : "");
  }();
  if (target == "npz") {
    read_every_entry(NpzFile::load(as_file(data, size, "input.npz")));
  } else if (target == "npy") {
    const auto a = decode_npy(std::string(reinterpret_cast<const char*>(data), size), "input.npy", "x");
    read_every_entry(NpzFile::from_arrays("input.npy", {{"x", a}}));
  } else if (target == "ply") {
    (void)read_mesh(as_file(data, size, "input.ply"));
    (void)load_point_cloud(as_file(data, size, "input.ply"));
  } else if (target == "obj") {
    (void)read_mesh(as_file(data, size, "input.obj"));
    (void)load_point_cloud(as_file(data, size, "input.obj"));
  } else if (target == "xyz") {
    (void)load_point_cloud(as_file(data, size, "input.xyz"));
    (void)load_times(as_file(data, size, "times.txt"));
  } else if (target == "markers_csv") {
    (void)load_markers(as_file(data, size, "markers.csv"), 6890);
  } else if (target == "train_config") {
    const auto j = nlohmann::json::parse(data, data + size, nullptr, /*allow_exceptions=*/false);
    if (!j.is_discarded()) TrainConfig::from_json(j).validate();
  } else if (target == "checkpoint") {
    const std::string path = as_file(data, size, "best.pt");
    (void)load_trained_model(path.substr(0, path.rfind('/')), "best");
  } else {
    __builtin_trap();  // FUZZ_TARGET unset or unknown
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    run_target(data, size);
  } catch (const motionspace::ParseError&) {
  } catch (const std::invalid_argument&) {  // a configuration's validate()
  }
  return 0;
}

// The bad-input table (docs/robustness.md): truncated and empty files, wrong shapes and dtypes,
// NaN/Inf, out-of-range indices, unknown keys, folders where files belong, missing permissions.
// Every case must end the command with one line naming the file (or option) and the field, and a
// non-zero exit. MOTIONSPACE_ROBUSTNESS_TABLE=FILE writes the cases and messages as markdown.
#include <gtest/gtest.h>
#include <fmt/format.h>

#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "cli_process.h"
#include "motionspace/io/npz.h"
#include "test_util.h"

namespace motionspace {
namespace {
namespace fs = std::filesystem;

struct BadInput {
  std::string what;                  ///< the case, for the table
  std::string args;                  ///< the command line ({d}: the test folder)
  std::vector<std::string> needles;  ///< what the one line must name ({d} expanded)
};

struct Outcome {
  int code = 0;
  std::string output;
};

Outcome run_cli(const std::string& args, const std::string& log) {
  const auto p = test::start_cli(args, {}, log);
  return {test::wait_exit(p, 300), test::read_text(log)};
}

void write_bytes(const std::string& path, const std::string& bytes) { std::ofstream(path, std::ios::binary) << bytes; }

/// The inputs the cases break: a tiny trained run, its data, good scans and markers.
std::string prepare(const std::string& d) {
  write_bytes(d + "/cfg.json", R"({"model": {"latent_dim": 8, "hidden": 32}, "epochs_phase1": 1, "epochs_phase2": 1, "batch_size": 16,
                                  "spatial_vertices": 128})");
  EXPECT_EQ(run_cli(fmt::format("synth --count 20 --seed 3 --out {0}/raw.npz --anchored-out {0}/a.npz --anchors 10", d), d + "/s.log").code, 0);
  EXPECT_EQ(run_cli(fmt::format("train --data {0}/a.npz --config {0}/cfg.json --out {0}/run", d), d + "/t.log").code, 0);
  const std::string good_npz = test::read_text(d + "/a.npz");
  write_bytes(d + "/empty.npz", "");
  write_bytes(d + "/truncated.npz", good_npz.substr(0, good_npz.size() / 2));
  write_bytes(d + "/empty.bvh", "");
  write_bytes(d + "/truncated.bvh", "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation\n");
  write_bytes(d + "/nan.bvh", "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n End Site\n {\n  OFFSET 0 1 0\n }\n}\n"
                              "MOTION\nFrames: 1\nFrame Time: 0.033\n0 nan 0\n");
  const std::string best = test::read_text(d + "/run/best.pt");
  fs::create_directories(d + "/cut");
  fs::copy_file(d + "/run/config.json", d + "/cut/config.json");
  write_bytes(d + "/cut/best.pt", best.substr(0, best.size() / 3));
  fs::create_directories(d + "/zero");
  write_bytes(d + "/zero/best.pt", "");
  // Datasets with one thing wrong each.
  auto raw = [&](const std::string& name, const torch::Tensor& poses, const torch::Tensor& trans, const std::string& format = "motionspace.raw.v1",
                 bool with_fps = true) {
    NpzWriter w;
    w.add_string("format", format);
    if (with_fps) w.add("fps", torch::tensor({30.0}));
    w.add("offsets", torch::tensor({int64_t{0}, poses.size(0)}, torch::kLong));
    w.add("poses", poses);
    w.add("trans", trans);
    w.save(d + "/" + name);
  };
  raw("shape.npz", torch::zeros({4, 24, 2}), torch::zeros({4, 3}));
  raw("inf.npz", torch::zeros({4, 24, 3}), torch::full({4, 3}, std::numeric_limits<float>::infinity()));
  raw("nofps.npz", torch::zeros({4, 24, 3}), torch::zeros({4, 3}), "motionspace.raw.v1", false);
  raw("format.npz", torch::zeros({4, 24, 3}), torch::zeros({4, 3}), "something.else");
  {
    NpzWriter w;
    w.add_strings("poses", {"a", "b"});
    w.save(d + "/strings.npz");
    NpzWriter pose;
    pose.add("poses", torch::zeros({2, 71}));
    pose.save(d + "/pose71.npz");
    NpzWriter markers;
    markers.add("markers", torch::zeros({10, 2, 3}));
    markers.add("vids", torch::tensor({5, 999999}, torch::kLong));
    markers.save(d + "/markers_range.npz");
    NpzWriter z;
    z.add("mu", torch::zeros({2, 5}));
    z.save(d + "/z5.npz");
  }
  write_bytes(d + "/scan.xyz", "0 0 0\n0.1 0.2 0.3\n");
  write_bytes(d + "/nan.xyz", "0 0 0\n0 nan 0\n");
  write_bytes(d + "/short.xyz", "0 0\n");
  write_bytes(d + "/empty.ply", "");
  write_bytes(d + "/truncated.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nend_header\n\1\2\3");
  write_bytes(d + "/bad.obj", "v 0 0 0\nv 1 x 0\n");
  write_bytes(d + "/markers_header.csv", "frame,x,y,z\n0,1,2,3\n");
  write_bytes(d + "/markers_vertex.csv", "frame,vertex,x,y,z\n0,123456789,0,0,0\n");
  write_bytes(d + "/markers_frame.csv", "frame,vertex,x,y,z\n-1,10,0,0,0\n");
  write_bytes(d + "/times_order.txt", "0\n0.2\n0.1\n");
  write_bytes(d + "/times_nan.txt", "0\nnan\n");
  write_bytes(d + "/unknown_key.json", R"({"epochs": 3})");
  write_bytes(d + "/wrong_type.json", R"({"lr": "fast"})");
  write_bytes(d + "/negative.json", R"({"batch_size": -4})");
  write_bytes(d + "/not_json.json", "{ epochs_phase1: 3 ");
  write_bytes(d + "/nested_unknown.json", R"({"model": {"layers": 3}})");
  fs::create_directories(d + "/folder.npz");
  write_bytes(d + "/locked.npz", good_npz);
  ::chmod((d + "/locked.npz").c_str(), 0);
  return d;
}

std::vector<BadInput> cases() {
  return {
      {"zero-byte npz", "dataset info {d}/empty.npz", {"empty.npz"}},
      {"truncated npz", "dataset info {d}/truncated.npz", {"truncated.npz"}},
      {"npz given as a folder", "dataset info {d}/folder.npz", {"folder.npz", "is a directory"}},
      {"missing file", "dataset info {d}/nowhere.npz", {"nowhere.npz", "cannot open"}},
      {"wrong shape", "anchor --in {d}/shape.npz --out {d}/x.npz", {"shape.npz", "poses", "expected shape [*,*,3], got [4,24,2]"}},
      {"Inf in a dataset", "anchor --in {d}/inf.npz --out {d}/x.npz", {"inf.npz", "trans", "NaN"}},
      {"dataset without its frame rate", "anchor --in {d}/nofps.npz --out {d}/x.npz", {"nofps.npz", "fps", "missing key"}},
      {"strings where numbers belong", "body export --pose {d}/strings.npz --out {d}/x.obj", {"strings.npz", "poses"}},
      {"unknown dataset format", "anchor --in {d}/format.npz --out {d}/x.npz", {"format.npz", "format"}},
      {"pose of 71 values", "body export --pose {d}/pose71.npz --out {d}/x.obj", {"pose71.npz", "poses", "71"}},
      {"zero-byte BVH", "import bvh {d}/empty.bvh --out {d}/x.npz", {"empty.bvh"}},
      {"truncated BVH", "import bvh {d}/truncated.bvh --out {d}/x.npz", {"truncated.bvh"}},
      {"NaN in a BVH", "import bvh {d}/nan.bvh --out {d}/x.npz", {"nan.bvh", "line 14", "finite"}},
      {"truncated checkpoint", "sample --model {d}/cut --count 1 --out {d}/x", {"cut/best.pt"}},
      {"zero-byte checkpoint", "sample --model {d}/zero --count 1 --out {d}/x", {"zero/best.pt"}},
      {"run folder without checkpoint", "sample --model {d}/nowhere --count 1 --out {d}/x", {"nowhere/best.pt", "checkpoint not found"}},
      {"latent codes of the wrong size", "decode --model {d}/run --z {d}/z5.npz --out {d}/x", {"z5.npz", "mu", "8"}},
      {"NaN in a scan", "complete --model {d}/run --scans {d}/nan.xyz --out {d}/x", {"nan.xyz", "line 2", "finite"}},
      {"scan line with two numbers", "complete --model {d}/run --scans {d}/short.xyz --out {d}/x", {"short.xyz", "line 1"}},
      {"zero-byte PLY", "complete --model {d}/run --scans {d}/empty.ply --out {d}/x", {"empty.ply"}},
      {"truncated binary PLY", "complete --model {d}/run --scans {d}/truncated.ply --out {d}/x", {"truncated.ply"}},
      {"OBJ with a non-number", "complete --model {d}/run --scans {d}/bad.obj --out {d}/x", {"bad.obj", "line 2"}},
      {"marker CSV without a vertex column", "complete --model {d}/run --markers {d}/markers_header.csv --out {d}/x", {"markers_header.csv", "vertex"}},
      {"marker on a vertex out of range", "complete --model {d}/run --markers {d}/markers_vertex.csv --out {d}/x", {"markers_vertex.csv", "line 2", "vertex 123456789"}},
      {"marker on a negative frame", "complete --model {d}/run --markers {d}/markers_frame.csv --out {d}/x", {"markers_frame.csv", "frame"}},
      {"marker npz vertex out of range", "complete --model {d}/run --markers {d}/markers_range.npz --out {d}/x", {"markers_range.npz", "vids", "element 1 is 999999"}},
      {"times not increasing", "complete --model {d}/run --scans {d}/scan.xyz {d}/scan.xyz {d}/scan.xyz --times {d}/times_order.txt --out {d}/x",
       {"times_order.txt", "increase strictly", "entry 2"}},
      {"NaN time", "complete --model {d}/run --scans {d}/scan.xyz {d}/scan.xyz --times {d}/times_nan.txt --out {d}/x", {"times_nan.txt", "finite", "entry 1"}},
      {"frame index out of range", "complete --model {d}/run --scans {d}/scan.xyz --frames 10 --out {d}/x", {"--frames", "10"}},
      {"negative prior weight", "complete --model {d}/run --scans {d}/scan.xyz --prior-z -1 --out {d}/x", {"--prior-z", "-1"}},
      {"unknown config key", "train --data {d}/a.npz --config {d}/unknown_key.json --out {d}/x", {"unknown_key.json", "epochs"}},
      {"unknown nested config key", "train --data {d}/a.npz --config {d}/nested_unknown.json --out {d}/x", {"nested_unknown.json", "layers"}},
      {"config value of the wrong type", "train --data {d}/a.npz --config {d}/wrong_type.json --out {d}/x", {"wrong_type.json", "lr"}},
      {"config value out of range", "train --data {d}/a.npz --config {d}/negative.json --out {d}/x", {"negative.json", "batch_size"}},
      {"config that is not JSON", "train --data {d}/a.npz --config {d}/not_json.json --out {d}/x", {"not_json.json", "JSON"}},
      {"config given as a folder", "train --data {d}/a.npz --config {d} --out {d}/x", {"{d}:", "is a directory"}},
      {"NaN on the command line", "body export --betas 1,nan --out {d}/x.obj", {"--betas", "NaN"}},
      {"unknown body", "body info --body nonsense", {"--body", "nonsense"}},
      {"file without read permission", "dataset info {d}/locked.npz", {"locked.npz"}},
  };
}

std::string expand(std::string text, const std::string& d) {
  for (size_t at; (at = text.find("{d}")) != std::string::npos;) text.replace(at, 3, d);
  return text;
}

TEST(BadInput, EveryCaseEndsWithOneLineNamingTheFileAndTheField) {
  const std::string d = prepare(test::temp_dir("badinput"));
  const auto all = cases();
  EXPECT_GE(all.size(), 30u);
  std::string table = "| case | command | message |\n|---|---|---|\n";
  int k = 0;
  for (const auto& c : all) {
    if (c.what == "file without read permission" && ::geteuid() == 0) continue;  // root reads anyway
    const auto r = run_cli(expand(c.args, d), fmt::format("{}/case{}.log", d, k++));
    EXPECT_NE(r.code, 0) << c.what;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << c.what << ":\n" << r.output;
    for (const auto& n : c.needles) EXPECT_NE(r.output.find(expand(n, d)), std::string::npos) << c.what << " → " << r.output;
    std::string message = r.output.substr(0, r.output.find('\n'));
    for (size_t at; (at = message.find(d)) != std::string::npos;) message.replace(at, d.size(), "DIR");
    std::string command = c.args;
    for (size_t at; (at = command.find("{d}")) != std::string::npos;) command.replace(at, 3, "DIR");
    table += fmt::format("| {} | `{}` | `{}` |\n", c.what, command, message);
  }
  ::chmod((d + "/locked.npz").c_str(), 0644);
  if (const char* out = std::getenv("MOTIONSPACE_ROBUSTNESS_TABLE")) std::ofstream(out) << table;
}

}  // namespace
}  // namespace motionspace

// The command-line tool as a user meets it: exit codes and one-line messages for bad input.
#include <gtest/gtest.h>
#include <fmt/format.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include <sstream>

#include "motionspace/io/bvh.h"
#include "motionspace/io/npz.h"
#include "motionspace/model/latent_sequence.h"
#include "cli_process.h"
#include "test_util.h"

namespace motionspace {
namespace {

struct Run {
  int code = 0;
  std::string output;
};

Run run(const std::string& args) {
  const std::string cmd = std::string(MOTIONSPACE_CLI_PATH) + " " + args + " 2>&1";
  Run r;
  FILE* p = popen(cmd.c_str(), "r");
  std::array<char, 4096> buf{};
  while (size_t n = fread(buf.data(), 1, buf.size(), p)) r.output.append(buf.data(), n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

/// A failing run prints one line that contains every needle.
void expect_error(const std::string& args, const std::vector<std::string>& needles) {
  const Run r = run(args);
  EXPECT_NE(r.code, 0) << args;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  for (const auto& n : needles) EXPECT_NE(r.output.find(n), std::string::npos) << args << " → " << r.output;
}

TEST(Cli, VersionAndHelp) {
  auto r = run("--version");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("motionspace 0."), std::string::npos);
  for (const char* sub : {"body info", "body export", "synth", "anchor", "demo", "dataset info"}) {
    auto h = run(std::string(sub) + " --help");
    EXPECT_EQ(h.code, 0) << sub;
    EXPECT_NE(h.output.find("Usage"), std::string::npos) << sub;
  }
  EXPECT_NE(run("").code, 0);
}

TEST(Cli, BodyInfoAndExport) {
  const auto dir = test::temp_dir("cli");
  auto r = run("body info --body procedural --json");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("\"shape_dims\": 10"), std::string::npos);
  EXPECT_NE(r.output.find("\"beta1_plus3\""), std::string::npos);
  r = run("body export --body procedural --betas 1,-0.5 --pose walk --out " + dir + "/w.obj");
  ASSERT_EQ(r.code, 0) << r.output;
  std::ifstream obj(dir + "/w.obj");
  std::string first;
  std::getline(obj, first);
  EXPECT_NE(first.find("vertices"), std::string::npos);
  r = run("body save --body procedural --out " + dir + "/p.npz");
  ASSERT_EQ(r.code, 0) << r.output;
  // The saved model loads back through the SMPL loader.
  r = run("body info --body smpl:" + dir + "/p.npz");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("procedural"), std::string::npos);
}

TEST(Cli, BadInputGivesOneClearLine) {
  const auto dir = test::temp_dir("clibad");
  expect_error("body info --body nonsense", {"unknown body SPEC 'nonsense'", "--body"});
  expect_error("body info --body smpl:" + dir + "/missing.npz", {"missing.npz", "cannot open"});
  std::ofstream(dir + "/corrupt.npz") << "garbage";
  expect_error("dataset info " + dir + "/corrupt.npz", {"corrupt.npz", "npz"});
  expect_error("anchor --in " + dir + "/corrupt.npz --out " + dir + "/x.npz", {"corrupt.npz"});
  expect_error("body export --betas 1,nan --out " + dir + "/x.obj", {"--betas", "NaN"});
  expect_error("body export --betas 1,x --out " + dir + "/x.obj", {"--betas", "'x'"});
  expect_error("body export --betas 1,1,1,1,1,1,1,1,1,1,1 --out " + dir + "/x.obj", {"--betas", "10 shape coefficients, got 11"});
  expect_error("body export --out " + dir + "/x.stl", {"x.stl", "unknown mesh format"});
  expect_error("synth --count 0 --out " + dir + "/x.npz", {"count must be >= 1"});
  expect_error("synth --count 2 --actions walk,moonwalk --out " + dir + "/x.npz", {"unknown action 'moonwalk'"});
  expect_error("body info --device tpu", {"--device", "tpu"});
  expect_error("body build-makehuman --assets " + dir + "/no-assets --out " + dir + "/mh.npz", {"no-assets/3dobjs/base.obj", "cannot open"});
  expect_error("body info --body makehuman:" + dir + "/no-assets", {"base.obj", "cannot open"});
  // A dataset with wrong shapes or NaN names the file and the field.
  NpzWriter w;
  w.add_string("format", "motionspace.raw.v1");
  w.add("offsets", torch::tensor({0, 4}, torch::kLong));
  w.add("poses", torch::zeros({4, 24, 2}));
  w.add("trans", torch::zeros({4, 3}));
  w.save(dir + "/shape.npz");
  expect_error("anchor --in " + dir + "/shape.npz --out " + dir + "/y.npz", {"shape.npz", "poses", "expected shape [*,*,3], got [4,24,2]"});
  auto trans = torch::zeros({4, 3});
  trans[2][1] = std::nanf("");
  NpzWriter w2;
  w2.add_string("format", "motionspace.raw.v1");
  w2.add("offsets", torch::tensor({0, 4}, torch::kLong));
  w2.add("poses", torch::zeros({4, 24, 3}));
  w2.add("trans", trans);
  w2.save(dir + "/nan.npz");
  expect_error("anchor --in " + dir + "/nan.npz --out " + dir + "/y.npz", {"nan.npz", "trans", "NaN"});
  // Nothing half-written was left behind.
  EXPECT_FALSE(std::ifstream(dir + "/y.npz").good());
}

TEST(Cli, SynthAnchorRoundTrip) {
  const auto dir = test::temp_dir("clisynth");
  auto r = run("synth --count 6 --seed 2 --out " + dir + "/raw.npz --anchored-out " + dir + "/a.npz --anchors 40");
  ASSERT_EQ(r.code, 0) << r.output;
  r = run("anchor --in " + dir + "/raw.npz --out " + dir + "/b.npz --anchors 40");
  ASSERT_EQ(r.code, 0) << r.output;
  auto a = NpzFile::load(dir + "/a.npz"), b = NpzFile::load(dir + "/b.npz");
  EXPECT_TRUE(torch::equal(a.tensor("theta"), b.tensor("theta")));
  EXPECT_EQ(a.tensor("theta").size(1), 40);
  r = run("dataset info " + dir + "/a.npz");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("\"motions\": 6"), std::string::npos);
}

}  // namespace
}  // namespace motionspace

namespace motionspace {
namespace {

TEST(Cli, ResumeReadsTheRunsOwnConfigurationAndNamesWhatDiffers) {
  const auto dir = test::temp_dir("cliresume");
  std::ofstream(dir + "/cfg.json") << R"({"model": {"latent_dim": 8, "hidden": 32}, "epochs_phase1": 1, "epochs_phase2": 1,
                                          "batch_size": 16, "spatial_vertices": 128})";
  std::ofstream(dir + "/other.json") << R"({"model": {"latent_dim": 8, "hidden": 48}, "epochs_phase1": 1, "epochs_phase2": 2,
                                            "batch_size": 16, "spatial_vertices": 128})";
  ASSERT_EQ(run("synth --count 12 --seed 4 --out " + dir + "/raw.npz --anchored-out " + dir + "/a.npz --anchors 12").code, 0);
  // A configuration key given as a flag is read over the file (the same table: option_table.h).
  auto r = run("train --data " + dir + "/a.npz --out " + dir + "/run --config " + dir + "/cfg.json --kl-weight 0.02");
  ASSERT_EQ(r.code, 0) << r.output;
  {
    const auto written = nlohmann::json::parse(std::ifstream(dir + "/run/config.json"));
    EXPECT_EQ(written.at("kl_weight").get<double>(), 0.02);
    EXPECT_EQ(written.at("model").at("hidden").get<int>(), 32);
  }
  expect_error("train --data " + dir + "/a.npz --out " + dir + "/bad --batch-size 0", {"--batch-size: expected an integer in [1, "});
  // No --config: the run's own, from last.pt.
  r = run("train --data " + dir + "/a.npz --out " + dir + "/run --resume");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("phase 2: 1 epochs"), std::string::npos) << r.output;
  // A conflicting --config: one line naming each key that differs, with both values.
  expect_error("train --data " + dir + "/a.npz --out " + dir + "/run --resume --config " + dir + "/other.json",
               {"last.pt", "another configuration", "epochs_phase2 1 vs 2", "model.hidden 32 vs 48"});
  // A run folder without a checkpoint.
  expect_error("train --data " + dir + "/a.npz --out " + dir + "/none --resume", {"none/last.pt", "checkpoint not found"});
}

TEST(Cli, TrainThenUseTheSpace) {
  const auto dir = test::temp_dir("clitrain");
  std::ofstream(dir + "/cfg.json") << R"({"model": {"latent_dim": 8, "hidden": 32}, "epochs_phase1": 1, "epochs_phase2": 1,
                                          "batch_size": 16, "spatial_vertices": 128})";
  auto r = run("synth --count 30 --seed 4 --out " + dir + "/raw.npz --anchored-out " + dir + "/a.npz --anchors 20");
  ASSERT_EQ(r.code, 0) << r.output;
  r = run("train --data " + dir + "/a.npz --out " + dir + "/run --config " + dir + "/cfg.json");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("phase 2: 1 epochs"), std::string::npos) << r.output;
  EXPECT_TRUE(std::filesystem::exists(dir + "/run/prior.npz")) << "training fits the prior sample draws from";
  EXPECT_NE(r.output.find("aggregate posterior of"), std::string::npos) << r.output;
  r = run("prior --model " + dir + "/run --components 1 --kind mixture");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("Gaussian mixture, 1 component, full covariances"), std::string::npos) << r.output;
  r = run("sample --model " + dir + "/run --count 2 --prior posterior --no-glb --out " + dir + "/posterior");
  EXPECT_EQ(r.code, 0) << "the file keeps the posteriors beside the mixture: " << r.output;
  r = run("prior --model " + dir + "/run");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("aggregate posterior of"), std::string::npos) << r.output;
  r = run("sample --model " + dir + "/run --count 2 --prior standard --no-glb --out " + dir + "/standard");
  ASSERT_EQ(r.code, 0) << r.output;
  // --plant-feet changes only the root translation and the legs of the same samples.
  r = run("sample --model " + dir + "/run --count 2 --prior standard --no-glb --plant-feet --out " + dir + "/planted");
  ASSERT_EQ(r.code, 0) << r.output;
  {
    auto plain = NpzFile::load(dir + "/standard/sample_000.npz"), planted = NpzFile::load(dir + "/planted/sample_000.npz");
    const auto joints = [](const torch::Tensor& poses) { return poses.reshape({poses.size(0), -1, 3}); };
    const auto legs = torch::tensor({1, 2, 4, 5, 7, 8}), others = torch::tensor({0, 3, 6, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23});
    EXPECT_TRUE(torch::allclose(joints(plain.tensor("poses")).index_select(1, others), joints(planted.tensor("poses")).index_select(1, others), 0, 1e-5));
    EXPECT_FALSE(torch::equal(joints(plain.tensor("poses")).index_select(1, legs), joints(planted.tensor("poses")).index_select(1, legs)));
    EXPECT_FALSE(torch::equal(plain.tensor("trans"), planted.tensor("trans")));
  }
  r = run("encode --model " + dir + "/run --data " + dir + "/a.npz --out " + dir + "/codes.npz");
  ASSERT_EQ(r.code, 0) << r.output;
  auto codes = NpzFile::load(dir + "/codes.npz");
  EXPECT_EQ(codes.tensor("mu").sizes(), (std::vector<int64_t>{30, 8}));
  EXPECT_EQ(codes.strings("labels").size(), 30u);
  r = run("sample --model " + dir + "/run --count 2 --betas 1,0.5 --out " + dir + "/samples --meshes obj");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(std::ifstream(dir + "/samples/sample_001.glb").good());
  EXPECT_TRUE(std::ifstream(dir + "/samples/sample_000_anchors/anchor_019.obj").good());
  // BVH: written beside the sample, or afterwards from its npz on the run's body: the same file.
  r = run("sample --model " + dir + "/run --count 1 --betas 1,0.5 --no-glb --bvh --bvh-unit cm --out " + dir + "/bvh_samples");
  ASSERT_EQ(r.code, 0) << r.output;
  r = run("export bvh --in " + dir + "/bvh_samples/sample_000.npz --model " + dir + "/run --unit cm --out " + dir + "/exported.bvh");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("wrote " + dir + "/exported.bvh"), std::string::npos) << r.output;
  {
    const auto beside = load_bvh(dir + "/bvh_samples/sample_000.bvh"), exported = load_bvh(dir + "/exported.bvh");
    ASSERT_EQ(beside.frames.size(), exported.frames.size());
    EXPECT_EQ(beside.joint_names(), exported.joint_names());
    double worst = 0;
    for (size_t i = 0; i < beside.frames.size(); ++i) worst = std::max(worst, std::abs(beside.frames[i] - exported.frames[i]));
    EXPECT_LT(worst, 1e-2);  // degrees or cm: the npz holds the same playback
  }
  expect_error("export bvh --in " + dir + "/bvh_samples/sample_000.npz --unit inch --out " + dir + "/x.bvh", {"--unit", "inch"});
  r = run("interpolate --model " + dir + "/run --data " + dir + "/a.npz --from 0 --to 1 --steps 3 --out " + dir + "/interp");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("durations (s):"), std::string::npos);
  auto f = NpzFile::load(dir + "/interp/interp_002.npz");
  EXPECT_EQ(f.tensor("poses").size(1), 72);
  r = run("decode --model " + dir + "/run --z " + dir + "/codes.npz --no-glb --out " + dir + "/decoded");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(std::ifstream(dir + "/decoded/decoded_029.npz").good());
  // Reconstruction analysis (Section 4.2): metrics and figures.
  r = run("eval recon --model " + dir + "/run --data " + dir + "/a.npz --split validation --out " + dir + "/eval");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("PCA (16 dims)"), std::string::npos) << r.output;  // dim(z) + dim(β) = 8 + 8
  {
    std::ifstream in(dir + "/eval/metrics.json");
    std::stringstream ss;
    ss << in.rdbuf();
    const auto m = nlohmann::json::parse(ss.str());
    for (const char* k : {"ours", "ours_phase1", "pca"}) {
      EXPECT_GT(m["models"][k]["mean_mm"].get<double>(), 0.0) << k;
      EXPECT_EQ(m["models"][k]["per_frame_mm"].size(), 20u) << k;
      EXPECT_GE(m["models"][k]["per_joint_mm"].size(), 20u) << k;
    }
    EXPECT_EQ(m["models"]["ours"]["per_motion_mm"].size(), m["motions"].get<size_t>());
  }
  EXPECT_TRUE(std::ifstream(dir + "/eval/recon_box.svg").good());
  EXPECT_TRUE(std::ifstream(dir + "/eval/recon_per_frame.png").good());
  r = run("eval structure --model " + dir + "/run --data " + dir + "/a.npz --out " + dir + "/structure");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("latent mu"), std::string::npos) << r.output;
  EXPECT_TRUE(std::ifstream(dir + "/structure/structure_label.svg").good());
  EXPECT_TRUE(std::ifstream(dir + "/structure/structure_label_lda.png").good()) << "the discriminant view of Fig. 1";
  {
    std::ifstream in(dir + "/structure/metrics.json");
    std::stringstream ss;
    ss << in.rdbuf();
    const auto m = nlohmann::json::parse(ss.str());
    for (const char* space : {"latent", "pca", "raw_chi"}) {
      const double acc = m["labellings"]["label"][space]["knn5_accuracy"].get<double>();
      EXPECT_GE(acc, 0.0);
      EXPECT_LE(acc, 1.0);
    }
  }
  // The report runs interpolation and morphology too, and links everything from one page.
  r = run("report --model " + dir + "/run --data " + dir + "/a.npz --from 0 --to 1 --steps 5 --out " + dir + "/report");
  ASSERT_EQ(r.code, 0) << r.output;
  {
    std::ifstream in(dir + "/report/index.html");
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string html = ss.str();
    for (const char* id : {"id=\"recon\"", "id=\"structure\"", "id=\"interpolate\"", "id=\"morphology\"", "interpolate/metrics.json",
                           "id=\"generation\"", "id=\"plausibility\"", "ours, z ~ N(0, I)", "5-NN accuracy in μ"})
      EXPECT_NE(html.find(id), std::string::npos) << id;
    EXPECT_EQ(html.find("failed"), std::string::npos) << html;
    // The discriminant figure prints its labels as written (gnuplot's enhanced text would set
    // the part after an underscore as a subscript), and the caption names each class.
    std::ifstream structure_in(dir + "/report/structure/metrics.json"), svg(dir + "/report/structure/structure_label_lda.svg");
    std::stringstream structure_text, sv;
    structure_text << structure_in.rdbuf();
    sv << svg.rdbuf();
    int underscored = 0;
    const auto latent = nlohmann::json::parse(structure_text.str())["labellings"]["label"]["latent"];
    const char* shown = latent.contains("knn5_heldout_accuracy_by_class") ? "knn5_heldout_accuracy_by_class" : "knn5_accuracy_by_class";
    for (const auto& [name, accuracy] : latent[shown].items()) {
      EXPECT_NE(html.find(name + " "), std::string::npos) << name;
      if (name.find('_') == std::string::npos) continue;
      ++underscored;
      EXPECT_NE(sv.str().find(name), std::string::npos) << name << " is not in the figure as written";
    }
    EXPECT_GT(underscored, 0) << "no label with an underscore to check";
    std::ifstream mi(dir + "/report/interpolate/metrics.json");
    std::stringstream si;
    si << mi.rdbuf();
    const auto m = nlohmann::json::parse(si.str());
    ASSERT_EQ(m["pairs"].size(), 1u);
    for (const char* method : {"ours", "pca", "slerp"}) {
      EXPECT_EQ(m["pairs"][0]["methods"][method]["duration_s"].size(), 5u) << method;
      EXPECT_GE(m["pairs"][0]["methods"][method]["skating_cm_s"][2].get<double>(), 0.0) << method;
    }
    std::ifstream mm(dir + "/report/morphology/metrics.json");
    std::stringstream sm;
    sm << mm.rdbuf();
    const auto g = nlohmann::json::parse(sm.str());
    ASSERT_EQ(g["components"].size(), 2u);
    EXPECT_GT(g["components"][0]["plus"]["distance_to_swap_mm"]["max"].get<double>(), 0.0);
    // Generation and plausibility: the metrics.json keys the docs promise.
    std::ifstream mg(dir + "/report/generation/metrics.json");
    std::stringstream sg;
    sg << mg.rdbuf();
    const auto gen = nlohmann::json::parse(sg.str());
    for (const char* k : {"fid", "precision", "recall", "diversity", "data_diversity"}) EXPECT_TRUE(gen["generation"][k].is_number()) << k;
    EXPECT_GE(gen["generation"]["precision"].get<double>(), 0.0);
    EXPECT_LE(gen["generation"]["recall"].get<double>(), 1.0);
    EXPECT_EQ(gen["generation"]["sample_count"].get<int>(), 200);
    // The run samples its aggregate posterior: its samples lie nearer the training motions than the
    // mixture's and N(0, I)'s, which are scored beside it.
    ASSERT_TRUE(gen["rows"].contains("ours_mixture")) << gen["rows"].dump();
    const double nearest = gen["generation"]["nearest_train"].get<double>();
    EXPECT_LT(nearest, gen["rows"]["ours_mixture"]["nearest_train"].get<double>());
    EXPECT_LT(nearest, gen["rows"]["ours_standard_normal"]["nearest_train"].get<double>());
    // The report's data are its training data here: the held-out novelty is 0 and the ratio undefined.
    EXPECT_TRUE(gen["generation"]["nearest_train_ratio"].is_null()) << gen["generation"].dump();
    std::ifstream mp(dir + "/report/plausibility/metrics.json");
    std::stringstream sp;
    sp << mp.rdbuf();
    const auto pl = nlohmann::json::parse(sp.str());
    for (const char* row : {"ground_truth", "reconstruction", "samples", "pca_samples", "interp_ours", "interp_pca", "interp_slerp", "samples_planted",
                            "interp_ours_planted"})
      for (const char* k : {"skating_ratio", "foot_skate_cm_per_frame", "penetration_freq", "penetration_mm", "float_mm", "jerk"}) {
        EXPECT_TRUE(pl["plausibility"][row][k].is_number()) << row << "." << k;
        EXPECT_TRUE(pl["plausibility"][row]["anchors"][k].is_number()) << row << ".anchors." << k;
      }
  }
  expect_error("eval interpolate --model " + dir + "/run --data " + dir + "/a.npz --from nosuchaction --to 1 --out " + dir + "/x",
               {"--from", "no motion matches 'nosuchaction'"});
  expect_error("eval interpolate --model " + dir + "/run --data " + dir + "/a.npz --from 0 --out " + dir + "/x", {"--to", "both"});
  expect_error("eval morphology --model " + dir + "/run --data " + dir + "/a.npz --components 9 --out " + dir + "/x", {"--components", "[1, 8]"});
  // Completion from scans of a decoded motion at every other anchor (anchor meshes as point clouds).
  r = run("decode --model " + dir + "/run --z 0,0,0,0,0,0,0,0 --out " + dir + "/dec --meshes ply --no-glb");
  ASSERT_EQ(r.code, 0) << r.output;
  std::filesystem::create_directories(dir + "/scans");
  for (int i = 1; i < 20; i += 2) {
    const auto name = fmt::format("anchor_{:03d}.ply", i);
    std::filesystem::copy_file(dir + "/dec/decoded_000_anchors/" + name, dir + "/scans/" + name);
  }
  std::ofstream(dir + "/times.txt") << "0\n0.1\n0.2\n0.3\n0.4\n0.5\n0.6\n0.7\n0.8\n0.9\n";
  r = run("complete --model " + dir + "/run --scans " + dir + "/scans --frames 1:20:2 --times " + dir +
          "/times.txt --iterations 20 --restarts 1 --out " + dir + "/completed");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("nearest-neighbour search"), std::string::npos) << r.output;
  {
    std::ifstream in(dir + "/completed/completion.json");
    std::stringstream ss;
    ss << in.rdbuf();
    const auto m = nlohmann::json::parse(ss.str());
    ASSERT_EQ(m["residuals"].size(), 10u);
    EXPECT_EQ(m["residuals"][3]["anchor"].get<int>(), 7);
    EXPECT_GT(m["residuals"][3]["residual_mm"].get<double>(), 0.0);
    EXPECT_EQ(m["anchor_times_s"].size(), 20u);
    EXPECT_GT(m["weights"]["time"].get<double>(), 0.0);
    // With the browser side installed (npm ci in web/), the completed body plays under its observed points.
    if (std::filesystem::exists(std::string(MOTIONSPACE_SOURCE_DIR) + "/web/node_modules/three")) {
      EXPECT_TRUE(std::filesystem::exists(m["viewer"].get<std::string>()));
      std::ifstream pin(dir + "/completed/observed_points.json");
      std::stringstream ps;
      ps << pin.rdbuf();
      const auto points = nlohmann::json::parse(ps.str());
      ASSERT_EQ(points["frames"].size(), 10u);
      EXPECT_DOUBLE_EQ(points["frames"][3]["t"].get<double>(), m["anchor_times_s"][7].get<double>());  // anchor 7's decoded τ
      EXPECT_EQ(points["frames"][3]["p"].size() % 3, 0u);
      EXPECT_GT(points["frames"][3]["p"].size(), 0u);
    }
  }
  EXPECT_TRUE(std::ifstream(dir + "/completed/completed_000.npz").good());
  EXPECT_TRUE(std::ifstream(dir + "/completed/completed_000.glb").good());
  // A recording at any frame rate: AMASS-style mocap without vids, unlabelled points at 60 fps.
  {
    NpzWriter w;
    auto markers = torch::rand({12, 30, 3}) * torch::tensor({0.4f, 1.7f, 0.3f});
    markers[5][3][1] = NAN;  // a marker not seen in frame 5
    w.add("markers", markers);
    w.add("mocap_framerate", torch::tensor(60.0));
    w.save(dir + "/mocap.npz");
  }
  r = run("complete --model " + dir + "/run --scans " + dir + "/mocap.npz --iterations 5 --candidates 0 --out " + dir + "/recorded");
  ASSERT_EQ(r.code, 0) << r.output;
  {
    std::ifstream in(dir + "/recorded/completion.json");
    std::stringstream ss;
    ss << in.rdbuf();
    const auto m = nlohmann::json::parse(ss.str());
    ASSERT_EQ(m["observed_times_s"].size(), 12u);
    EXPECT_NEAR(m["residuals"][3]["time_s"].get<double>(), 3.0 / 60.0, 1e-9);
    EXPECT_EQ(m["residuals"][5]["points"].get<int>(), 29);
    EXPECT_TRUE(m["observed_frames"].empty());
  }
  std::ofstream(dir + "/times3.txt") << "0\n0.1\n0.2\n";
  expect_error("complete --model " + dir + "/run --scans " + dir + "/scans --times " + dir + "/times3.txt --out " + dir + "/x",
               {"--times", "3 frames", "--scans gives 10"});
  expect_error("complete --model " + dir + "/run --scans " + dir + "/scans --frames 0,1,2 --out " + dir + "/x", {"--frames", "3 anchor indices for 10"});
  std::ofstream(dir + "/nan.xyz") << "0 0 0\n0 inf 0\n";
  expect_error("complete --model " + dir + "/run --scans " + dir + "/nan.xyz --out " + dir + "/x", {"nan.xyz", "line 2", "finite"});
  expect_error("complete --model " + dir + "/run --out " + dir + "/x", {"nothing to complete"});
  // The completion benchmark (Table 1 protocol) on a tiny grid, resumed when rerun, and one trial's inputs.
  r = run("bench scans --model " + dir + "/run --data " + dir + "/a.npz --points 100 --frames 10 --no-glb --out " + dir + "/bscans");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(std::ifstream(dir + "/bscans/scans/scan_019.ply").good()) << r.output;  // I_10 = {2, 4, …, 20}, 1-based
  EXPECT_TRUE(std::ifstream(dir + "/bscans/markers.npz").good());
  EXPECT_TRUE(std::ifstream(dir + "/bscans/truth_000.npz").good());
  const std::string bench = "bench completion --model " + dir + "/run --data " + dir + "/a.npz --motions 1 --points 0,30 --frames 5,20 "
                            "--iterations 3 --candidates 4 --out " + dir + "/bench";
  r = run(bench);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("| static per-frame fit (scans only) | N.A. | "), std::string::npos) << r.output;  // p = 0
  EXPECT_NE(r.output.find("N.A."), std::string::npos) << r.output;  // no static fit at f = 5
  {
    std::ifstream in(dir + "/bench/metrics.json");
    std::stringstream ss;
    ss << in.rdbuf();
    const auto m = nlohmann::json::parse(ss.str());
    // ours and PCA at (0, 20), (30, 20), (30, 5); static at (30, 20); the two oracles at all three.
    EXPECT_EQ(m["cells"].size(), 13u);
    size_t oracles = 0;
    for (const auto& c : m["cells"]) {
      EXPECT_GT(c["chamfer_mm"].get<double>(), 0.0) << c.dump();
      EXPECT_GE(c["v2v_mm"].get<double>(), c["chamfer_mm"].get<double>()) << c.dump();
      EXPECT_TRUE(c.contains("chamfer_std_mm") && c.contains("v2v_std_mm") && c.contains("seconds")) << c.dump();
      oracles += c["method"].get<std::string>().rfind("oracle: ", 0) == 0;
    }
    EXPECT_EQ(oracles, 6u);
  }
  r = run(bench);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("7 trials, 7 already done"), std::string::npos) << r.output;
  expect_error("bench completion --model " + dir + "/run --data " + dir + "/a.npz --frames 3 --out " + dir + "/x", {"frame count 3", "20 anchors"});
  expect_error("bench completion --model " + dir + "/run --quick --points 5 --out " + dir + "/x", {"--quick", "--points"});
  // Resume of a finished run is a no-op; another configuration is refused with one line.
  std::ofstream(dir + "/conflict.json") << R"({"epochs_phase2": 7})";
  expect_error("train --data " + dir + "/a.npz --out " + dir + "/run --resume --config " + dir + "/conflict.json",
               {"last.pt", "another configuration", "epochs_phase2"});
  expect_error("sample --model " + dir + "/nowhere --out " + dir + "/x", {"checkpoint not found"});
}

}  // namespace
}  // namespace motionspace

namespace motionspace {
namespace {

TEST(Cli, ImportAndCycles) {
  const auto dir = test::temp_dir("cliimport");
  // Malformed and unknown input: one line naming the file and the line / key.
  std::ofstream(dir + "/broken.bvh") << "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 zero\n";
  expect_error("import bvh " + dir + "/broken.bvh --out " + dir + "/x.npz", {"broken.bvh", "line 4", "expected a number"});
  std::ofstream(dir + "/odd.bvh") << "HIERARCHY\nROOT root\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n";
  expect_error("import bvh " + dir + "/odd.bvh --out " + dir + "/x.npz", {"odd.bvh", "--map"});
  expect_error("import bvh " + dir + "/none.bvh --out " + dir + "/x.npz", {"none.bvh", "no such file"});
  expect_error("import amass " + dir + "/broken.bvh --out " + dir + "/x.npz", {"broken.bvh"});
  expect_error("cycles --in " + dir + "/missing.npz --out " + dir + "/c.npz", {"missing.npz"});
  EXPECT_FALSE(std::ifstream(dir + "/x.npz").good());
  // Synthetic walks of 3 cycles → cycles → an anchored dataset with provenance and a report.
  auto r = run("synth --count 3 --seed 4 --cycles 3 --actions walk --out " + dir + "/raw.npz");
  ASSERT_EQ(r.code, 0) << r.output;
  r = run("cycles --in " + dir + "/raw.npz --out " + dir + "/cycles.npz --anchors 30 --report " + dir + "/cycles.json");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("walk"), std::string::npos) << r.output;
  auto c = NpzFile::load(dir + "/cycles.npz");
  EXPECT_EQ(c.string("format"), "motionspace.anchored.v1");
  EXPECT_GE(c.tensor("theta").size(0), 6);  // at least two full cycles per motion
  EXPECT_EQ(c.tensor("theta").size(1), 30);
  EXPECT_TRUE(c.has("attr_dtw_distance"));
  EXPECT_TRUE(std::ifstream(dir + "/cycles.json").good());
  // A threshold nothing passes is an error, not an empty file.
  expect_error("cycles --in " + dir + "/raw.npz --out " + dir + "/none.npz --threshold 0.0001", {"no cycle found"});
}


TEST(Cli, LongMotionsAsSequencesOfLatentCycles) {
  const auto dir = test::temp_dir("clisequence");
  std::ofstream(dir + "/cfg.json") << R"({"model": {"latent_dim": 8, "hidden": 32}, "epochs_phase1": 1, "epochs_phase2": 1,
                                          "batch_size": 16, "spatial_vertices": 128})";
  auto r = run("synth --count 40 --seed 6 --actions walk,run --out " + dir + "/raw.npz --anchored-out " + dir + "/a.npz --anchors 20");
  ASSERT_EQ(r.code, 0) << r.output;
  r = run("train --data " + dir + "/a.npz --out " + dir + "/run --config " + dir + "/cfg.json");
  ASSERT_EQ(r.code, 0) << r.output;
  r = run("synth --count 1 --seed 9 --cycles 5 --actions walk --out " + dir + "/long.npz");
  ASSERT_EQ(r.code, 0) << r.output;
  // Encode the whole recording, decode it back at its frame rate, with its error and continuity.
  r = run("encode-sequence --model " + dir + "/run --data " + dir + "/long.npz --out " + dir + "/seq.npz");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto seq = LatentSequence::load(dir + "/seq.npz");
  const auto raw = RawDataset::load(dir + "/long.npz");
  EXPECT_EQ(seq.num_frames(), raw.motions[0].num_frames());
  EXPECT_GE(seq.num_cycles(), 4);
  r = run("decode-sequence --model " + dir + "/run --seq " + dir + "/seq.npz --data " + dir + "/long.npz --out " + dir + "/decoded");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("whole recording"), std::string::npos) << r.output;
  EXPECT_EQ(NpzFile::load(dir + "/decoded/sequence.npz").tensor("poses").size(0), raw.motions[0].num_frames());
  EXPECT_TRUE(std::ifstream(dir + "/decoded/sequence.glb").good());
  {
    const auto j = nlohmann::json::parse(test::read_text(dir + "/decoded/metrics.json"));
    EXPECT_GT(j["error"]["whole_mm"].get<double>(), 0.0);
    EXPECT_GT(j["continuity"]["boundaries"].get<int>(), 2);
  }
  r = run("eval sequence --model " + dir + "/run --data " + dir + "/long.npz --out " + dir + "/evalseq");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("1 recordings"), std::string::npos) << r.output;
  // Complete it from noisy markers as one latent sequence, against each cycle alone; the markers
  // it simulated, completed again by `complete --sequence`.
  r = run("eval sequence-completion --model " + dir + "/run --data " + dir + "/long.npz --seconds 4 --iterations 20 --frame-iterations 60 " +
          "--cycle-iterations 20 --candidates 0 --out " + dir + "/evalsc");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("1 recordings of 4 s"), std::string::npos) << r.output;
  {
    const auto j = nlohmann::json::parse(test::read_text(dir + "/evalsc/metrics.json"));
    EXPECT_GT(j["ours_mm"].get<double>(), 0.0);
    EXPECT_GT(j["cycles_alone_mm"].get<double>(), 0.0);
  }
  const std::string stem = dir + "/evalsc/completed/" + std::filesystem::path(raw.motions[0].source).stem().string();
  r = run("complete --model " + dir + "/run --markers " + stem + "_markers.npz --times " + stem + "_times.npz --sequence --sequence-iterations 20 " +
          "--candidates 0 --iterations 20 --no-glb --out " + dir + "/cseq");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_GE(LatentSequence::load(dir + "/cseq/sequence.npz").num_cycles(), 3);
  EXPECT_EQ(NpzFile::load(dir + "/cseq/motion.npz").tensor("poses").size(0), 121);  // 4 s at 30 fps
  expect_error("complete --model " + dir + "/run --markers " + stem + "_markers.npz --sequence --out " + dir + "/bad5", {"--sequence", "--times"});
  EXPECT_FALSE(std::filesystem::exists(dir + "/bad5"));
  // Generate from a plan of the training data's contents.
  r = run("generate --model " + dir + "/run --plan walk:2,run:2 --no-viewer --out " + dir + "/gen");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto generated = LatentSequence::load(dir + "/gen/sequence.npz");
  EXPECT_EQ(generated.num_cycles(), 5);  // 2 + 1 transition + 2
  EXPECT_TRUE(generated.chained);
  EXPECT_EQ(NpzFile::load(dir + "/gen/motion.npz").tensor("poses").size(0), generated.num_frames());
  // Bad plans and files: one line, nothing written.
  expect_error("generate --model " + dir + "/run --plan fly:2 --out " + dir + "/bad1", {"--plan", "fly", "known:", "run", "walk"});
  expect_error("generate --model " + dir + "/run --plan walk:0 --out " + dir + "/bad2", {"--plan", "positive"});
  expect_error("generate --model " + dir + "/run --plan walk-3 --out " + dir + "/bad3", {"--plan", "walk-3"});
  for (const char* bad : {"/bad1", "/bad2", "/bad3"}) EXPECT_FALSE(std::filesystem::exists(dir + bad)) << bad;
  {
    auto w = seq.to_npz();
    w.add("boundaries", torch::tensor(std::vector<int64_t>{0, 5}));
    w.save(dir + "/disagree.npz");
  }
  expect_error("decode-sequence --model " + dir + "/run --seq " + dir + "/disagree.npz --out " + dir + "/bad4", {"disagree.npz", "boundaries"});
  EXPECT_FALSE(std::filesystem::exists(dir + "/bad4"));
  r = run("synth --count 1 --seed 2 --out " + dir + "/one.npz");
  ASSERT_EQ(r.code, 0) << r.output;
  {
    auto one = RawDataset::load(dir + "/one.npz");
    one.motions[0].poses = one.motions[0].poses.narrow(0, 0, 5).clone();
    one.motions[0].trans = one.motions[0].trans.narrow(0, 0, 5).clone();
    one.save(dir + "/short.npz");
  }
  expect_error("encode-sequence --model " + dir + "/run --data " + dir + "/short.npz --out " + dir + "/short_seq.npz", {"frames", "cycle"});
  EXPECT_FALSE(std::filesystem::exists(dir + "/short_seq.npz"));
}

}  // namespace
}  // namespace motionspace

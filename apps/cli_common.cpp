#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "cli.h"
#include "motionspace/data/amass_import.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/motion/rotation.h"
#include "motionspace/runtime.h"

namespace motionspace::cli {

void add_common_options(CLI::App& app, CommonOptions& common) {
  app.add_option("--device", common.device, "cpu, cuda or cuda:N")->capture_default_str();
  app.add_option("--threads", common.threads, "CPU threads for tensor work (0 = OMP_NUM_THREADS when set, else all cores)")->capture_default_str();
}

torch::Device apply_common_options(const CommonOptions& common) {
  configure_threads(common.threads);
  return parse_device(common.device);
}

namespace {
std::string format_duration(double s) {
  char buf[32];
  if (s >= 3600) std::snprintf(buf, sizeof buf, "%dh%02dm", static_cast<int>(s / 3600), static_cast<int>(s / 60) % 60);
  else if (s >= 60) std::snprintf(buf, sizeof buf, "%dm%02ds", static_cast<int>(s / 60), static_cast<int>(s) % 60);
  else std::snprintf(buf, sizeof buf, "%.0fs", s);
  return buf;
}
}  // namespace

TrainCallback training_progress_printer() {
  const bool tty = ::isatty(STDERR_FILENO);
  return [tty](const TrainProgress& p) {
    if (p.end_of_epoch) {
      std::fprintf(stderr, "%s[phase %d] epoch %d/%d loss %.4g val %.1f mm (best %.1f) %.1fs%s\n", tty ? "\r" : "", p.phase, p.epoch,
                   p.epochs, p.loss, p.val_mm, p.best_mm, p.epoch_seconds, tty ? "                    " : "");
    } else if (tty && !std::isnan(p.loss)) {  // the loss arrives at most twice a second
      const double fraction = static_cast<double>(p.step) / static_cast<double>(p.steps_per_epoch);
      const int bar = static_cast<int>(fraction * 24);
      std::fprintf(stderr, "\r[phase %d] epoch %d/%d [%s%s] %3.0f%% ETA %s loss %.4g   ", p.phase, p.epoch + 1, p.epochs,
                   std::string(static_cast<size_t>(bar), '#').c_str(), std::string(static_cast<size_t>(24 - bar), '.').c_str(),
                   100 * fraction, format_duration(p.seconds_remaining).c_str(), p.loss);
    }
    std::fflush(stderr);
    return CallbackReturn::kContinue;
  };
}

std::vector<double> parse_numbers(const std::string& text, const std::string& option) {
  std::vector<double> out;
  size_t pos = 0;
  while (pos <= text.size()) {
    const size_t end = std::min(text.find(',', pos), text.size());
    const std::string tok = text.substr(pos, end - pos);
    char* stop = nullptr;
    const double v = std::strtod(tok.c_str(), &stop);
    if (tok.empty() || *stop != '\0') throw ParseError("", option, "expected comma-separated numbers, got '" + tok + "'");
    if (!std::isfinite(v)) throw ParseError("", option, "NaN or Inf is not allowed");
    out.push_back(v);
    pos = end + 1;
  }
  return out;
}

std::pair<torch::Tensor, torch::Tensor> load_pose(const std::string& spec, BodyModelImpl& body, int64_t motion, int64_t frame) {
  const auto dev = body.device();
  auto zeros_trans = torch::zeros({1, 3}, torch::TensorOptions().device(dev));
  auto identity = torch::eye(3, torch::TensorOptions().device(dev)).expand({1, 24, 3, 3}).clone();
  if (spec == "tpose") return {identity, zeros_trans};
  if (spec == "apose") {
    auto aa = torch::zeros({24, 3});
    aa[16][2] = -0.8;  // left arm down 45°
    aa[17][2] = 0.8;
    return {axis_angle_to_matrix(aa).unsqueeze(0).to(dev), zeros_trans};
  }
  RawMotion m;
  if (spec == "walk" || spec == "run") {
    SyntheticOptions o;
    o.count = 1;
    o.actions = {spec};
    o.beta_std = 0.0;
    m = synthesize_locomotion(body, o).motions[0];
    if (frame < 0) frame = m.num_frames() / 4;
  } else {
    const NpzFile f = NpzFile::load(spec);
    if (f.has("format")) {
      auto ds = RawDataset::load(spec);
      if (motion < 0 || motion >= static_cast<int64_t>(ds.size()))
        throw ParseError(spec, "--motion", "expected an index in [0," + std::to_string(ds.size()) + "), got " + std::to_string(motion));
      m = ds.motions[static_cast<size_t>(motion)];
    } else if (f.has("poses")) {
      m = load_amass(spec, body);
    } else {
      throw ParseError(spec, "poses", "missing key (expected a motionspace raw dataset or an AMASS-style npz)");
    }
    if (frame < 0) frame = 0;
  }
  if (frame >= m.num_frames()) throw ParseError(spec, "--frame", "expected a frame in [0," + std::to_string(m.num_frames()) + "), got " + std::to_string(frame));
  if (m.poses.size(1) != 24) throw ParseError(spec, "poses", "expected 24 joints, got " + std::to_string(m.poses.size(1)));
  return {axis_angle_to_matrix(m.poses[frame].to(dev)).unsqueeze(0), m.trans[frame].to(dev).unsqueeze(0)};
}

}  // namespace motionspace::cli

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "cli.h"
#include "motionspace/io/parse_error.h"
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
    if (p.step_skipped)
      std::fprintf(stderr, "%s[phase %d] epoch %d step %lld skipped: NaN/Inf loss or gradient (nothing updated; %lld this epoch)\n",
                   tty ? "\r" : "", p.phase, p.epoch + 1, static_cast<long long>(p.step), static_cast<long long>(p.skipped_steps));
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

}  // namespace motionspace::cli

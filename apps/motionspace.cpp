// motionspace: a structured latent space of 4D human body motion — command-line tool.
#include <c10/util/Exception.h>

#include <cstdlib>
#include <iostream>

#include "cli.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/process.h"
#include "motionspace/train/distributed.h"
#include "motionspace/config.h"

namespace {
std::string first_line(const std::string& s) { return s.substr(0, s.find('\n')); }
}  // namespace

int main(int argc, char** argv) {
  motionspace::configure_memory_allocator();
  motionspace::report_file_size_limit_as_error();
  CLI::App app{"motionspace: a structured latent space of 4D human body motion (Marsot et al., 3DV 2022)"};
  app.set_version_flag("--version", std::string("motionspace ") + motionspace::kVersion);
  app.require_subcommand(1);
  motionspace::cli::add_body_commands(app);
  motionspace::cli::add_data_commands(app);
  motionspace::cli::add_import_commands(app);
  motionspace::cli::add_eval_commands(app);
  motionspace::cli::add_model_commands(app);
  motionspace::cli::add_sequence_commands(app);
  motionspace::cli::add_complete_commands(app);
  motionspace::cli::add_bench_commands(app);
  motionspace::cli::add_demo_command(app);
  motionspace::cli::add_view_command(app);
  motionspace::cli::add_export_commands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
    std::cerr << "motionspace: error: " << first_line(e.what()) << " (see --help)\n";  // one line, as every other error
    return e.get_exit_code();
  } catch (const motionspace::ParseError& e) {
    std::cerr << "motionspace: error: " << first_line(e.what()) << "\n";
    return 2;
  } catch (const motionspace::DistributedError& e) {
    // A peer rank failed: its process group's threads may still wait on it, so the process ends
    // here without unwinding them (checkpoints are written atomically; the last one stays whole).
    std::cerr << "motionspace: error: " << first_line(e.what()) << std::endl;
    std::_Exit(3);
  } catch (const c10::Error& e) {
    std::cerr << "motionspace: error: " << first_line(e.what_without_backtrace()) << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "motionspace: error: " << first_line(e.what()) << "\n";
    return 1;
  }
  return 0;
}

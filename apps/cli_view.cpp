// `motionspace view FILES|DIRS --out SITE [--serve [PORT]]`: a static, offline site that plays the
// .glb motions side by side (web/viewer on three.js from web/node_modules).
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <regex>

#include "cli.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"

namespace motionspace::cli {
namespace {
namespace fs = std::filesystem;

struct ViewArgs {
  std::vector<std::string> inputs;
  std::string out;
  int port = 8000;
};

/// The three.js files the viewer imports (web/viewer/vendor.txt, relative to node_modules/three).
std::vector<std::string> vendor_files(const fs::path& web) {
  std::ifstream in(web / "viewer" / "vendor.txt");
  std::vector<std::string> files;
  for (std::string line; std::getline(in, line);)
    if (!line.empty() && line[0] != '#') files.push_back(line);
  return files;
}

/// Whether `dir` holds the viewer and every three.js file it imports.
bool is_web_dir(const fs::path& dir) {
  if (!fs::exists(dir / "viewer" / "viewer.js") || !fs::exists(dir / "viewer" / "vendor.txt")) return false;
  const auto files = vendor_files(dir);
  return !files.empty() && std::all_of(files.begin(), files.end(), [&](const std::string& f) { return fs::exists(dir / "node_modules" / "three" / f); });
}

/// The viewer's files: $MOTIONSPACE_WEB_DIR, else web/ beside the executable's folder (the Python
/// package's `motionspace/bin/motionspace` and `motionspace/web/`), else the source tree's web/.
fs::path web_dir() {
  if (const char* env = std::getenv("MOTIONSPACE_WEB_DIR")) {
    if (!is_web_dir(env)) throw ParseError(env, "MOTIONSPACE_WEB_DIR", "expected motionspace's web/ with viewer/ and node_modules/three (run `npm ci` in it)");
    return env;
  }
  std::error_code ec;
  const fs::path beside = fs::read_symlink("/proc/self/exe", ec).parent_path().parent_path() / "web";
  if (!ec && is_web_dir(beside)) return beside;
  const fs::path source = MOTIONSPACE_WEB_SOURCE_DIR;
  if (!fs::exists(source / "viewer" / "viewer.js")) throw ParseError(source.string(), "viewer", "the viewer's files are missing (set MOTIONSPACE_WEB_DIR to motionspace's web/)");
  if (!is_web_dir(source))
    throw ParseError(source.string(), "node_modules/three", "three.js is not installed: run `npm ci` in web/ (scripts/install-deps.sh does)");
  return source;
}

/// The .glb files of a directory, sorted.
std::vector<fs::path> glbs_in(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && e.path().extension() == ".glb") out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

/// Whether a directory is a latent interpolation (`interpolate` writes interp_000.glb …, one per k).
bool is_interpolation(const std::vector<fs::path>& files) {
  static const std::regex step("interp_[0-9]+\\.glb");
  return files.size() >= 2 && std::all_of(files.begin(), files.end(), [](const fs::path& f) { return std::regex_match(f.filename().string(), step); });
}

/// Copies the viewer and the parts of three.js it imports into `site`.
void copy_viewer(const fs::path& web, const fs::path& site) {
  for (const char* f : {"index.html", "viewer.js", "viewer.css"})
    fs::copy_file(web / "viewer" / f, site / f, fs::copy_options::overwrite_existing);
  const fs::path three = web / "node_modules" / "three", vendor = site / "vendor" / "three";
  for (const auto& f : vendor_files(web)) {
    fs::create_directories((vendor / f).parent_path());
    fs::copy_file(three / f, vendor / f, fs::copy_options::overwrite_existing);
  }
}

/// The columns of the inputs: a folder of interp_*.glb is one column of steps, any other .glb one column.
std::vector<ViewerColumn> columns_of(const std::vector<std::string>& inputs) {
  std::vector<ViewerColumn> columns;
  for (const auto& input : inputs) {
    const fs::path p(input);
    if (fs::is_directory(p)) {
      const auto files = glbs_in(p);
      if (files.empty()) throw ParseError(input, "", "no .glb files in this folder");
      if (is_interpolation(files)) {
        const fs::path folder = p.filename().empty() ? p.parent_path() : p;
        columns.push_back({folder.filename().string(), {}, std::vector<std::string>(files.begin(), files.end()), {}});
      } else {
        for (const auto& f : files) columns.push_back({f.stem().string(), f.string(), {}, {}});
      }
    } else if (p.extension() == ".glb" && fs::is_regular_file(p)) {
      columns.push_back({p.stem().string(), p.string(), {}, {}});
    } else {
      throw ParseError(input, "", "expected a .glb file or a folder of them");
    }
  }
  return columns;
}

void run_view(const ViewArgs& a, bool serve) {
  const fs::path site = a.out;
  const auto columns = columns_of(a.inputs);
  write_viewer_site(columns, site);
  size_t interpolations = 0;
  for (const auto& c : columns) interpolations += c.file.empty() ? 1 : 0;
  std::cout << "wrote " << (site / "index.html").string() << " (" << columns.size() - interpolations << " panels"
            << (interpolations ? ", " + std::to_string(interpolations) + " interpolation(s) of " + std::to_string(columns.back().steps.size()) + " steps" : "")
            << "; viewer files from " << web_dir().string() << ")\n";
  if (!serve) {
    std::cout << "serve it with: motionspace view … --serve, or any static HTTP server (browsers load modules over http only)\n";
    return;
  }
  const std::string port = std::to_string(a.port), url = "http://127.0.0.1:" + port + "/";
  std::cout << "serving " << site.string() << " at " << url << " (Ctrl-C stops)" << std::endl;
  const std::string dir = fs::absolute(site).string();
  execlp("python3", "python3", "-m", "http.server", port.c_str(), "--bind", "127.0.0.1", "--directory", dir.c_str(), static_cast<char*>(nullptr));
  throw std::runtime_error("--serve: cannot start python3 -m http.server (python3 missing?)");
}

}  // namespace

bool viewer_available() {
  try {
    web_dir();
    return true;
  } catch (const ParseError&) {
    return false;
  }
}

void write_viewer_site(const std::vector<ViewerColumn>& columns, const std::string& site_dir) {
  const fs::path web = web_dir(), site = site_dir;
  fs::create_directories(site / "motions");
  nlohmann::json manifest = {{"columns", nlohmann::json::array()}};
  int copied = 0;
  auto add = [&](const fs::path& file) {
    const std::string name = std::to_string(copied++) + "_" + file.filename().string();
    fs::copy_file(file, site / "motions" / name, fs::copy_options::overwrite_existing);
    return "motions/" + name;
  };
  for (const auto& c : columns) {
    if (!c.file.empty()) {
      nlohmann::json column = {{"name", c.name}, {"file", add(c.file)}};
      if (!c.points.empty()) column["points"] = add(c.points);
      manifest["columns"].push_back(column);
      continue;
    }
    nlohmann::json steps = nlohmann::json::array();
    for (size_t i = 0; i < c.steps.size(); ++i)
      steps.push_back({{"k", c.steps.size() > 1 ? static_cast<double>(i) / static_cast<double>(c.steps.size() - 1) : 0.0}, {"file", add(c.steps[i])}});
    manifest["columns"].push_back({{"name", c.name}, {"steps", steps}});
  }
  copy_viewer(web, site);
  write_file_atomically((site / "manifest.json").string(), manifest.dump(2) + "\n");
}

void add_view_command(CLI::App& app) {
  auto args = std::make_shared<ViewArgs>();
  auto* view = app.add_subcommand("view", "write a static site that plays .glb motions side by side (three.js), optionally serve it");
  view->add_option("inputs", args->inputs, ".glb files or folders (a folder of interp_*.glb gets a slider over k)")->required();
  view->add_option("--out", args->out, "output folder SITE")->required();
  auto* serve = view->add_option("--serve", args->port, "serve SITE on 127.0.0.1:PORT and print the URL")->expected(0, 1)->default_str("8000");
  view->callback([args, serve] { run_view(*args, serve->count() > 0); });
}

}  // namespace motionspace::cli

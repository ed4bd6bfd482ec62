// `motionspace report`: every analysis of Section 4 into one offline HTML page.
#include <nlohmann/json.hpp>

#include <chrono>
#include <ctime>
#include <filesystem>
#include <functional>
#include <iostream>
#include <sstream>

#include <fmt/format.h>

#include "cli_eval.h"
#include "motionspace/io/atomic_file.h"

namespace motionspace::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&': o += "&amp;"; break;
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '"': o += "&quot;"; break;
      default: o += c;
    }
  }
  return o;
}

/// A figure path from metrics.json, relative to the report folder.
std::string rel(const std::string& path, const std::string& root) { return fs::relative(fs::path(path), fs::path(root)).generic_string(); }

std::string img(const std::string& path, const std::string& root, const std::string& alt) {
  return fmt::format("<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>\n", escape(rel(path, root)), escape(alt), escape(alt));
}

std::string num(const json& v, int digits = 1) { return v.is_number() ? fmt::format("{:.{}f}", v.get<double>(), digits) : "–"; }

std::string recon_html(const json& j, const std::string& root) {
  std::string h = fmt::format("<p>{} motions, {} anchors; PCA baseline with {} components fitted on {} training motions.</p>\n", j["motions"].get<int>(),
                              j["anchors"].get<int>(), j["pca_components"].get<int>(), j["pca_training_motions"].get<int>());
  h += "<table><tr><th>model</th><th>mean (mm)</th><th>median (mm)</th><th>squared (m²)</th></tr>\n";
  for (const auto& [key, name] : std::vector<std::pair<std::string, std::string>>{
           {"ours", "ours"}, {"ours_phase1", "ours, phase 1"}, {"linear_start", "linear start (untrained)"}, {"pca", "PCA"}}) {
    if (!j["models"].contains(key)) continue;
    const auto& m = j["models"][key];
    h += fmt::format("<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.3e}</td></tr>\n", name, num(m["mean_mm"]), num(m["box_mm"]["median"]), m["squared_m2"].get<double>());
  }
  h += "</table>\n";
  for (const auto& f : j["figures"])
    if (f.get<std::string>().size() > 4 && f.get<std::string>().substr(f.get<std::string>().size() - 4) == ".png")
      h += img(f.get<std::string>(), root, fs::path(f.get<std::string>()).stem().string());
  return h;
}

/// The caption of a discriminant figure: what it was fitted on and each class's 5-NN accuracy in μ.
std::string structure_caption(const json& j, const std::string& labelling) {
  if (!j["labellings"].contains(labelling)) return "";
  const auto& m = j["labellings"][labelling];
  std::string h = "<p class=\"small\">Fisher's linear discriminants of μ by " + escape(labelling) + ", fitted on " +
                  escape(m.value("lda_fitted_on", std::string("these motions"))) + ".";
  const bool held_out = m["latent"].contains("knn5_heldout_accuracy_by_class");
  h += held_out ? " Held-out 5-NN accuracy in μ (against the training split):" : " 5-NN accuracy in μ (cross-validated by source):";
  for (const auto& [name, accuracy] : m["latent"][held_out ? "knn5_heldout_accuracy_by_class" : "knn5_accuracy_by_class"].items())
    h += fmt::format(" {} {} %;", escape(name), num(100.0 * accuracy.get<double>(), 0));
  return h + "</p>\n";
}

std::string structure_html(const json& j, const std::string& root) {
  std::string h = fmt::format("<p>{} motions. Silhouette / 5-NN accuracy (5 folds, grouped by source).</p>\n", j["motions"].get<int>());
  h += "<table><tr><th>labels</th><th>latent μ</th><th>latent μ/σ</th><th>PCA</th><th>raw χ</th></tr>\n";
  for (const auto& [name, m] : j["labellings"].items()) {
    h += "<tr><td>" + escape(name) + "</td>";
    for (const char* space : {"latent", "latent_scaled", "pca", "raw_chi"})
      h += fmt::format("<td>{} / {} %</td>", num(m[space]["silhouette"], 3), num(100.0 * m[space]["knn5_accuracy"].get<double>()));
    h += "</tr>\n";
  }
  h += "</table>\n";
  for (const auto& f : j["figures"]) {
    const auto s = f.get<std::string>();
    if (s.size() <= 4 || s.substr(s.size() - 4) != ".png") continue;
    h += img(s, root, fs::path(s).stem().string());
    const std::string stem = fs::path(s).stem().string();
    if (stem.size() > 4 && stem.substr(stem.size() - 4) == "_lda") h += structure_caption(j, stem.substr(10, stem.size() - 14));
  }
  return h;
}

std::string interpolation_html(const json& j, const std::string& root) {
  std::string h = fmt::format("<p>{} values of k; figures at k = {:.2f}: {}. Means over 0 &lt; k &lt; 1.</p>\n", j["steps"].get<int>(),
                              j["figure_k"].get<double>(), escape(j["figure_layout"].get<std::string>()));
  for (const auto& p : j["pairs"]) {
    h += "<h3>" + escape(p["name"].get<std::string>()) + "</h3>\n";
    h += "<table><tr><th>method</th><th>duration k=0 → 1 (s)</th><th>monotone</th><th>skating (cm/s)</th><th>penetration (mm)</th><th>jerk (m/s³)</th></tr>\n";
    const auto& ref = p["reference"];
    h += fmt::format("<tr><td>real start / target</td><td>{} / {}</td><td></td><td>{} / {}</td><td>{} / {}</td><td>{} / {}</td></tr>\n",
                     num(ref["duration_s"][0], 3), num(ref["duration_s"][1], 3), num(ref["skating_cm_s"][0], 2), num(ref["skating_cm_s"][1], 2),
                     num(ref["penetration_mm"][0]), num(ref["penetration_mm"][1]), num(ref["jerk_m_s3"][0]), num(ref["jerk_m_s3"][1]));
    for (const auto& [method, m] : p["methods"].items()) {
      const auto& d = m["duration_s"];
      h += fmt::format("<tr><td>{}</td><td>{} → {}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n", escape(method), num(d.front(), 3),
                       num(d.back(), 3), m["duration_monotone"].get<bool>() ? "yes" : "no", num(m["interior_mean"]["skating_cm_s"], 2),
                       num(m["interior_mean"]["penetration_mm"]), num(m["interior_mean"]["jerk_m_s3"]));
    }
    h += "</table>\n";
    if (p.contains("figure")) h += img(p["figure"].get<std::string>(), root, p["name"].get<std::string>() + ": start | PCA | SLERP | ours | target");
    if (p.contains("viewer"))
      h += fmt::format("<p><a href=\"{}\">Play it in the browser</a>: start | PCA | SLERP | ours | target, a slider over k "
                       "(the viewer loads over http: <code>motionspace view … --serve</code> or any static server in the report's folder).</p>\n",
                       escape(rel(p["viewer"].get<std::string>(), root)));
  }
  return h;
}

std::string morphology_html(const json& j, const std::string& root) {
  std::string h = fmt::format("<p>z* = μ of motion {} ({}, {:.3f} s); β = β̄ ± {} σ (scale: {}). {}</p>\n", j["motion"]["index"].get<int>(),
                              escape(j["motion"]["label"].get<std::string>()), j["motion"]["duration_s"].get<double>(), num(j["sigmas"]),
                              escape(j["beta_scale"].get<std::string>()),
                              escape(j["gradient"].get<std::string>()));
  h += "<table><tr><th>component</th><th>gradient max (mm/unit)</th><th>legs</th><th>arms</th><th>torso</th><th>head</th>"
       "<th>ours vs swap −σ max / mean (mm)</th><th>+σ max / mean (mm)</th><th>duration −σ / +σ (s)</th></tr>\n";
  for (const auto& c : j["components"]) {
    const auto& g = c["gradient_by_part_mm"];
    h += fmt::format("<tr><td>β{} {} (σ {})</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{} / {}</td><td>{} / {}</td><td>{} / {}</td></tr>\n",
                     c["component"].get<int>(), escape(c.value("name", "")), num(c["sigma"], 3), num(c["gradient_mm_per_unit"]["max"], 2), num(g["legs"], 2), num(g["arms"], 2),
                     num(g["torso"], 2), num(g["head"], 2), num(c["minus"]["distance_to_swap_mm"]["max"]), num(c["minus"]["distance_to_swap_mm"]["mean"]),
                     num(c["plus"]["distance_to_swap_mm"]["max"]), num(c["plus"]["distance_to_swap_mm"]["mean"]), num(c["minus"]["duration_s"], 3),
                     num(c["plus"]["duration_s"], 3));
  }
  h += "</table>\n";
  for (const auto& f : j["figures"]) {
    const auto s = f.get<std::string>();
    if (fs::path(s).stem() == "morphology") h += img(s, root, escape(j["figure_layout"].get<std::string>()));
  }
  return h;
}

std::string generation_html(const json& j, const std::string&) {
  std::string h = "<p>Samples against the held-out motions in a fixed feature space (" + escape(j["features"].get<std::string>()) +
                  "); FID of the training motions against the same held-out motions for reference. Prior: " +
                  escape(j["generation"]["prior"].get<std::string>()) + ".</p>\n";
  h += "<table><tr><th>samples</th><th>FID</th><th>FID / reference</th><th>precision</th><th>recall</th><th>diversity (data)</th>"
       "<th>nearest training motion (data)</th><th>duration p50 (s)</th><th>displacement p50 (m)</th><th>pelvis range p50 (m)</th></tr>\n";
  const auto& data = j["generation"]["data"];
  for (const auto& [key, name] : std::vector<std::pair<std::string, std::string>>{
           {"ours", "ours (the run's prior)"}, {"ours_mixture", "ours, the fitted mixture"}, {"ours_standard_normal", "ours, z ~ N(0, I)"}, {"pca", "PCA"}}) {
    if (!j["rows"].contains(key)) continue;
    const auto& r = j["rows"][key];
    h += fmt::format("<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{} ({})</td><td>{} ({})</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
                     name, num(r["fid"], 2), num(r["fid_ratio"], 2), num(r["precision"], 3), num(r["recall"], 3), num(r["diversity"], 2),
                     num(r["data_diversity"], 2), num(r["nearest_train"], 2), num(r["data_nearest_train"], 2),
                     num(r["samples"]["duration_s"]["p50"], 2), num(r["samples"]["displacement_m"]["p50"], 2),
                     num(r["samples"]["pelvis_range_m"]["p50"], 3));
  }
  h += fmt::format("<tr><td>held-out data</td><td>–</td><td>–</td><td>–</td><td>–</td><td>–</td><td>–</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
                   num(data["duration_s"]["p50"], 2), num(data["displacement_m"]["p50"], 2), num(data["pelvis_range_m"]["p50"], 3));
  return h + "</table>\n";
}

std::string plausibility_html(const json& j, const std::string&) {
  std::string h = fmt::format("<p>Played back at 30 fps on the floor of the real motions (y = {:.3f} m); definitions in docs/plausibility.md.</p>\n",
                              j["floor_y"].get<double>());
  h += "<table><tr><th>motions</th><th>skating ratio (GMD)</th><th>foot skate (NeMF, cm/frame)</th><th>penetration (% frames)</th>"
       "<th>penetration (mm)</th><th>float (mm)</th><th>jerk (m/s³)</th><th>contact slip (cm/s)</th></tr>\n";
  for (const auto& [key, row] : j["plausibility"].items())
    h += fmt::format("<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n", escape(key),
                     num(row["skating_ratio"], 3), num(row["foot_skate_cm_per_frame"], 2), num(json(100 * row["penetration_freq"].get<double>()), 1),
                     num(row["penetration_mm"], 1), num(row["float_mm"], 1), num(row["jerk"], 0), num(row["slip_cm_s"], 1));
  return h + "</table>\n";
}

}  // namespace

void run_report(const EvalArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  fs::create_directories(a.out);
  struct Part {
    std::string key, title;
    std::function<json(const EvalArgs&)> run;
    std::function<std::string(const json&, const std::string&)> html;
  };
  const std::vector<Part> parts = {{"recon", "Reconstruction (Section 4.2, Fig. 3)", run_recon, recon_html},
                                   {"structure", "Structure (Section 4.3, Fig. 1)", run_structure, structure_html},
                                   {"interpolate", "Interpolation (Section 4.3, Fig. 4)", run_interpolation, interpolation_html},
                                   {"morphology", "Morphology and motion (Section 4.4, Fig. 5)", run_morphology, morphology_html},
                                   {"generation", "Generation: samples against held-out motions", run_generation, generation_html},
                                   {"plausibility", "Plausibility: feet on the ground", run_plausibility, plausibility_html}};
  std::string body, timing;
  int failed = 0;
  for (const auto& p : parts) {
    EvalArgs sub = a;
    sub.out = (fs::path(a.out) / p.key).string();
    std::cout << "== " << p.title << "\n";
    body += "<h2 id=\"" + p.key + "\">" + escape(p.title) + "</h2>\n";
    try {
      const json j = p.run(sub);
      body += p.html(j, a.out);
      body += fmt::format("<p class=\"small\">All numbers: <a href=\"{0}/metrics.json\">{0}/metrics.json</a>.</p>\n", p.key);
      timing += fmt::format("<tr><td>{}</td><td>{:.1f}</td></tr>\n", p.key, j["seconds"].get<double>());
    } catch (const std::exception& e) {
      ++failed;
      std::cerr << "report: " << p.key << " failed: " << e.what() << "\n";
      body += "<p class=\"error\">failed: " + escape(e.what()) + "</p>\n";
      timing += fmt::format("<tr><td>{}</td><td>failed</td></tr>\n", p.key);
    }
  }
  const std::time_t now = std::time(nullptr);
  char date[32];
  std::strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", std::gmtime(&now));
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::string html = "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>motionspace report</title>\n<style>\n"
                     "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}\n"
                     "table{border-collapse:collapse;margin:0.8em 0}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}"
                     "td:first-child,th:first-child{text-align:left}th{background:#eee}\n"
                     "img{max-width:100%;border:1px solid #ddd}figure{margin:1em 0}figcaption{font-size:90%;color:#555}"
                     ".error{color:#b00;font-weight:bold}.small{font-size:85%;color:#555}\n</style></head><body>\n";
  html += "<h1>motionspace report</h1>\n";
  html += fmt::format("<p>Model <code>{}</code>, data <code>{}</code> (split: {}), written {}. Structured latent space of 4D human motion "
                      "(Marsot et al., 3DV 2022), Section 4.</p>\n",
                      escape(a.model), escape(a.data), escape(a.split), date);
  html += "<p><a href=\"#recon\">reconstruction</a> · <a href=\"#structure\">structure</a> · <a href=\"#interpolate\">interpolation</a> · "
          "<a href=\"#morphology\">morphology</a> · <a href=\"#generation\">generation</a> · <a href=\"#plausibility\">plausibility</a></p>\n";
  html += body;
  html += fmt::format("<h2>Time</h2>\n<table><tr><th>analysis</th><th>seconds</th></tr>\n{}<tr><td>report</td><td>{:.1f}</td></tr></table>\n", timing, total);
  html += "</body></html>\n";
  const std::string index = (fs::path(a.out) / "index.html").string();
  write_file_atomically(index, html);
  std::cout << fmt::format("wrote {} in {:.1f} s\n", index, total);
  if (failed) throw std::runtime_error(fmt::format("report: {} of {} analyses failed (see {})", failed, parts.size(), index));
}

}  // namespace motionspace::cli

#include "motionspace/analysis/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fmt/format.h>
#include <stdexcept>

#include "motionspace/io/atomic_file.h"

namespace motionspace {
namespace {

double quantile(const std::vector<double>& sorted, double q) {
  const double pos = q * static_cast<double>(sorted.size() - 1);
  const size_t i = static_cast<size_t>(std::floor(pos));
  const double t = pos - static_cast<double>(i);
  return i + 1 < sorted.size() ? (1 - t) * sorted[i] + t * sorted[i + 1] : sorted[i];
}

std::string quote(const std::string& s) {
  std::string out = "\"";
  for (char c : s) out += (c == '"' || c == '\\') ? std::string("\\") + c : std::string(1, c);
  return out + "\"";
}

/// Runs a gnuplot script that writes `output` (first to a temporary name, then renamed).
void run_gnuplot(const std::string& script_body, const std::string& terminal, const std::string& output) {
  write_atomically(output, [&](const std::string& tmp) {
    const std::string script = "set terminal " + terminal + "\nset output " + quote(tmp) + "\n" + script_body;
    FILE* p = popen("gnuplot 2>&1", "w");
    if (!p) throw std::runtime_error("plot: cannot start gnuplot (install gnuplot-nox)");
    std::fwrite(script.data(), 1, script.size(), p);
    const int status = pclose(p);
    if (status != 0) throw std::runtime_error("plot: gnuplot failed writing " + output + " (is gnuplot-nox installed?)");
  });
}

const char* kColors[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"};

}  // namespace

TukeyBox tukey_box(std::vector<double> v) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  if (v.empty()) throw std::invalid_argument("tukey_box: no finite values");
  std::sort(v.begin(), v.end());
  TukeyBox b;
  b.q1 = quantile(v, 0.25);
  b.median = quantile(v, 0.5);
  b.q3 = quantile(v, 0.75);
  const double iqr = b.q3 - b.q1, lo = b.q1 - 1.5 * iqr, hi = b.q3 + 1.5 * iqr;
  b.whisker_low = b.q1;
  b.whisker_high = b.q3;
  double sum = 0;
  for (double x : v) {
    sum += x;
    if (x < lo || x > hi) b.outliers.push_back(x);
    else {
      b.whisker_low = std::min(b.whisker_low, x);
      b.whisker_high = std::max(b.whisker_high, x);
    }
  }
  b.mean = sum / static_cast<double>(v.size());
  return b;
}

bool gnuplot_available() { return std::system("gnuplot --version > /dev/null 2>&1") == 0; }

void write_box_plot(const std::string& stem, const std::vector<Series>& groups, const std::string& title, const std::string& ylabel) {
  if (groups.empty()) throw std::invalid_argument("write_box_plot: no groups");
  // Boxes as candlesticks (x, q1, whisker_low, whisker_high, q3), medians as a segment, outliers as points.
  std::string boxes, medians, outliers, xtics;
  for (size_t g = 0; g < groups.size(); ++g) {
    const auto b = tukey_box(groups[g].values);
    const double x = static_cast<double>(g + 1);
    boxes += fmt::format("{} {} {} {} {}\n", x, b.q1, b.whisker_low, b.whisker_high, b.q3);
    medians += fmt::format("{} {} {} {} {}\n", x, b.median, b.median, b.median, b.median);
    for (double o : b.outliers) outliers += fmt::format("{} {}\n", x, o);
    xtics += fmt::format("{}{} {}", g ? ", " : "", quote(groups[g].name), x);
  }
  if (outliers.empty()) outliers = "nan nan\n";
  const std::string body = fmt::format(
      "set title {}\nset ylabel {}\nset xrange [0.4:{}]\nset xtics ({})\nset grid ytics\nset boxwidth 0.5\nset style fill solid 0.35\n"
      "$boxes << EOD\n{}EOD\n$medians << EOD\n{}EOD\n$outliers << EOD\n{}EOD\n"
      "plot $boxes using 1:2:3:4:5 with candlesticks whiskerbars 0.5 lc rgb '#1f77b4' lw 1.5 notitle, "
      "$medians using 1:2:3:4:5 with candlesticks lc rgb '#000000' lw 2 notitle, "
      "$outliers using 1:2 with points pt 6 ps 0.6 lc rgb '#d62728' notitle\n",
      quote(title), quote(ylabel), groups.size() + 0.6, xtics, boxes, medians, outliers);
  run_gnuplot(body, "pngcairo noenhanced size 900,600 font 'Sans,11'", stem + ".png");
  run_gnuplot(body, "svg noenhanced size 900,600 font 'Sans,11'", stem + ".svg");
}

void write_line_plot(const std::string& stem, const std::vector<Series>& lines, const std::string& title, const std::string& xlabel,
                     const std::string& ylabel, double x0, double dx) {
  if (lines.empty()) throw std::invalid_argument("write_line_plot: no lines");
  std::string data, plot = "plot ";
  for (size_t l = 0; l < lines.size(); ++l) {
    data += fmt::format("$d{} << EOD\n", l);
    for (size_t i = 0; i < lines[l].values.size(); ++i) data += fmt::format("{} {}\n", x0 + dx * static_cast<double>(i), lines[l].values[i]);
    data += "EOD\n";
    plot += fmt::format("{}$d{} using 1:2 with lines lw 2 lc rgb '{}' title {}", l ? ", " : "", l, kColors[l % 10], quote(lines[l].name));
  }
  const std::string body = fmt::format("set title {}\nset xlabel {}\nset ylabel {}\nset grid\nset key top left\n{}{}\n", quote(title), quote(xlabel),
                                       quote(ylabel), data, plot);
  run_gnuplot(body, "pngcairo noenhanced size 900,600 font 'Sans,11'", stem + ".png");
  run_gnuplot(body, "svg noenhanced size 900,600 font 'Sans,11'", stem + ".svg");
}

void write_scatter_plot(const std::string& stem, const std::vector<PointSeries>& groups, const std::string& title, const std::string& xlabel,
                        const std::string& ylabel) {
  if (groups.empty()) throw std::invalid_argument("write_scatter_plot: no groups");
  std::string data, plot = "plot ";
  const int kPoints[] = {7, 5, 9, 11, 13, 15};
  for (size_t g = 0; g < groups.size(); ++g) {
    data += fmt::format("$d{} << EOD\n", g);
    for (size_t i = 0; i < groups[g].x.size() && i < groups[g].y.size(); ++i) data += fmt::format("{} {}\n", groups[g].x[i], groups[g].y[i]);
    if (groups[g].x.empty()) data += "nan nan\n";
    data += "EOD\n";
    plot += fmt::format("{}$d{} using 1:2 with points pt {} ps 0.8 lc rgb '{}' title {}", g ? ", " : "", g, kPoints[(g / 10) % 6], kColors[g % 10],
                        quote(groups[g].name));
  }
  const std::string body = fmt::format("set title {}\nset xlabel {}\nset ylabel {}\nset grid\nset key outside right top\n{}{}\n", quote(title),
                                       quote(xlabel), quote(ylabel), data, plot);
  run_gnuplot(body, "pngcairo noenhanced size 1000,700 font 'Sans,11'", stem + ".png");
  run_gnuplot(body, "svg noenhanced size 1000,700 font 'Sans,11'", stem + ".svg");
}

}  // namespace motionspace

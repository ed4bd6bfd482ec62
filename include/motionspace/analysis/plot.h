#pragma once
/// @file plot.h
/// Figures for the analysis commands, drawn by gnuplot (Debian `gnuplot-nox`: headless, with the
/// cairo PNG and the SVG terminals). Why gnuplot: a maintained, scriptable plotter that needs no
/// display, writes both raster and vector output, and is one Debian package; the statistics
/// (quartiles, whiskers) are computed here, so the figures show exactly the numbers in the JSON.
#include <string>
#include <vector>

namespace motionspace {

/// Tukey's box: quartiles, whiskers at the most extreme data within 1.5 IQR, the rest outliers.
struct TukeyBox {
  double q1 = 0, median = 0, q3 = 0, whisker_low = 0, whisker_high = 0, mean = 0;
  std::vector<double> outliers;
};
/// @param[in] values at least one finite value @return the box (linear-interpolated quartiles)
TukeyBox tukey_box(std::vector<double> values);

/// One named series of a plot.
struct Series {
  std::string name;
  std::vector<double> values;  ///< box plots: the data; line plots: y at x = 0, 1, …
};

/// Named points of a scatter plot.
struct PointSeries {
  std::string name;
  std::vector<double> x, y;
};

/// Whether gnuplot can be run.
bool gnuplot_available();

/// Tukey box plots side by side, written as `<stem>.png` and `<stem>.svg` (atomically).
/// @throws std::runtime_error when gnuplot is missing or fails
void write_box_plot(const std::string& stem, const std::vector<Series>& groups, const std::string& title, const std::string& ylabel);

/// Line plots over a shared x axis (x_i = x0 + i·dx), as `<stem>.png` and `<stem>.svg`.
void write_line_plot(const std::string& stem, const std::vector<Series>& lines, const std::string& title, const std::string& xlabel,
                     const std::string& ylabel, double x0 = 0.0, double dx = 1.0);

/// Scatter plot, one colour per series with a legend, as `<stem>.png` and `<stem>.svg`.
void write_scatter_plot(const std::string& stem, const std::vector<PointSeries>& groups, const std::string& title, const std::string& xlabel,
                        const std::string& ylabel);

}  // namespace motionspace

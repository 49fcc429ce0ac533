#pragma once
// Minimal line/bar plots to PNG (OpenCV drawing), for benchmark and replay figures.
#include <string>
#include <vector>

namespace cell::io {

struct Series {
  std::string label;
  std::vector<double> x;
  std::vector<double> y;
};

/// Line plot of several series with axes, round ticks and a legend; each series has its own
/// marker and line style, so that series on the same points all show. Throws on a write failure.
void linePlot(const std::string& path, const std::string& title, const std::string& xlabel,
              const std::string& ylabel, const std::vector<Series>& series, bool log_y = false);

/// About `about` round ticks (steps of 1, 2, 2.5 or 5 times a power of ten) covering [lo, hi],
/// the first at or below lo, the last at or above hi.
std::vector<double> niceTicks(double lo, double hi, int about);
/// Histogram of `values` with `bins` bins.
void histogram(const std::string& path, const std::string& title, const std::string& xlabel,
               const std::vector<double>& values, int bins);

}  // namespace cell::io

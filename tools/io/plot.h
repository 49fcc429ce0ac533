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

/// Line plot of several series with axes, ticks and a legend. Throws on a write failure.
void linePlot(const std::string& path, const std::string& title, const std::string& xlabel,
              const std::string& ylabel, const std::vector<Series>& series, bool log_y = false);

/// Histogram of `values` with `bins` bins.
void histogram(const std::string& path, const std::string& title, const std::string& xlabel,
               const std::vector<double>& values, int bins);

}  // namespace cell::io

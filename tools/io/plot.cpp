#include "io/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace cell::io {
namespace {

const cv::Scalar kColours[] = {{200, 80, 30}, {40, 40, 220}, {40, 160, 40}, {160, 40, 160}, {0, 140, 220}, {90, 90, 90}};
constexpr int kW = 900, kH = 560, kL = 90, kR = 30, kT = 50, kB = 70;

std::string tick(double v) {
  char b[32];
  std::snprintf(b, sizeof b, std::abs(v) >= 100 || v == std::floor(v) ? "%.0f" : "%.3g", v);
  return b;
}

struct Frame {
  double x0, x1, y0, y1;
  bool log_y;
  cv::Point map(double x, double y) const {
    const double fy = log_y ? (std::log10(std::max(y, 1e-12)) - y0) / (y1 - y0) : (y - y0) / (y1 - y0);
    return {kL + static_cast<int>((x - x0) / (x1 - x0) * (kW - kL - kR)),
            kH - kB - static_cast<int>(fy * (kH - kT - kB))};
  }
};

void axes(cv::Mat& img, const Frame& f, const std::string& title, const std::string& xl, const std::string& yl) {
  cv::rectangle(img, cv::Point(kL, kT), cv::Point(kW - kR, kH - kB), cv::Scalar(0, 0, 0), 1);
  cv::putText(img, title, cv::Point(kL, 32), cv::FONT_HERSHEY_SIMPLEX, 0.7, cv::Scalar(0, 0, 0), 2);
  cv::putText(img, xl, cv::Point(kW / 2 - 60, kH - 20), cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0), 1);
  cv::putText(img, yl, cv::Point(8, kT - 10), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1);
  for (int i = 0; i <= 5; ++i) {
    const double x = f.x0 + (f.x1 - f.x0) * i / 5;
    const cv::Point p = f.map(x, f.log_y ? std::pow(10, f.y0) : f.y0);
    cv::line(img, p, p + cv::Point(0, 5), cv::Scalar(0, 0, 0));
    cv::putText(img, tick(x), p + cv::Point(-12, 22), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1);
    const double yv = f.y0 + (f.y1 - f.y0) * i / 5;
    const double y = f.log_y ? std::pow(10, yv) : yv;
    const cv::Point q = f.map(f.x0, y);
    cv::line(img, q, q - cv::Point(5, 0), cv::Scalar(0, 0, 0));
    cv::putText(img, tick(y), q + cv::Point(-80, 5), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1);
  }
}

void save(const std::string& path, const cv::Mat& img) {
  if (!cv::imwrite(path, img)) throw std::runtime_error(path + ": cannot write the plot");
}

}  // namespace

void linePlot(const std::string& path, const std::string& title, const std::string& xlabel,
              const std::string& ylabel, const std::vector<Series>& series, bool log_y) {
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto& s : series)
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      const double y = log_y ? std::log10(std::max(s.y[i], 1e-12)) : s.y[i];
      y0 = std::min(y0, y);
      y1 = std::max(y1, y);
    }
  if (x0 > x1) { x0 = 0; x1 = 1; y0 = 0; y1 = 1; }
  if (x1 - x0 < 1e-12) x1 = x0 + 1;
  if (!log_y) y0 = std::min(y0, 0.0);
  if (y1 - y0 < 1e-12) y1 = y0 + 1;
  y1 += 0.05 * (y1 - y0);
  const Frame f{x0, x1, y0, y1, log_y};
  cv::Mat img(kH, kW, CV_8UC3, cv::Scalar(255, 255, 255));
  axes(img, f, title, xlabel, ylabel);
  for (std::size_t k = 0; k < series.size(); ++k) {
    const cv::Scalar c = kColours[k % 6];
    const auto& s = series[k];
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      const cv::Point p = f.map(s.x[i], s.y[i]);
      cv::circle(img, p, 4, c, cv::FILLED);
      if (i > 0) cv::line(img, f.map(s.x[i - 1], s.y[i - 1]), p, c, 2, cv::LINE_AA);
    }
    cv::putText(img, s.label, cv::Point(kW - kR - 170, kT + 22 + 22 * static_cast<int>(k)), cv::FONT_HERSHEY_SIMPLEX, 0.55, c, 2);
  }
  save(path, img);
}

void histogram(const std::string& path, const std::string& title, const std::string& xlabel,
               const std::vector<double>& values, int bins) {
  cv::Mat img(kH, kW, CV_8UC3, cv::Scalar(255, 255, 255));
  double lo = 0, hi = 1;
  if (!values.empty()) {
    lo = *std::min_element(values.begin(), values.end());
    hi = *std::max_element(values.begin(), values.end());
  }
  if (hi - lo < 1e-12) hi = lo + 1;
  std::vector<int> counts(static_cast<std::size_t>(bins), 0);
  for (double v : values) {
    const int b = std::min(bins - 1, static_cast<int>((v - lo) / (hi - lo) * bins));
    ++counts[static_cast<std::size_t>(b)];
  }
  const int cmax = std::max(1, *std::max_element(counts.begin(), counts.end()));
  const Frame f{lo, hi, 0, cmax * 1.05, false};
  axes(img, f, title, xlabel, "count");
  for (int b = 0; b < bins; ++b) {
    const cv::Point p0 = f.map(lo + (hi - lo) * b / bins, 0);
    const cv::Point p1 = f.map(lo + (hi - lo) * (b + 1) / bins, counts[static_cast<std::size_t>(b)]);
    cv::rectangle(img, p0, p1, kColours[0], cv::FILLED);
  }
  save(path, img);
}

}  // namespace cell::io

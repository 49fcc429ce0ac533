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

std::string tick(double v, double step) {
  char b[32];
  // As many decimals as the step has: 0.2 -> "0.4", 0.05 -> "0.35", 20 -> "40".
  const int decimals = step >= 1 ? 0 : static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  std::snprintf(b, sizeof b, "%.*f", std::max(0, decimals), std::abs(v) < step * 1e-6 ? 0.0 : v);
  return b;
}

struct Frame {
  double x0, x1, y0, y1;  // y in log10 when log_y
  bool log_y;
  cv::Point map(double x, double y) const {
    const double fy = log_y ? (std::log10(std::max(y, 1e-12)) - y0) / (y1 - y0) : (y - y0) / (y1 - y0);
    return {kL + static_cast<int>((x - x0) / (x1 - x0) * (kW - kL - kR)),
            kH - kB - static_cast<int>(fy * (kH - kT - kB))};
  }
};

/// The y label, turned a quarter to read along the axis, left of the tick labels.
void verticalLabel(cv::Mat& img, const std::string& text) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, 0.5, 1, &base);
  cv::Mat strip(sz.height + base + 4, sz.width + 4, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(strip, text, cv::Point(2, sz.height + 1), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::Mat turned;
  cv::rotate(strip, turned, cv::ROTATE_90_COUNTERCLOCKWISE);
  const int y = std::max(0, (kT + kH - kB) / 2 - turned.rows / 2);
  const int h = std::min(turned.rows, kH - y);
  turned(cv::Rect(0, 0, turned.cols, h)).copyTo(img(cv::Rect(6, y, turned.cols, h)));
}

void axes(cv::Mat& img, const Frame& f, const std::string& title, const std::string& xl, const std::string& yl,
          const std::vector<double>& xt, const std::vector<double>& yt) {
  cv::rectangle(img, cv::Point(kL, kT), cv::Point(kW - kR, kH - kB), cv::Scalar(0, 0, 0), 1);
  cv::putText(img, title, cv::Point(kL, 32), cv::FONT_HERSHEY_SIMPLEX, 0.7, cv::Scalar(0, 0, 0), 2, cv::LINE_AA);
  cv::putText(img, xl, cv::Point(kW / 2 - 60, kH - 20), cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  verticalLabel(img, yl);
  const double xs = xt.size() > 1 ? xt[1] - xt[0] : 1;
  for (const double x : xt) {
    const cv::Point p = f.map(x, f.log_y ? std::pow(10, f.y0) : f.y0);
    cv::line(img, p, p + cv::Point(0, 5), cv::Scalar(0, 0, 0));
    const std::string t = tick(x, xs);
    cv::putText(img, t, p + cv::Point(-4 * static_cast<int>(t.size()), 22), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  const double ys = yt.size() > 1 ? yt[1] - yt[0] : 1;
  for (const double yv : yt) {
    const double y = f.log_y ? std::pow(10, yv) : yv;
    const cv::Point q = f.map(f.x0, y);
    cv::line(img, q, q - cv::Point(5, 0), cv::Scalar(0, 0, 0));
    const std::string t = f.log_y ? tick(y, std::min(1.0, y)) : tick(y, ys);
    cv::putText(img, t, q + cv::Point(-10 - 9 * static_cast<int>(t.size()), 5), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
  }
}

/// Series k's marker: a shape of its own, so that series on the same points all show.
void marker(cv::Mat& img, cv::Point p, std::size_t k, const cv::Scalar& c) {
  const int r = 7 - static_cast<int>(k % 4);  // later series smaller: drawn on top, the earlier one shows around it
  switch (k % 5) {
    case 0: cv::circle(img, p, r, c, 2, cv::LINE_AA); break;
    case 1: cv::rectangle(img, p - cv::Point(r - 2, r - 2), p + cv::Point(r - 2, r - 2), c, cv::FILLED); break;
    case 2: {
      const std::vector<cv::Point> tri{p + cv::Point(0, -r), p + cv::Point(r, r - 2), p + cv::Point(-r, r - 2)};
      cv::polylines(img, tri, true, c, 2, cv::LINE_AA);
      break;
    }
    case 3:
      cv::line(img, p - cv::Point(r, r), p + cv::Point(r, r), c, 2, cv::LINE_AA);
      cv::line(img, p - cv::Point(r, -r), p + cv::Point(r, -r), c, 2, cv::LINE_AA);
      break;
    default: {
      const std::vector<cv::Point> dia{p + cv::Point(0, -r), p + cv::Point(r, 0), p + cv::Point(0, r), p + cv::Point(-r, 0)};
      cv::fillConvexPoly(img, dia, c, cv::LINE_AA);
    }
  }
}

/// A line drawn solid (series 0), dashed (1), dotted (2), ...: overlapping series stay apart.
void styledLine(cv::Mat& img, cv::Point a, cv::Point b, std::size_t k, const cv::Scalar& c) {
  if (k % 3 == 0) {
    cv::line(img, a, b, c, 2, cv::LINE_AA);
    return;
  }
  const double len = std::hypot(b.x - a.x, b.y - a.y);
  const double on = k % 3 == 1 ? 10 : 3, off = k % 3 == 1 ? 6 : 5;
  for (double t = 0; t < len; t += on + off) {
    const double t1 = std::min(len, t + on);
    const cv::Point p(static_cast<int>(a.x + (b.x - a.x) * t / len), static_cast<int>(a.y + (b.y - a.y) * t / len));
    const cv::Point q(static_cast<int>(a.x + (b.x - a.x) * t1 / len), static_cast<int>(a.y + (b.y - a.y) * t1 / len));
    cv::line(img, p, q, c, 2, cv::LINE_AA);
  }
}

}  // namespace

std::vector<double> niceTicks(double lo, double hi, int about) {
  if (!(hi > lo)) hi = lo + 1;
  const double raw = (hi - lo) / std::max(1, about);
  const double mag = std::pow(10, std::floor(std::log10(raw)));
  double step = mag;
  for (const double m : {1.0, 2.0, 2.5, 5.0, 10.0})
    if (m * mag >= raw) {
      step = m * mag;
      break;
    }
  std::vector<double> t;
  for (double v = std::floor(lo / step + 1e-9) * step; v <= hi + step * 1e-9; v += step) t.push_back(std::abs(v) < step * 1e-9 ? 0.0 : v);
  if (t.front() > lo + step * 1e-9) t.insert(t.begin(), t.front() - step);
  if (t.back() < hi - step * 1e-9) t.push_back(t.back() + step);
  return t;
}

namespace {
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
  // Round ticks; the frame spans whole ticks (decades on a log axis).
  const std::vector<double> xt = niceTicks(x0, x1, 5);
  std::vector<double> yt;
  if (log_y) {
    for (double d = std::floor(y0); d <= std::ceil(y1) + 1e-9; d += 1) yt.push_back(d);
    if (yt.size() < 2) yt.push_back(yt.back() + 1);
  } else {
    yt = niceTicks(y0, y1, 5);
  }
  const Frame f{xt.front(), xt.back(), yt.front(), yt.back(), log_y};
  cv::Mat img(kH, kW, CV_8UC3, cv::Scalar(255, 255, 255));
  axes(img, f, title, xlabel, ylabel, xt, yt);
  for (std::size_t k = 0; k < series.size(); ++k) {
    const cv::Scalar c = kColours[k % 6];
    const auto& s = series[k];
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      const cv::Point p = f.map(s.x[i], s.y[i]);
      if (i > 0) styledLine(img, f.map(s.x[i - 1], s.y[i - 1]), p, k, c);
    }
    for (std::size_t i = 0; i < s.x.size(); ++i) marker(img, f.map(s.x[i], s.y[i]), k, c);
    // The legend: marker, line style and name, top right inside the frame.
    const cv::Point at(kW - kR - 210, kT + 20 + 22 * static_cast<int>(k));
    styledLine(img, at + cv::Point(-4, -4), at + cv::Point(26, -4), k, c);
    marker(img, at + cv::Point(11, -4), k, c);
    cv::putText(img, s.label, at + cv::Point(34, 0), cv::FONT_HERSHEY_SIMPLEX, 0.55, c, 2, cv::LINE_AA);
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
  const std::vector<double> yt = niceTicks(0, cmax, 5);
  std::vector<double> xt = niceTicks(lo, hi, 5);
  // The bins keep their own edges; the frame spans the round ticks around them.
  const Frame f{xt.front(), xt.back(), 0, yt.back(), false};
  axes(img, f, title, xlabel, "count", xt, yt);
  for (int b = 0; b < bins; ++b) {
    const cv::Point p0 = f.map(lo + (hi - lo) * b / bins, 0);
    const cv::Point p1 = f.map(lo + (hi - lo) * (b + 1) / bins, counts[static_cast<std::size_t>(b)]);
    cv::rectangle(img, p0, p1, kColours[0], cv::FILLED);
  }
  save(path, img);
}

}  // namespace cell::io

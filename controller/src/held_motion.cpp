#include "controller/held_motion.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace cell {
namespace {
double turn(const Pose& a, const Pose& b) { return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle(); }

/// Distance from `at` to the segment a -> b, the position projected onto it and the turn
/// taken at the same fraction (or, for a pure turn, the fraction of the turn nearest).
double segmentDistance(const Pose& a, const Pose& b, const Pose& at, double m_per_rad) {
  const Eigen::Vector3d d = b.translation() - a.translation();
  const double len2 = d.squaredNorm();
  double f = 0;
  if (len2 > 1e-12) {
    f = std::clamp((at.translation() - a.translation()).dot(d) / len2, 0.0, 1.0);
  } else {
    const double whole = turn(a, b);
    if (whole > 1e-9) f = std::clamp(turn(a, at) / whole, 0.0, 1.0);
  }
  const Eigen::Vector3d p = a.translation() + f * d;
  const Eigen::Quaterniond q = Eigen::Quaterniond(a.linear()).slerp(f, Eigen::Quaterniond(b.linear()));
  const double ang = Eigen::AngleAxisd(q.toRotationMatrix().transpose() * at.linear()).angle();
  return (at.translation() - p).norm() + m_per_rad * ang;
}

double capOf(const rsi::SegmentOptions& o) { return o.cap_mps > 0 ? o.cap_mps : std::numeric_limits<double>::infinity(); }
}  // namespace

int heldSegment(const Pose& start, const std::vector<Pose>& targets, const Pose& at, double m_per_rad) {
  int best = 0;
  double best_d = std::numeric_limits<double>::infinity();
  Pose from = start;
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const double d = segmentDistance(from, targets[i], at, m_per_rad);
    // A tie (the corner itself) goes to the later segment: the corner is reached.
    if (d <= best_d + 1e-9) {
      best_d = d;
      best = static_cast<int>(i);
    }
    from = targets[i];
  }
  return best;
}

HeldWay wayForward(const std::vector<Pose>& targets, const std::vector<rsi::SegmentOptions>& options, int k) {
  HeldWay w;
  const std::size_t from = static_cast<std::size_t>(std::clamp(k, 0, static_cast<int>(targets.size())));
  w.targets.assign(targets.begin() + static_cast<std::ptrdiff_t>(from), targets.end());
  for (std::size_t i = from; i < targets.size(); ++i) w.options.push_back(i < options.size() ? options[i] : rsi::SegmentOptions{});
  if (!w.options.empty()) w.options.back().via = false;
  return w;
}

HeldWay wayBack(const Pose& start, const std::vector<Pose>& targets, const std::vector<rsi::SegmentOptions>& options, int k) {
  HeldWay w;
  const int n = static_cast<int>(targets.size());
  k = std::clamp(k, 0, n);
  auto cap = [&](int i) { return i >= 0 && i < static_cast<int>(options.size()) ? capOf(options[static_cast<std::size_t>(i)]) : std::numeric_limits<double>::infinity(); };
  // Leg j of the way back runs along segment (k - j) of the way there, reversed.
  for (int i = k - 1; i >= -1; --i) {
    w.targets.push_back(i >= 0 ? targets[static_cast<std::size_t>(i)] : start);
    rsi::SegmentOptions o;
    const double c = cap(i + 1);
    o.cap_mps = std::isfinite(c) ? c : 0.0;
    w.options.push_back(o);
  }
  return w;
}

}  // namespace cell

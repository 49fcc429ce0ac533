#pragma once
// Private: a uniform hash grid over a point set for radius and k-nearest queries. Cells are
// `cell` wide; a radius query with r <= cell visits the 27 surrounding cells.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <vector>

namespace cell::perception {

class SpatialGrid {
 public:
  SpatialGrid(const std::vector<Eigen::Vector3f>& pts, float cell) : pts_(pts), inv_(1.0f / cell) {
    // Counting sort of points by cell key: one array of indices, one map from key to range.
    std::vector<std::pair<uint64_t, int>> keyed(pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) keyed[i] = {key(pts[i]), static_cast<int>(i)};
    std::sort(keyed.begin(), keyed.end());
    order_.resize(pts.size());
    ranges_.reserve(pts.size() / 4 + 16);
    for (std::size_t i = 0; i < keyed.size();) {
      std::size_t j = i;
      while (j < keyed.size() && keyed[j].first == keyed[i].first) {
        order_[j] = keyed[j].second;
        ++j;
      }
      ranges_.emplace(keyed[i].first, std::make_pair(static_cast<int>(i), static_cast<int>(j)));
      i = j;
    }
  }

  /// Indices of points within r of q (r <= cell), appended to out (cleared first).
  void radius(const Eigen::Vector3f& q, float r, std::vector<int>& out) const {
    out.clear();
    const float r2 = r * r;
    forEachCandidate(q, [&](int idx) {
      if ((pts_[idx] - q).squaredNorm() <= r2) out.push_back(idx);
    });
  }

  /// Up to k nearest neighbours within the 27 cells (excluding `self`), distances returned.
  void knn(const Eigen::Vector3f& q, int k, int self, std::vector<std::pair<float, int>>& out) const {
    out.clear();
    forEachCandidate(q, [&](int idx) {
      if (idx != self) out.emplace_back((pts_[idx] - q).squaredNorm(), idx);
    });
    const std::size_t kk = std::min<std::size_t>(static_cast<std::size_t>(k), out.size());
    std::partial_sort(out.begin(), out.begin() + static_cast<long>(kk), out.end());
    out.resize(kk);
  }

 private:
  // Every point in the 3 x 3 x 3 cells around q.
  template <class F>
  void forEachCandidate(const Eigen::Vector3f& q, F&& f) const {
    const int cx = coord(q.x()), cy = coord(q.y()), cz = coord(q.z());
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = ranges_.find(pack(cx + dx, cy + dy, cz + dz));
          if (it == ranges_.end()) continue;
          for (int j = it->second.first; j < it->second.second; ++j) f(order_[j]);
        }
  }
  int coord(float v) const { return static_cast<int>(std::floor(v * inv_)); }
  static uint64_t pack(int x, int y, int z) {
    return (static_cast<uint64_t>(static_cast<uint32_t>(x + (1 << 20)) & 0x1FFFFF) << 42) |
           (static_cast<uint64_t>(static_cast<uint32_t>(y + (1 << 20)) & 0x1FFFFF) << 21) |
           (static_cast<uint64_t>(static_cast<uint32_t>(z + (1 << 20)) & 0x1FFFFF));
  }
  uint64_t key(const Eigen::Vector3f& p) const { return pack(coord(p.x()), coord(p.y()), coord(p.z())); }

  const std::vector<Eigen::Vector3f>& pts_;
  float inv_;
  std::vector<int> order_;
  std::unordered_map<uint64_t, std::pair<int, int>> ranges_;
};

}  // namespace cell::perception

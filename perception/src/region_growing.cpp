#include "perception/region_growing.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "common/geometry.h"
#include "neighbours.h"

namespace cell::perception {

std::vector<std::vector<int>> growRegions(const Cloud& cloud, const RegionConfig& cfg, double radius_m) {
  if (cloud.size() == 0 || cloud.normals.size() != cloud.size()) return {};
  return growRegionsFrom(cloud, radiusNeighbours(cloud.xyz, static_cast<float>(radius_m)), cfg, radius_m);
}

std::vector<std::vector<int>> growRegionsFrom(const Cloud& cloud, const NeighbourLists& nb, const RegionConfig& cfg,
                                              double radius_m) {
  constexpr int kSmall = -2;  // in a region too small to keep
  const std::size_t n = cloud.size();
  std::vector<std::vector<int>> regions;
  if (n == 0 || cloud.normals.size() != n || nb.size() != n) return regions;
  const float r2 = static_cast<float>(radius_m * radius_m);
  const float cos_thr = static_cast<float>(std::cos(deg2rad(cfg.angle_deg)));
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  // Seeds by increasing curvature (stable: ties keep index order, so results are deterministic).
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return cloud.curvature[a] < cloud.curvature[b]; });
  std::vector<int> label(n, -1);
  std::vector<int> seeds;
  std::vector<int> region;
  int next_label = 0;
  // One pass over the unlabelled points with the given seed threshold; a region below
  // min_size gives its points back for the next pass.
  // `to_region`: a neighbour's normal is compared with the region's mean normal instead of
  // the seed's (on a rough face the normals of two neighbours differ by more than the face
  // turns).
  auto pass = [&](double seed_curvature, bool to_region) {
    for (int start : order) {
      if (label[start] != -1 || std::isnan(cloud.normals[start].x())) continue;
      region.clear();
      seeds.clear();
      label[start] = next_label;
      region.push_back(start);
      seeds.push_back(start);
      Eigen::Vector3f sum = cloud.normals[start];
      for (std::size_t s = 0; s < seeds.size(); ++s) {
        const int cur = seeds[s];
        // (a sum that cancels out, normals every way, leaves the seed's own)
        const Eigen::Vector3f ref = to_region && sum.squaredNorm() > 1e-6f ? Eigen::Vector3f(sum.normalized()) : cloud.normals[cur];
        for (const Neighbour& nn : nb[static_cast<std::size_t>(cur)]) {
          if (nn.d2 > r2) continue;
          const int j = nn.j;
          if (label[j] != -1 || std::isnan(cloud.normals[j].x())) continue;
          if (ref.dot(cloud.normals[j]) < cos_thr) continue;  // normals are oriented
          label[j] = next_label;
          region.push_back(j);
          sum += cloud.normals[j];
          if (cloud.curvature[j] < seed_curvature) seeds.push_back(j);
        }
      }
      ++next_label;
      if (static_cast<int>(region.size()) < cfg.min_size) {
        for (int k : region) label[static_cast<std::size_t>(k)] = kSmall;
      } else if (static_cast<int>(region.size()) <= cfg.max_size) {
        regions.push_back(region);
      }  // a region too large (a floor) keeps its points: it is no object, nor are its parts
    }
  };
  pass(cfg.curvature, false);
  if (cfg.retry_curvature > cfg.curvature) {
    // A rough surface (a glossy lid's glints, a metal face) has no point below the seed
    // threshold and falls apart into pieces too small to keep: what is left is grown again
    // with a higher one, each point held against the region's mean normal. The regions
    // already found keep their points.
    for (int& l : label)
      if (l == kSmall) l = -1;
    pass(cfg.retry_curvature, true);
  }
  std::stable_sort(regions.begin(), regions.end(),
                   [](const auto& a, const auto& b) { return a.size() > b.size(); });
  return regions;
}

}  // namespace cell::perception

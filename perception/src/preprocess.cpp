#include "perception/preprocess.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

#include "parallel.h"
#include "spatial_grid.h"

namespace cell::perception {

Cloud cropToBin(const OrganizedCloud& in, const BinGeometry& bin, const CropConfig& cfg,
                std::vector<int>* kept_index) {
  const Eigen::Isometry3f T_bin_B = bin.T_B_bin.pose().inverse().cast<float>();
  const float hx = static_cast<float>(bin.inner_size_m[0] / 2 - cfg.wall_margin_m);
  const float hy = static_cast<float>(bin.inner_size_m[1] / 2 - cfg.wall_margin_m);
  const float zmin = static_cast<float>(cfg.floor_margin_m);
  const float zmax = static_cast<float>(2.0 * bin.wall_height_m);
  Cloud out;
  out.xyz.reserve(in.xyz.size() / 2);
  if (kept_index) kept_index->clear();
  for (std::size_t i = 0; i < in.xyz.size(); ++i) {
    const Eigen::Vector3f& p = in.xyz[i];
    if (std::isnan(p.x())) continue;
    const Eigen::Vector3f q = T_bin_B * p;
    if (std::abs(q.x()) < hx && std::abs(q.y()) < hy && q.z() > zmin && q.z() < zmax) {
      out.xyz.push_back(p);
      if (kept_index) kept_index->push_back(static_cast<int>(i));
    }
  }
  return out;
}

Cloud validPoints(const OrganizedCloud& in, std::vector<int>* kept_index) {
  Cloud out;
  if (kept_index) kept_index->clear();
  for (std::size_t i = 0; i < in.xyz.size(); ++i) {
    const Eigen::Vector3f& p = in.xyz[i];
    if (std::isnan(p.x()) || std::isnan(p.y()) || std::isnan(p.z())) continue;
    out.xyz.push_back(p);
    if (kept_index) kept_index->push_back(static_cast<int>(i));
  }
  return out;
}

Cloud voxelDownsample(const Cloud& in, double voxel_m) {
  // Open-addressing hash of voxel keys accumulating sums: one pass, no sort.
  const float inv = static_cast<float>(1.0 / voxel_m);
  std::size_t cap = 1024;
  while (cap < in.size()) cap <<= 1;
  struct Slot {
    uint64_t key = ~0ull;
    Eigen::Vector3d sum{0, 0, 0};
    int n = 0;
  };
  std::vector<Slot> table(cap);
  std::size_t used = 0;
  auto pack = [&](const Eigen::Vector3f& p) {
    const auto c = [&](float v) {
      return static_cast<uint64_t>(static_cast<int64_t>(std::floor(v * inv)) + (1 << 20)) & 0x1FFFFF;
    };
    return (c(p.x()) << 42) | (c(p.y()) << 21) | c(p.z());
  };
  for (const auto& p : in.xyz) {
    const uint64_t k = pack(p);
    std::size_t h = (k * 0x9E3779B97F4A7C15ull) >> 20;
    while (true) {
      Slot& s = table[h & (cap - 1)];
      if (s.key == k) {
        s.sum += p.cast<double>();
        ++s.n;
        break;
      }
      if (s.n == 0) {
        s.key = k;
        s.sum = p.cast<double>();
        s.n = 1;
        ++used;
        break;
      }
      ++h;
    }
  }
  Cloud out;
  out.xyz.reserve(used);
  // Emit in key order of first appearance is not needed; table order is deterministic.
  for (const Slot& s : table)
    if (s.n > 0) out.xyz.push_back((s.sum / s.n).cast<float>());
  return out;
}

Cloud removeStatisticalOutliers(const Cloud& in, const OutlierConfig& cfg, double search_radius_m) {
  if (in.size() < 3) return in;
  const SpatialGrid grid(in.xyz, static_cast<float>(search_radius_m));
  std::vector<float> mean_d(in.size(), std::numeric_limits<float>::infinity());
  parallelFor(in.size(), [&](std::size_t b, std::size_t e) {
    std::vector<std::pair<float, int>> nn;
    for (std::size_t i = b; i < e; ++i) {
      grid.knn(in.xyz[i], cfg.k, static_cast<int>(i), nn);
      if (nn.size() < static_cast<std::size_t>(cfg.k)) continue;  // isolated: an outlier
      float s = 0;
      for (const auto& [d2, j] : nn) s += std::sqrt(d2);
      mean_d[i] = s / static_cast<float>(nn.size());
    }
  });
  double sum = 0, sum2 = 0;
  std::size_t counted = 0;
  for (float m : mean_d) {
    if (std::isinf(m)) continue;
    sum += m;
    sum2 += static_cast<double>(m) * m;
    ++counted;
  }
  Cloud out;
  if (counted == 0) return out;
  const double mu = sum / static_cast<double>(counted);
  const double sigma = std::sqrt(std::max(0.0, sum2 / static_cast<double>(counted) - mu * mu));
  const float limit = static_cast<float>(mu + cfg.std_mul * sigma);
  out.xyz.reserve(in.size());
  for (std::size_t i = 0; i < in.size(); ++i)
    if (mean_d[i] <= limit) out.xyz.push_back(in.xyz[i]);
  return out;
}

void estimateNormals(Cloud& cloud, double radius_m, const Eigen::Vector3f& viewpoint) {
  const float r = static_cast<float>(radius_m);
  const SpatialGrid grid(cloud.xyz, r);
  cloud.normals.assign(cloud.size(), Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN()));
  cloud.curvature.assign(cloud.size(), 1.0f);
  parallelFor(cloud.size(), [&](std::size_t b, std::size_t e) {
    std::vector<int> nb;
    for (std::size_t i = b; i < e; ++i) {
      grid.radius(cloud.xyz[i], r, nb);
      if (nb.size() < 3) continue;
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (int j : nb) mean += cloud.xyz[j].cast<double>();
      mean /= static_cast<double>(nb.size());
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (int j : nb) {
        const Eigen::Vector3d d = cloud.xyz[j].cast<double>() - mean;
        cov.noalias() += d * d.transpose();
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
      es.computeDirect(cov);
      Eigen::Vector3f n = es.eigenvectors().col(0).cast<float>();
      if (n.dot(viewpoint - cloud.xyz[i]) < 0) n = -n;
      const double tr = es.eigenvalues().sum();
      cloud.normals[i] = n;
      cloud.curvature[i] = tr > 0 ? static_cast<float>(es.eigenvalues()(0) / tr) : 0.0f;
    }
  });
}

}  // namespace cell::perception

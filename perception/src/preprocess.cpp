#include "perception/preprocess.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

#include "parallel.h"
#include "neighbours.h"

namespace cell::perception {

namespace {

// The bin interior less the wall and floor margins, in the bin frame.
struct CropBox {
  CropBox(const BinGeometry& bin, const CropConfig& cfg)
      : T_bin_B(bin.T_B_bin.pose().inverse().cast<float>()),
        hx(static_cast<float>(bin.inner_size_m[0] / 2 - cfg.wall_margin_m)),
        hy(static_cast<float>(bin.inner_size_m[1] / 2 - cfg.wall_margin_m)),
        zmin(static_cast<float>(cfg.floor_margin_m)),
        zmax(static_cast<float>(2.0 * bin.wall_height_m)) {}
  bool inside(const Eigen::Vector3f& p) const {
    if (std::isnan(p.x())) return false;
    const Eigen::Vector3f q = T_bin_B * p;
    return std::abs(q.x()) < hx && std::abs(q.y()) < hy && q.z() > zmin && q.z() < zmax;
  }
  Eigen::Isometry3f T_bin_B;
  float hx, hy, zmin, zmax;
};

bool valid(const Eigen::Vector3f& p) { return !std::isnan(p.x()) && !std::isnan(p.y()) && !std::isnan(p.z()); }

// Open-addressing hash of voxel keys accumulating sums: no sort. It starts small (a scan has
// far fewer voxels than points) and doubles at half load.
class VoxelTable {
 public:
  VoxelTable(float inv, std::size_t expected) : inv_(inv) {
    std::size_t cap = 1024;
    while (cap < expected) cap <<= 1;
    table_.resize(cap);
  }
  void add(const Eigen::Vector3f& p) { add(key(p), p.cast<double>(), 1); }
  void merge(const VoxelTable& o) {
    for (const Slot& s : o.table_)
      if (s.n > 0) add(s.key, s.sum, s.n);
  }
  void emit(Cloud& out) const {
    out.xyz.reserve(used_);
    for (const Slot& s : table_)
      if (s.n > 0) out.xyz.push_back((s.sum / s.n).cast<float>());
  }

 private:
  struct Slot {
    uint64_t key = ~0ull;
    Eigen::Vector3d sum{0, 0, 0};
    int n = 0;
  };
  uint64_t key(const Eigen::Vector3f& p) const {
    const auto c = [&](float v) {
      return static_cast<uint64_t>(static_cast<int64_t>(std::floor(v * inv_)) + (1 << 20)) & 0x1FFFFF;
    };
    return (c(p.x()) << 42) | (c(p.y()) << 21) | c(p.z());
  }
  static Slot& find(std::vector<Slot>& t, uint64_t k) {
    const std::size_t mask = t.size() - 1;
    for (std::size_t h = (k * 0x9E3779B97F4A7C15ull) >> 20;; ++h) {
      Slot& s = t[h & mask];
      if (s.key == k || s.n == 0) return s;
    }
  }
  void add(uint64_t k, const Eigen::Vector3d& sum, int n) {
    Slot& s = find(table_, k);
    if (s.n > 0) {
      s.sum += sum;
      s.n += n;
      return;
    }
    s.key = k;
    s.sum = sum;
    s.n = n;
    if (++used_ * 2 > table_.size()) {
      std::vector<Slot> bigger(table_.size() * 2);
      for (const Slot& o : table_)
        if (o.n > 0) find(bigger, o.key) = o;
      table_.swap(bigger);
    }
  }

  float inv_;
  std::vector<Slot> table_;
  std::size_t used_ = 0;
};

// Voxel centroids of the accepted points. Two halves are accumulated in parallel and merged;
// the split is fixed (not the machine's core count), so the output order is the same everywhere.
template <class Accept>
Cloud voxelize(const std::vector<Eigen::Vector3f>& pts, double voxel_m, Accept accept) {
  const std::size_t tasks = pts.size() < 65536 ? 1 : 2;
  const auto inv = static_cast<float>(1.0 / voxel_m);
  std::vector<VoxelTable> tables(tasks, VoxelTable(inv, pts.size() / 16 / tasks));
  const std::size_t per = (pts.size() + tasks - 1) / tasks;
  runTasks(tasks, [&](std::size_t t) {
    const std::size_t e = std::min(pts.size(), (t + 1) * per);
    for (std::size_t i = t * per; i < e; ++i)
      if (accept(pts[i])) tables[t].add(pts[i]);
  });
  for (std::size_t t = 1; t < tasks; ++t) tables[0].merge(tables[t]);
  Cloud out;
  tables[0].emit(out);
  return out;
}

}  // namespace

Cloud cropToBin(const OrganizedCloud& in, const BinGeometry& bin, const CropConfig& cfg,
                std::vector<int>* kept_index) {
  const CropBox box(bin, cfg);
  Cloud out;
  out.xyz.reserve(in.xyz.size() / 2);
  if (kept_index) kept_index->clear();
  for (std::size_t i = 0; i < in.xyz.size(); ++i) {
    if (!box.inside(in.xyz[i])) continue;
    out.xyz.push_back(in.xyz[i]);
    if (kept_index) kept_index->push_back(static_cast<int>(i));
  }
  return out;
}

Cloud validPoints(const OrganizedCloud& in, std::vector<int>* kept_index) {
  Cloud out;
  if (kept_index) kept_index->clear();
  for (std::size_t i = 0; i < in.xyz.size(); ++i) {
    if (!valid(in.xyz[i])) continue;
    out.xyz.push_back(in.xyz[i]);
    if (kept_index) kept_index->push_back(static_cast<int>(i));
  }
  return out;
}

Cloud voxelDownsample(const Cloud& in, double voxel_m) {
  return voxelize(in.xyz, voxel_m, [](const Eigen::Vector3f&) { return true; });
}

Cloud cropAndVoxelize(const OrganizedCloud& in, const BinGeometry* bin, const CropConfig& cfg, double voxel_m) {
  if (!bin) return voxelize(in.xyz, voxel_m, valid);
  const CropBox box(*bin, cfg);
  return voxelize(in.xyz, voxel_m, [&box](const Eigen::Vector3f& p) { return box.inside(p); });
}

Cloud removeStatisticalOutliers(const Cloud& in, const OutlierConfig& cfg, double search_radius_m) {
  if (in.size() < 3) return in;
  const std::vector<char> keep = inlierMask(radiusNeighbours(in.xyz, static_cast<float>(search_radius_m)), cfg);
  Cloud out;
  out.xyz.reserve(in.size());
  for (std::size_t i = 0; i < in.size(); ++i)
    if (keep[i]) out.xyz.push_back(in.xyz[i]);
  return out;
}

void normalsFromNeighbours(Cloud& cloud, const NeighbourLists& nb, double radius_m, const Eigen::Vector3f& viewpoint,
                           const std::vector<char>* keep) {
  const auto r2 = static_cast<float>(radius_m * radius_m);
  cloud.normals.assign(cloud.size(), Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN()));
  cloud.curvature.assign(cloud.size(), 1.0f);
  parallelFor(cloud.size(), [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
      if (keep && !(*keep)[i]) continue;
      // Centred on the point itself for numerical safety, then shifted to the mean.
      const Eigen::Vector3f& c = cloud.xyz[i];
      Eigen::Vector3d s = Eigen::Vector3d::Zero();
      Eigen::Matrix3d ss = Eigen::Matrix3d::Zero();
      std::size_t m = 1;  // the point itself
      for (const Neighbour& nn : nb[i]) {
        if (nn.d2 > r2 || (keep && !(*keep)[static_cast<std::size_t>(nn.j)])) continue;
        ++m;
        const Eigen::Vector3d d = (cloud.xyz[static_cast<std::size_t>(nn.j)] - c).cast<double>();
        s += d;
        ss.noalias() += d * d.transpose();
      }
      if (m < 3) continue;
      const double inv = 1.0 / static_cast<double>(m);
      const Eigen::Matrix3d cov = ss - s * s.transpose() * inv;
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
      es.computeDirect(cov);
      Eigen::Vector3f n = es.eigenvectors().col(0).cast<float>();
      if (n.dot(viewpoint - c) < 0) n = -n;
      const double tr = es.eigenvalues().sum();
      cloud.normals[i] = n;
      cloud.curvature[i] = tr > 0 ? static_cast<float>(es.eigenvalues()(0) / tr) : 0.0f;
    }
  });
}

void estimateNormals(Cloud& cloud, double radius_m, const Eigen::Vector3f& viewpoint) {
  normalsFromNeighbours(cloud, radiusNeighbours(cloud.xyz, static_cast<float>(radius_m)), radius_m, viewpoint);
}

}  // namespace cell::perception

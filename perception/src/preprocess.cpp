#include "perception/preprocess.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <functional>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <type_traits>
#include <vector>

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

// NaN is "no point"; an infinite coordinate is no point either.
bool valid(const Eigen::Vector3f& p) { return p.allFinite(); }

// Open-addressing hash of voxel keys accumulating sums: no sort. It starts small (a scan has
// far fewer voxels than points) and doubles at half load. With Moments, each voxel also keeps
// the second moments of its points (for the noise measure of VoxelStats).
template <bool Moments>
class VoxelTable {
 public:
  VoxelTable(float inv, std::size_t expected) : inv_(inv) {
    std::size_t cap = 1024;
    while (cap < expected) cap <<= 1;
    table_.resize(cap);
  }
  void add(const Eigen::Vector3f& p) {
    Slot one;
    one.sum = p.template cast<double>();
    one.n = 1;
    if constexpr (Moments) one.sq = {one.sum.x() * one.sum.x(), one.sum.x() * one.sum.y(), one.sum.x() * one.sum.z(),
                                     one.sum.y() * one.sum.y(), one.sum.y() * one.sum.z(), one.sum.z() * one.sum.z()};
    add(key(p), one);
  }
  void merge(const VoxelTable& o) {
    for (const Slot& s : o.table_)
      if (s.n > 0) add(s.key, s);
  }
  void emit(Cloud& out) const {
    out.xyz.reserve(used_);
    for (const Slot& s : table_)
      if (s.n > 0) out.xyz.push_back((s.sum / s.n).template cast<float>());
  }
  std::size_t voxels() const { return used_; }
  /// sqrt(smallest eigenvalue) of the points' covariance in up to `max_voxels` voxels (evenly
  /// spread over the table) that hold at least `min_points`: the spread off the local plane.
  std::vector<double> planeResiduals(int min_points, std::size_t max_voxels) const {
    std::vector<double> out;
    if constexpr (Moments) {
      std::size_t eligible = 0;
      for (const Slot& s : table_) eligible += s.n >= min_points ? 1 : 0;
      const std::size_t step = std::max<std::size_t>(1, eligible / std::max<std::size_t>(1, max_voxels));
      std::size_t k = 0;
      for (const Slot& s : table_) {
        if (s.n < min_points || (k++ % step) != 0) continue;
        const Eigen::Vector3d m = s.sum / s.n;
        Eigen::Matrix3d c;
        c << s.sq[0], s.sq[1], s.sq[2], s.sq[1], s.sq[3], s.sq[4], s.sq[2], s.sq[4], s.sq[5];
        c = c / s.n - m * m.transpose();
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
        es.computeDirect(c, Eigen::EigenvaluesOnly);
        out.push_back(std::sqrt(std::max(0.0, es.eigenvalues()(0))));
      }
    }
    return out;
  }

 private:
  struct Empty {};
  struct Slot {
    uint64_t key = ~0ull;
    Eigen::Vector3d sum{0, 0, 0};
    int n = 0;
    std::conditional_t<Moments, std::array<double, 6>, Empty> sq{};
  };
  uint64_t key(const Eigen::Vector3f& p) const {
    // Clamped before the cast: a coordinate beyond +-2^20 voxels (kilometres) lands in the
    // outermost voxel instead of overflowing the integer.
    const auto c = [&](float v) {
      const float f = std::clamp(std::floor(v * inv_), -1048576.0f, 1048575.0f);
      return static_cast<uint64_t>(static_cast<int64_t>(f) + (1 << 20)) & 0x1FFFFF;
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
  void add(uint64_t k, const Slot& o) {
    Slot& s = find(table_, k);
    if (s.n > 0) {
      s.sum += o.sum;
      s.n += o.n;
      if constexpr (Moments)
        for (std::size_t q = 0; q < 6; ++q) s.sq[q] += o.sq[q];
      return;
    }
    s = o;
    s.key = k;
    if (++used_ * 2 > table_.size()) {
      std::vector<Slot> bigger(table_.size() * 2);
      for (const Slot& e : table_)
        if (e.n > 0) find(bigger, e.key) = e;
      table_.swap(bigger);
    }
  }

  float inv_;
  std::vector<Slot> table_;
  std::size_t used_ = 0;
};

// Voxel centroids of the accepted points. Two halves are accumulated in parallel and merged;
// the split is fixed (not the machine's core count), so the output order is the same everywhere.
template <bool Moments, class Accept>
Cloud voxelizeWith(const std::vector<Eigen::Vector3f>& pts, double voxel_m, Accept accept, VoxelStats* stats) {
  const std::size_t tasks = pts.size() < 65536 ? 1 : 2;
  const auto inv = static_cast<float>(1.0 / voxel_m);
  std::vector<VoxelTable<Moments>> tables(tasks, VoxelTable<Moments>(inv, pts.size() / 16 / tasks));
  std::vector<std::size_t> accepted(tasks, 0);
  const std::size_t per = (pts.size() + tasks - 1) / tasks;
  runTasks(tasks, [&](std::size_t t) {
    const std::size_t e = std::min(pts.size(), (t + 1) * per);
    for (std::size_t i = t * per; i < e; ++i) {
      if (!accept(pts[i])) continue;
      tables[t].add(pts[i]);
      ++accepted[t];
    }
  });
  for (std::size_t t = 1; t < tasks; ++t) tables[0].merge(tables[t]);
  Cloud out;
  tables[0].emit(out);
  if (stats) {
    stats->voxel_m = voxel_m;
    stats->points = 0;
    for (std::size_t a : accepted) stats->points += a;
    stats->voxels = tables[0].voxels();
    std::vector<double> r = tables[0].planeResiduals(8, 4000);
    stats->residual_voxels = r.size();
    stats->median_residual_m = 0;
    if (!r.empty()) {
      std::nth_element(r.begin(), r.begin() + static_cast<long>(r.size() / 2), r.end());
      stats->median_residual_m = r[r.size() / 2];
    }
  }
  return out;
}

template <class Accept>
Cloud voxelize(const std::vector<Eigen::Vector3f>& pts, double voxel_m, Accept accept, VoxelStats* stats = nullptr) {
  if (stats && stats->want_residuals) return voxelizeWith<true>(pts, voxel_m, accept, stats);
  return voxelizeWith<false>(pts, voxel_m, accept, stats);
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
  return voxelize(in.xyz, voxel_m, valid);
}

Cloud cropAndVoxelize(const OrganizedCloud& in, const BinGeometry* bin, const CropConfig& cfg, double voxel_m,
                      VoxelStats* stats) {
  if (!bin) return voxelize(in.xyz, voxel_m, valid, stats);
  const CropBox box(*bin, cfg);
  return voxelize(in.xyz, voxel_m, [&box](const Eigen::Vector3f& p) { return box.inside(p); }, stats);
}

namespace {
// The median |second difference| of neighbour triples of an organized cloud, taken along its
// rows (`along_rows`) or down its columns, over about 64 lines; 0 when too few triples.
double medianSecondDifference(const OrganizedCloud& in, const std::function<bool(const Eigen::Vector3f&)>& ok, bool along_rows) {
  const int kLinesWanted = 64;
  const int lines = along_rows ? in.rows : in.cols, len = along_rows ? in.cols : in.rows;
  const int stride = std::max(1, lines / kLinesWanted);
  const auto at = [&](int line, int i) -> const Eigen::Vector3f& {
    const int r = along_rows ? line : i, c = along_rows ? i : line;
    return in.xyz[static_cast<std::size_t>(r) * static_cast<std::size_t>(in.cols) + static_cast<std::size_t>(c)];
  };
  std::vector<double> d;
  d.reserve(static_cast<std::size_t>(kLinesWanted + 1) * static_cast<std::size_t>(len));
  for (int l = stride / 2; l < lines; l += stride) {
    for (int i = 1; i + 1 < len; ++i) {
      const Eigen::Vector3f &a = at(l, i - 1), &b = at(l, i), &e = at(l, i + 1);
      if (!ok(a) || !ok(b) || !ok(e)) continue;
      const float g0 = (b - a).norm(), g1 = (e - b).norm();
      if (g0 <= 0 || g1 <= 0 || std::max(g0, g1) > 8.0f * std::min(g0, g1)) continue;
      d.push_back(static_cast<double>((a - 2.0f * b + e).norm()));
    }
  }
  if (d.size() < 1000) return 0.0;
  std::nth_element(d.begin(), d.begin() + static_cast<long>(d.size() / 2), d.end());
  return d[d.size() / 2];
}
}  // namespace

double organizedNoise(const OrganizedCloud& in, const BinGeometry* bin, const CropConfig& crop) {
  if (in.rows < 3 || in.cols < 3) return 0.0;
  std::optional<CropBox> box;
  if (bin) box.emplace(*bin, crop);
  const auto ok = [&](const Eigen::Vector3f& p) { return box ? box->inside(p) : valid(p); };
  // Second differences of neighbours: on a smooth surface, sampled about evenly,
  // p[i-1] - 2 p[i] + p[i+1] is the noise (times sqrt 6) plus a curvature term far below it.
  // Triples with very uneven gaps (a depth step) are left out (a tighter test would drop the
  // noisiest triples too and measure too little); the median ignores the rest. Along a row
  // (one profile) that is the sensor's range noise; down a column (one pixel over successive
  // profiles) it also holds what moves a profile against the next (the pose at its stamp off
  // by the timing's jitter): the larger of the two is the cloud's noise.
  const double rows = medianSecondDifference(in, ok, true), cols = medianSecondDifference(in, ok, false);
  // |N(0, 6 sigma^2)| has its median at 0.6745 sqrt(6) sigma.
  return std::max(rows, cols) / (0.6745 * std::sqrt(6.0));
}

Scale measureScale(const VoxelStats& st) {
  Scale m;
  if (st.voxels > 0 && st.points > 0)
    m.spacing_m = st.voxel_m / std::sqrt(static_cast<double>(st.points) / static_cast<double>(st.voxels));
  m.noise_m = st.residual_voxels >= 20 ? st.median_residual_m : 0.0;
  return m;
}

namespace {
// The measured noise as far as the scales may follow it: beyond what max_voxel_m allows, the
// scales stop growing (a garbage cloud does not make a metre-wide inlier band).
double usableNoise(const Scale& measured, const ScaleRule& r) {
  return std::min(measured.noise_m, r.max_voxel_m / r.voxel_per_noise);
}
}  // namespace

double autoVoxel(const Scale& measured, const PerceptionConfig& cfg) {
  const ScaleRule& r = cfg.scale_rule;
  // The configured scales are the finest used; a sparser or noisier cloud enlarges them.
  const double v = std::max({cfg.voxel_m, r.voxel_per_spacing * measured.spacing_m, r.voxel_per_noise * usableNoise(measured, r)});
  return std::min(v, std::max(cfg.voxel_m, r.max_voxel_m));
}

Scale scalesAt(const Scale& measured, double voxel_m, const PerceptionConfig& cfg) {
  Scale s = measured;
  s.automatic = cfg.scale == "auto";
  s.voxel_m = voxel_m;
  s.normal_radius_m = cfg.normal_radius_m;
  s.inlier_m = cfg.estimator.inlier_m;
  s.region_min_size = cfg.region().min_size;
  if (s.automatic) {
    const ScaleRule& r = cfg.scale_rule;
    const double grow = voxel_m / cfg.voxel_m;
    const double noise = usableNoise(measured, r);
    s.normal_radius_m = std::max(cfg.normal_radius_m * grow, r.normal_radius_per_noise * noise);
    s.inlier_m = std::max(cfg.estimator.inlier_m, r.inlier_per_noise * noise);
    // The same area in fewer, larger voxels.
    s.region_min_size = std::max(10, static_cast<int>(std::lround(cfg.region().min_size / (grow * grow))));
  }
  s.region_radius_m = 1.8 * s.voxel_m;
  return s;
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

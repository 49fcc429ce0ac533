#include <catch2/catch.hpp>
#include <cmath>
#include <limits>

#include "common/rng.h"
#include "perception/cylinder.h"
#include "perception/patch.h"
#include "perception/pipeline.h"
#include "perception/preprocess.h"
#include "perception/region_growing.h"
#include "perception/scan_assembler.h"
#include "neighbours.h"  // private to perception
#include "parallel.h"    // private to perception
#include "raw_rims.h"   // private to perception

using namespace cell;
using namespace cell::perception;

namespace {
// Points on a grid of a plane through o spanned by u, v (spacing s, n x n).
void addPlane(Cloud& c, const Eigen::Vector3d& o, const Eigen::Vector3d& u, const Eigen::Vector3d& v, double s, int n) {
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) c.xyz.push_back((o + u * (i * s) + v * (j * s)).cast<float>());
}

// The visible upper part of a cylinder (axis a through c, radius r) sampled randomly.
Cloud cylinderPatch(Rng& rng, const Eigen::Vector3d& c, const Eigen::Vector3d& a, double r, double len, int n,
                    double noise, double outliers) {
  const Eigen::Vector3d up = (Eigen::Vector3d::UnitZ() - a.z() * a).normalized();
  const Eigen::Vector3d side = a.cross(up);
  Cloud p;
  const int n_out = static_cast<int>(outliers * n);
  for (int i = 0; i < n - n_out; ++i) {
    const double t = rng.uniform(-len / 2, len / 2);
    const double phi = rng.uniform(-1.2, 1.2);
    p.xyz.push_back((c + t * a + (r + rng.normal(0, noise)) * (std::cos(phi) * up + std::sin(phi) * side)).cast<float>());
  }
  for (int i = 0; i < n_out; ++i) {
    p.xyz.push_back((c + Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.2, 1.5)) * (len / 2 + r)).cast<float>());
  }
  estimateNormals(p, std::max(0.003, r / 4), (c + Eigen::Vector3d(0, 0, 1)).cast<float>());
  for (auto& nn : p.normals)
    if (std::isnan(nn.x())) nn = Eigen::Vector3f::UnitZ();
  return p;
}

// Points as an organized cloud of one row (an unorganized scan).
OrganizedCloud oneRow(std::vector<Eigen::Vector3f> pts) {
  OrganizedCloud c;
  c.resize(1, static_cast<int>(pts.size()));
  c.xyz = std::move(pts);
  return c;
}

// The whole pipeline on a cloud seen from 1 m above the origin (no bin: no crop).
PerceptionOutput perceiveFromAbove(const OrganizedCloud& oc, const PerceptionConfig& cfg) {
  PerceptionInput in;
  in.cloud = &oc;
  in.viewpoint = Eigen::Vector3f(0, 0, 1);
  return perceive(in, cfg);
}
}  // namespace

TEST_CASE("A partial re-scan's rows replace those of its span and nothing else, in order, over generated clouds") {
  Rng rng(77);
  const Eigen::Vector3d dir(0, 1, 0);
  for (int trial = 0; trial < 200; ++trial) {
    // A base cloud with rows at increasing y (a sweep), some rows empty; a fresh one inside a span.
    auto cloudAt = [&](const std::vector<double>& ys, int cols, int tag) {
      OrganizedCloud c;
      c.resize(static_cast<int>(ys.size()), cols);
      for (std::size_t r = 0; r < ys.size(); ++r)
        for (int k = 0; k < cols; ++k) {
          if (rng.uniform(0, 1) < 0.2) continue;  // dropouts
          const std::size_t i = r * static_cast<std::size_t>(cols) + static_cast<std::size_t>(k);
          c.xyz[i] = Eigen::Vector3f(static_cast<float>(0.01 * k), static_cast<float>(ys[r] + rng.uniform(-1e-4, 1e-4)), 0.1f);
          c.intensity[i] = static_cast<uint16_t>(tag);
        }
      return c;
    };
    std::vector<double> base_y, fresh_y;
    for (double y = -0.23; y <= 0.23; y += rng.uniform(0.0005, 0.004)) base_y.push_back(y);
    const double a = rng.uniform(-0.25, 0.2), b = a + rng.uniform(0.01, 0.3);
    for (double y = a; y <= b; y += rng.uniform(0.0005, 0.004)) fresh_y.push_back(y);
    const int cols = 4 + static_cast<int>(rng.uniform(0, 8));
    OrganizedCloud base = cloudAt(base_y, cols, 1);
    const OrganizedCloud fresh = cloudAt(fresh_y, cols, 2);
    int base_outside = 0, base_inside = 0;
    for (double y : base_y) (y >= a - 2e-4 && y <= b + 2e-4 ? base_inside : base_outside) += 1;
    const int replaced = replaceRows(base, fresh, dir, a, b);
    INFO("trial " << trial);
    // Every fresh row is in; inside the span only fresh rows; outside it the old ones; in order.
    int fresh_rows = 0, old_inside = 0;
    double last = -1e9;
    for (int r = 0; r < base.rows; ++r) {
      double sum = 0;
      int n = 0, tag = 0;
      for (int k = 0; k < base.cols; ++k) {
        const std::size_t i = static_cast<std::size_t>(r) * static_cast<std::size_t>(base.cols) + static_cast<std::size_t>(k);
        if (!base.valid(i)) continue;
        sum += base.xyz[i].y();
        ++n;
        tag = base.intensity[i];
      }
      REQUIRE(n > 0);  // empty rows are dropped
      const double y = sum / n;
      CHECK(y >= last);
      last = y;
      if (tag == 2) ++fresh_rows;
      else if (y >= a && y <= b) ++old_inside;
    }
    CHECK(old_inside == 0);
    CHECK(fresh_rows <= static_cast<int>(fresh_y.size()));
    CHECK(fresh_rows >= static_cast<int>(fresh_y.size()) - 1);  // a row may be all dropouts
    CHECK(replaced >= base_inside - 2);
    CHECK(replaced <= base_inside + 2);
    CHECK(base.rows - fresh_rows >= base_outside - 2 - static_cast<int>(base_y.size()) / 20);
  }
}

TEST_CASE("ScanAssembler maps L points through the interpolated flange pose and T_E_L") {
  const Pose T_E_L = poseFromXyzAbc({0, 0, 0.05}, {0, 0, 0});
  std::vector<StampedPose> poses{{0, poseFromXyzAbc({0.5, 0.0, 0.8}, {0, 0, 180})},
                                 {1'000'000'000, poseFromXyzAbc({0.5, 0.2, 0.8}, {0, 0, 180})}};
  const float xs[2] = {0.0f, 0.1f};
  const float zs[2] = {0.3f, std::numeric_limits<float>::quiet_NaN()};
  std::vector<ProfileView> profiles{{250'000'000, xs, zs, nullptr, 2}, {5'000'000'000, xs, zs, nullptr, 2}};
  OrganizedCloud out;
  const auto st = ScanAssembler(T_E_L, 1'000'000).assemble(profiles, poses, out);
  REQUIRE(out.rows == 2);
  REQUIRE(out.cols == 2);
  // At t = 0.25 s the flange is at y = 0.05; looking down, L z = -B z: z = 0.8 - 0.05 - 0.3.
  CHECK((out.xyz[0] - Eigen::Vector3f(0.5f, 0.05f, 0.45f)).norm() < 1e-6f);
  CHECK(std::isnan(out.xyz[1].x()));
  CHECK(st.profiles_without_pose == 1);  // the second profile is 4 s after the last pose
  CHECK(std::isnan(out.xyz[2].x()));
}

TEST_CASE("Crop keeps the bin interior and drops walls / floor and outside") {
  BinGeometry bin;  // inner 0.6 x 0.4 at (0.65, 0, 0)
  CropConfig cfg;
  OrganizedCloud oc;
  oc.resize(1, 5);
  oc.xyz[0] = {0.65f, 0.0f, 0.05f};    // inside
  oc.xyz[1] = {0.65f, 0.0f, 0.001f};   // floor
  oc.xyz[2] = {0.65f + 0.298f, 0.0f, 0.1f};  // on the wall face
  oc.xyz[3] = {1.2f, 0.0f, 0.05f};     // outside
  // oc.xyz[4] stays NaN
  std::vector<int> kept;
  const Cloud c = cropToBin(oc, bin, cfg, &kept);
  REQUIRE(c.size() == 1);
  CHECK(kept == std::vector<int>{0});
}

TEST_CASE("Voxel down-sampling gives one centroid per occupied voxel") {
  Cloud c;
  c.xyz = {{0.0001f, 0.0001f, 0.0001f}, {0.0009f, 0.0009f, 0.0009f}, {0.0105f, 0.0f, 0.0f}};
  const Cloud v = voxelDownsample(c, 0.001);
  REQUIRE(v.size() == 2);
  bool found = false;
  for (const auto& p : v.xyz) found |= (p - Eigen::Vector3f(0.0005f, 0.0005f, 0.0005f)).norm() < 1e-6f;
  CHECK(found);
}

TEST_CASE("Crop and voxel grid in one pass give the voxels of the two stages") {
  BinGeometry bin;  // inner 0.6 x 0.4 at (0.65, 0, 0)
  CropConfig cfg;
  OrganizedCloud oc;
  oc.resize(300, 300);  // more than one accumulation table's share
  Rng rng(7);
  for (auto& p : oc.xyz) {
    if (rng.uniform(0, 1) < 0.1) continue;  // NaN
    p = Eigen::Vector3d(rng.uniform(0.3, 1.0), rng.uniform(-0.25, 0.25), rng.uniform(-0.01, 0.3)).cast<float>();
  }
  auto sorted = [](Cloud c) {
    std::sort(c.xyz.begin(), c.xyz.end(), [](const Eigen::Vector3f& a, const Eigen::Vector3f& b) {
      return std::tie(a.x(), a.y(), a.z()) < std::tie(b.x(), b.y(), b.z());
    });
    return c;
  };
  const Cloud two = sorted(voxelDownsample(cropToBin(oc, bin, cfg), 0.01));
  const Cloud one = sorted(cropAndVoxelize(oc, &bin, cfg, 0.01));
  REQUIRE(one.size() == two.size());
  REQUIRE(one.size() > 1000);
  for (std::size_t i = 0; i < one.size(); ++i) CHECK((one.xyz[i] - two.xyz[i]).norm() < 1e-6f);
  const Cloud all = sorted(cropAndVoxelize(oc, nullptr, cfg, 0.01));  // no bin: every valid point
  CHECK(all.size() == sorted(voxelDownsample(validPoints(oc), 0.01)).size());
  CHECK(all.size() > one.size());
}

TEST_CASE("Neighbour lists equal a brute-force search - dense clumps and a far stray point") {
  Rng rng(11);
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < 2500; ++i) pts.push_back(Eigen::Vector3d(rng.uniform(0, 0.05), rng.uniform(0, 0.05), rng.uniform(0, 0.05)).cast<float>());
  for (int i = 0; i < 1500; ++i) pts.push_back(Eigen::Vector3d(rng.normal(0.02, 0.002), rng.normal(0.03, 0.002), rng.normal(0.01, 0.002)).cast<float>());
  pts.push_back({0.02f, 0.02f, 0.02f});
  pts.push_back({0.02f, 0.02f, 0.02f});  // a duplicate: each is the other's neighbour at 0
  const std::size_t plain = pts.size();
  for (const bool stray : {false, true}) {
    if (stray) pts.push_back({40.0f, -30.0f, 0.0f});  // columns must widen, not explode
    const float r = 0.006f;
    const NeighbourLists nb = radiusNeighbours(pts, r);
    REQUIRE(nb.size() == pts.size());
    std::size_t pairs = 0;
    float worst_d2 = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      std::vector<int> want, got;
      for (std::size_t j = 0; j < pts.size(); ++j)
        if (j != i && (pts[j] - pts[i]).squaredNorm() <= r * r) want.push_back(static_cast<int>(j));
      for (const Neighbour& n : nb[i]) {
        got.push_back(n.j);
        worst_d2 = std::max(worst_d2, std::abs(n.d2 - (pts[static_cast<std::size_t>(n.j)] - pts[i]).squaredNorm()));
      }
      std::sort(got.begin(), got.end());
      if (got != want) FAIL_CHECK("point " << i << ": " << got.size() << " neighbours, brute force " << want.size());
      pairs += want.size();
    }
    CHECK(worst_d2 < 1e-12f);
    CHECK(pairs > 20 * plain);  // the case is dense enough to mean something
    if (stray) CHECK(nb.count.back() == 0);
  }
  CHECK(radiusNeighbours({}, 0.01f).size() == 0);
}

TEST_CASE("Statistical outlier removal drops isolated points and keeps the surface") {
  Cloud c;
  addPlane(c, {0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 0.002, 30);
  const std::size_t surface = c.size();
  c.xyz.push_back({0.03f, 0.03f, 0.02f});
  c.xyz.push_back({0.01f, 0.05f, -0.015f});
  const Cloud f = removeStatisticalOutliers(c, OutlierConfig{}, 0.006);
  // A perfect grid's border points have a larger mean distance; every interior point stays.
  CHECK(f.size() >= 28u * 28u);
  CHECK(f.size() <= surface);
  for (const auto& p : f.xyz) CHECK(std::abs(p.z()) < 1e-6f);
}

TEST_CASE("Normals: a plane has its normal and zero curvature / a cylinder radial normals") {
  Cloud c;
  addPlane(c, {0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 0.002, 20);
  estimateNormals(c, 0.005, {0, 0, 1});
  for (std::size_t i = 0; i < c.size(); ++i) {
    CHECK(c.normals[i].z() == Approx(1.0f).margin(1e-5));
    CHECK(c.curvature[i] < 1e-6f);
  }
  Rng rng(1);
  const Cloud cyl = cylinderPatch(rng, {0, 0, 0}, {1, 0, 0}, 0.02, 0.08, 3000, 0.0, 0.0);
  double worst = 0;
  for (std::size_t i = 0; i < cyl.size(); ++i) {
    const Eigen::Vector3d p = cyl.xyz[i].cast<double>();
    const Eigen::Vector3d radial = Eigen::Vector3d(0, p.y(), p.z()).normalized();
    if (std::abs(p.x()) < 0.035) worst = std::max(worst, std::acos(std::min(1.0, radial.dot(cyl.normals[i].cast<double>()))));
  }
  CHECK(rad2deg(worst) < 8.0);
}

TEST_CASE("Region growing separates surfaces at a crease and honours size limits") {
  Cloud c;
  addPlane(c, {0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 0.002, 20);             // floor-like, normal +z
  addPlane(c, {0.05, 0, 0.002}, {0, 0, 1}, {0, 1, 0}, 0.002, 20);       // wall, normal -x
  estimateNormals(c, 0.003, Eigen::Vector3f(0.02f, 0.02f, 0.5f));
  RegionConfig cfg;
  cfg.angle_deg = 10;
  cfg.curvature = 0.05;
  cfg.min_size = 50;
  auto regions = growRegions(c, cfg, 0.0036);
  REQUIRE(regions.size() == 2);
  CHECK(regions[0].size() >= 300);
  CHECK(regions[1].size() >= 300);
  cfg.min_size = 1000;  // both planes are smaller than that
  CHECK(growRegions(c, cfg, 0.0036).empty());
}

TEST_CASE("Region growing: members above the curvature threshold join but do not grow") {
  // A strip of points: a high-curvature point in the middle is the only link between halves.
  Cloud c;
  for (int i = 0; i < 21; ++i) c.xyz.emplace_back(0.002f * static_cast<float>(i), 0.0f, 0.0f);
  c.normals.assign(c.size(), Eigen::Vector3f::UnitZ());
  c.curvature.assign(c.size(), 0.001f);
  c.curvature[10] = 0.5f;
  RegionConfig cfg;
  cfg.curvature = 0.05;
  cfg.min_size = 1;
  auto regions = growRegions(c, cfg, 0.0025);
  // The seed (lowest curvature, index 0) grows to index 10, which joins but cannot seed: the
  // right half becomes its own region.
  REQUIRE(regions.size() == 2);
  CHECK(regions[0].size() == 11);
  CHECK(regions[1].size() == 10);
  // With a permissive curvature threshold everything is one region.
  cfg.curvature = 1.0;
  CHECK(growRegions(c, cfg, 0.0025).size() == 1);
}

TEST_CASE("Region growing: a face too rough to seed is grown again with the retry threshold, the regions found first keep their points (seeded)") {
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    CAPTURE(seed);
    Rng rng(seed);
    // Two faces 10 mm apart: a smooth one (curvature far below the seed threshold) and a
    // rough one whose every point is above it and below the retry threshold.
    Cloud c;
    const int n_smooth = static_cast<int>(rng.uniform(10, 25)), n_rough = static_cast<int>(rng.uniform(10, 25));
    addPlane(c, {0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 0.002, n_smooth);
    const std::size_t first_rough = c.size();
    addPlane(c, {0.002 * n_smooth + 0.01, 0, 0}, {1, 0, 0}, {0, 1, 0}, 0.002, n_rough);
    c.normals.assign(c.size(), Eigen::Vector3f::UnitZ());
    c.curvature.resize(c.size());
    for (std::size_t i = 0; i < c.size(); ++i) {
      c.curvature[i] = static_cast<float>(i < first_rough ? rng.uniform(0.0, 0.01) : rng.uniform(0.06, 0.14));
      // The rough face's normals lean 9-14 deg off its own: two neighbours may
      // differ by more than the 20 deg threshold, none differs that much from the face's.
      if (i >= first_rough) {
        const double az = rng.uniform(0, 2 * kPi);
        c.normals[i] = (Eigen::AngleAxisd(deg2rad(rng.uniform(9, 14)), Eigen::Vector3d(std::cos(az), std::sin(az), 0)) *
                        Eigen::Vector3d::UnitZ()).cast<float>();
      }
    }
    RegionConfig cfg;
    cfg.angle_deg = 20;
    cfg.curvature = 0.05;
    cfg.min_size = 50;
    const auto once = growRegions(c, cfg, 0.0029);
    REQUIRE(once.size() == 1);  // the rough face falls apart into pieces below min_size
    CHECK(static_cast<int>(once[0].size()) == n_smooth * n_smooth);
    cfg.retry_curvature = 0.15;
    auto twice = growRegions(c, cfg, 0.0029);
    REQUIRE(twice.size() == 2);
    for (auto& r : twice) std::sort(r.begin(), r.end());
    auto smooth = once[0];
    std::sort(smooth.begin(), smooth.end());
    const auto& a = twice[0].front() < static_cast<int>(first_rough) ? twice[0] : twice[1];
    const auto& b = &a == &twice[0] ? twice[1] : twice[0];
    CHECK(a == smooth);
    CHECK(static_cast<int>(b.size()) == n_rough * n_rough);
    CHECK(b.front() == static_cast<int>(first_rough));
  }
}

TEST_CASE("Region growing: a region above max_size is dropped whole, not grown again in parts by the retry") {
  // A quarter of a wide cylinder (normals turning 90 deg): one region of 40 x 20 points.
  Cloud c;
  for (int i = 0; i < 40; ++i)
    for (int k = 0; k < 20; ++k) {
      const double a = 0.5 * kPi * i / 39;
      c.xyz.emplace_back(static_cast<float>(0.05 * std::cos(a)), static_cast<float>(0.002 * k), static_cast<float>(0.05 * std::sin(a)));
      c.normals.emplace_back(static_cast<float>(std::cos(a)), 0.0f, static_cast<float>(std::sin(a)));
    }
  c.curvature.assign(c.size(), 0.001f);
  RegionConfig cfg;
  cfg.angle_deg = 20;
  cfg.curvature = 0.05;
  cfg.min_size = 10;
  cfg.max_size = 2000;
  REQUIRE(growRegions(c, cfg, 0.0029).size() == 1);
  cfg.max_size = 500;
  CHECK(growRegions(c, cfg, 0.0029).empty());
  cfg.retry_curvature = 0.15;  // its parts within 20 deg of their mean normal would fit under max_size
  CHECK(growRegions(c, cfg, 0.0029).empty());
}

TEST_CASE("Patch PCA: planar versus curved") {
  Cloud plane;
  addPlane(plane, {0, 0, 0.03}, {1, 0, 0}, {0, 1, 0}, 0.002, 12);
  estimateNormals(plane, 0.005, {0, 0, 1});
  Rng rng(2);
  const Cloud cyl = cylinderPatch(rng, {0, 0, 0}, {1, 0, 0}, 0.012, 0.05, 1500, 0.0001, 0.0);
  const PatchPca pp = patchPca(plane);
  const PatchPca pc = patchPca(cyl);
  CHECK(isPlanar(pp, 0.004));
  CHECK_FALSE(isPlanar(pc, 0.004));
  CHECK(pp.normal.z() == Approx(1.0).margin(1e-6));
  CHECK(pp.length == Approx(0.022).margin(1e-6));
  // A long lying tube seen over +-1.2 rad: its length must not make it look flat (the plain
  // lambda_min / sum is 0.002 here).
  const Cloud tube = cylinderPatch(rng, {0, 0, 0}, {0.1, 1, 0.07}, 0.0157, 0.23, 6000, 0.0001, 0.0);
  const PatchPca pt = patchPca(tube);
  CHECK_FALSE(isPlanar(pt, 0.004));
  CHECK(pt.surface_variation > 0.02);
  // A narrow flat strip (a top face cut by a shadow) stays planar.
  Cloud strip;  // 100 x 6 mm, 0.05 mm noise
  for (int i = 0; i < 100; ++i)
    for (int j = 0; j < 7; ++j)
      strip.xyz.push_back(Eigen::Vector3d(0.001 * i, 0.001 * j, 0.03 + rng.normal(0, 0.00005)).cast<float>());
  estimateNormals(strip, 0.005, {0, 0, 1});
  CHECK(isPlanar(patchPca(strip), 0.004));
}

TEST_CASE("MSAC recovers radius and axis without prior size / with 30 % outliers") {
  EstimatorConfig cfg;
  int checked = 0;
  for (double r : {0.008, 0.012, 0.02, 0.035}) {
    for (int rep = 0; rep < 3; ++rep) {
      Rng rng(100 + rep);
      const double yaw = rng.uniform(-3, 3);
      const Eigen::Vector3d a(std::cos(yaw), std::sin(yaw), 0.1);
      const Eigen::Vector3d c(0.6, 0.05, 0.02);
      const double sigma = 0.0001;
      const Cloud patch = cylinderPatch(rng, c, a.normalized(), r, 0.06, 2000, sigma, 0.3);
      const auto fit = makeEstimator(cfg)->fit(patch);
      REQUIRE(fit);
      // Radius within 5 standard errors of sigma over ~1400 inliers, inflated 3x for a partial arc.
      CHECK(std::abs(fit->radius - r) < 5 * 3 * sigma / std::sqrt(1400.0) + 2e-5);
      CHECK(rad2deg(std::acos(std::min(1.0, std::abs(fit->axis.dot(a.normalized()))))) < 0.3);
      // The surface centroid is on top of the cylinder at the middle of its length.
      const Eigen::Vector3d up = (Eigen::Vector3d::UnitZ() - a.normalized().z() * a.normalized()).normalized();
      // (the mean direction of a randomly sampled arc scatters by a few degrees)
      CHECK((fit->centroid - (c + r * up)).norm() < 0.0025);
      CHECK(fit->approach_normal.dot(up) > std::cos(deg2rad(5)));
      ++checked;
    }
  }
  CHECK(checked == 12);
}

TEST_CASE("RANSAC / the deterministic baseline and the PCL reference on a clean patch") {
  Rng rng(5);
  const Eigen::Vector3d a(1, 0, 0);
  const Cloud patch = cylinderPatch(rng, {0.5, 0, 0.012}, a, 0.012, 0.05, 2000, 0.0001, 0.0);
  EstimatorConfig cfg;
  for (const char* m : {"ransac", "pcl"}) {
    cfg.method = m;
    const auto fit = makeEstimator(cfg)->fit(patch);
    REQUIRE(fit);
    CHECK(std::abs(fit->radius - 0.012) < 0.0003);
    CHECK(std::abs(fit->axis.dot(a)) > std::cos(deg2rad(1)));
  }
  cfg.method = "deterministic";
  cfg.known_radius_m = 0.012;
  const auto det = makeEstimator(cfg)->fit(patch);
  REQUIRE(det);
  CHECK(det->radius == 0.012);  // no estimate: the known size
  CHECK(std::abs(det->axis.dot(a)) > std::cos(deg2rad(2)));
  // Too few points: no fit, no crash.
  Cloud tiny;
  tiny.xyz = {{0, 0, 0}, {0.001f, 0, 0}};
  tiny.normals = {{0, 0, 1}, {0, 0, 1}};
  cfg.method = "msac";
  CHECK_FALSE(makeEstimator(cfg)->fit(tiny));
}

TEST_CASE("Graspability and approach pose") {
  GraspabilityConfig g;
  CHECK(graspable(0.05, 0.02, g));
  CHECK_FALSE(graspable(0.01, 0.02, g));
  const Pose T = approachPose({0.6, 0, 0.03}, {0, 0, 1}, {1, 0, 0});
  CHECK((T.linear().col(2) - Eigen::Vector3d(0, 0, -1)).norm() < 1e-12);  // tool z into the surface
  CHECK((T.linear().col(0) - Eigen::Vector3d(1, 0, 0)).norm() < 1e-12);
  CHECK(T.linear().determinant() == Approx(1.0));
}

TEST_CASE("MSAC on a voxel-down-sampled patch keeps the whole visible length") {
  // Voxel centroids come in rows a voxel apart along the axis: the tail trimming must not
  // mistake the gaps between rows for the object's ends.
  Rng rng(21);
  const Eigen::Vector3d a = Eigen::Vector3d(0.3, 1.0, 0.02).normalized();
  Cloud raw = cylinderPatch(rng, {0.6, 0.0, 0.012}, a, 0.012, 0.05, 20000, 0.0001, 0.0);
  Cloud vox = voxelDownsample(raw, 0.002);
  estimateNormals(vox, 0.005, Eigen::Vector3f(0.6f, 0.0f, 1.0f));
  for (auto& n : vox.normals)
    if (std::isnan(n.x())) n = Eigen::Vector3f::UnitZ();
  const auto fit = makeEstimator(EstimatorConfig{})->fit(vox);
  REQUIRE(fit);
  CHECK(fit->length == Approx(0.05).margin(0.003));
  CHECK(fit->inliers.size() > vox.size() * 8 / 10);
  CHECK(fit->radius == Approx(0.012).margin(0.0003));
}

namespace {
// An organized grid of a tilted plane seen from the origin, `spacing` apart, range noise sigma.
OrganizedCloud noisyPlane(double spacing, double sigma, uint64_t seed, int n = 120) {
  Rng rng(seed);
  OrganizedCloud c;
  c.resize(n, n);
  for (int r = 0; r < n; ++r) {
    for (int k = 0; k < n; ++k) {
      const Eigen::Vector3d p((k - n / 2) * spacing, (r - n / 2) * spacing, 0.7 + 0.2 * (k - n / 2) * spacing);
      c.xyz[static_cast<std::size_t>(r * n + k)] = (p + rng.normal(0.0, sigma) * p.normalized()).cast<float>();
    }
  }
  return c;
}
}  // namespace

TEST_CASE("Scale: the rows' noise measure follows the true noise over two decades (seeded)") {
  CropConfig crop;
  for (const double sigma : {0.0001, 0.0003, 0.001, 0.003}) {
    for (uint64_t seed = 1; seed <= 3; ++seed) {
      CAPTURE(sigma, seed);
      const double measured = organizedNoise(noisyPlane(0.001, sigma, seed), nullptr, crop);
      // Off the plane, the range noise is scaled by the cosine of the incidence (~0.98 here).
      CHECK(measured == Approx(sigma).epsilon(0.2));
    }
  }
  OrganizedCloud flat;
  flat.resize(1, 5000);
  CHECK(organizedNoise(flat, nullptr, crop) == 0.0);  // unorganized: not measured here
}

TEST_CASE("Scale: a sweep whose profiles are jittered against each other (pose timing) measures that jitter as noise") {
  CropConfig crop;
  for (const double jitter : {0.0002, 0.0004}) {  // below the profile spacing (1 mm), as in a real sweep
    for (uint64_t seed = 1; seed <= 3; ++seed) {
      CAPTURE(jitter, seed);
      const double sigma = 0.0001;
      OrganizedCloud c = noisyPlane(0.001, sigma, seed);
      // Each row (a profile) placed off along the sweep by its own timing error.
      Rng rng(seed + 100);
      for (int r = 0; r < c.rows; ++r) {
        const float dy = static_cast<float>(rng.normal(0.0, jitter));
        for (int k = 0; k < c.cols; ++k) c.xyz[static_cast<std::size_t>(r * c.cols + k)].y() += dy;
      }
      const double measured = organizedNoise(c, nullptr, crop);
      CHECK(measured > 0.8 * jitter);
      CHECK(measured < 1.3 * std::hypot(sigma, jitter));
    }
  }
}

TEST_CASE("Scale: auto keeps the configured scales for the cell's scanner and enlarges them for sparser or noisier clouds") {
  PerceptionConfig cfg;
  Scale laser;
  laser.spacing_m = 0.0008;
  laser.noise_m = 0.00012;
  CHECK(autoVoxel(laser, cfg) == Approx(cfg.voxel_m));
  const Scale l = scalesAt(laser, autoVoxel(laser, cfg), cfg);
  CHECK(l.normal_radius_m == Approx(cfg.normal_radius_m));
  CHECK(l.inlier_m == Approx(cfg.estimator.inlier_m));
  CHECK(l.region_min_size == cfg.region().min_size);
  Scale stereo;
  stereo.spacing_m = 0.0015;
  stereo.noise_m = 0.0014;
  const double v = autoVoxel(stereo, cfg);
  CHECK(v == Approx(2.5 * 0.0014));
  const Scale s = scalesAt(stereo, v, cfg);
  CHECK(s.normal_radius_m >= 6 * 0.0014 - 1e-12);
  CHECK(s.inlier_m == Approx(3 * 0.0014));
  CHECK(s.region_min_size < cfg.region().min_size);
  Scale sparse;
  sparse.spacing_m = 0.006;
  CHECK(autoVoxel(sparse, cfg) == Approx(0.006));
  sparse.spacing_m = 0.05;
  CHECK(autoVoxel(sparse, cfg) == Approx(cfg.scale_rule.max_voxel_m));  // never coarser than the cap
  Scale garbage;  // a cloud of kilometre-sized noise
  garbage.spacing_m = 1e3;
  garbage.noise_m = 1e28;
  CHECK(autoVoxel(garbage, cfg) == Approx(cfg.scale_rule.max_voxel_m));
  CHECK(scalesAt(garbage, cfg.scale_rule.max_voxel_m, cfg).inlier_m < 0.05);
  // Property over seeded random measures: never finer than configured, never above the cap,
  // monotone in the noise.
  Rng rng(11);
  for (int i = 0; i < 2000; ++i) {
    Scale m;
    m.spacing_m = rng.uniform(0.0001, 0.02);
    m.noise_m = rng.uniform(0.00001, 0.005);
    const double a = autoVoxel(m, cfg);
    CHECK(a >= cfg.voxel_m);
    CHECK(a <= std::max(cfg.voxel_m, cfg.scale_rule.max_voxel_m) + 1e-12);
    Scale noisier = m;
    noisier.noise_m *= 1.5;
    CHECK(autoVoxel(noisier, cfg) >= a);
    const Scale sc = scalesAt(m, a, cfg);
    CHECK(sc.inlier_m >= cfg.estimator.inlier_m);
    CHECK(sc.normal_radius_m >= cfg.normal_radius_m);
    // Bounded by the cap whatever the noise: at most what max_voxel_m allows.
    CHECK(sc.inlier_m <= std::max(cfg.estimator.inlier_m, cfg.scale_rule.inlier_per_noise * cfg.scale_rule.max_voxel_m / cfg.scale_rule.voxel_per_noise) + 1e-12);
  }
  cfg.scale = "fixed";
  const Scale f = scalesAt(stereo, cfg.voxel_m, cfg);
  CHECK_FALSE(f.automatic);
  CHECK(f.inlier_m == Approx(cfg.estimator.inlier_m));
  CHECK(f.normal_radius_m == Approx(cfg.normal_radius_m));
}

namespace {
// A standing object's top face (a disc of radius r at height h) seen from above, sampled on a
// 0.3 mm grid with 0.05 mm noise, nothing around it but, when `cover` is set, a higher
// neighbour's face hiding the disc beyond x > cover.
OrganizedCloud topFaceScene(double r, double h, double cover, uint64_t seed) {
  Rng rng(seed);
  std::vector<Eigen::Vector3f> pts;
  const double step = 0.0003;
  for (double x = -0.04; x <= 0.04; x += step) {
    for (double y = -0.04; y <= 0.04; y += step) {
      if (cover > 0 && x > cover && x < cover + 0.03 && std::abs(y) < 0.03) {
        pts.emplace_back(Eigen::Vector3d(x, y, h + 0.03 + rng.normal(0, 0.00005)).cast<float>());
        continue;
      }
      if (x * x + y * y < r * r) pts.emplace_back(Eigen::Vector3d(x, y, h + rng.normal(0, 0.00005)).cast<float>());
    }
  }
  // The side wall below the rim, as a sensor a little off the vertical sees it (10 mm of it).
  for (double a = 0; a < 2 * kPi; a += step / r) {
    const Eigen::Vector2d u(std::cos(a), std::sin(a));
    if (cover > 0 && r * u.x() > cover && std::abs(r * u.y()) < 0.03) continue;
    for (double z = h - 0.0003; z > h - 0.01; z -= step)
      pts.emplace_back(Eigen::Vector3d(r * u.x(), r * u.y(), z).cast<float>());
  }
  return oneRow(std::move(pts));
}
}  // namespace

TEST_CASE("Top face from the laser alone: centre and radius from the rim, also with part of it hidden by a higher neighbour") {
  PerceptionConfig cfg;
  cfg.region_profile = "pellets";
  for (const double cover : {0.0, 0.008}) {
    for (uint64_t seed = 1; seed <= 3; ++seed) {
      CAPTURE(cover, seed);
      const OrganizedCloud oc = topFaceScene(0.02, 0.05, cover, seed);
      const auto out = perceiveFromAbove(oc, cfg);
      const Detection* face = nullptr;
      for (const auto& d : out.detections)
        if (d.kind == DetectionKind::TopFace && std::abs(d.centroid.z() - 0.05) < 0.002 && d.centroid.head<2>().norm() < 0.01) face = &d;
      REQUIRE(face != nullptr);
      CHECK(face->radius_from_rim);
      // A whole rim: within half a millimetre. A rim a fifth hidden: within 1.5 mm (the fit
      // through what remains is still off by about a millimetre; the centre is not the middle
      // of the visible part, which is 3 mm off here).
      CHECK(face->radius_m == Approx(0.02).margin(cover > 0 ? 0.0015 : 0.0005));
      CHECK(face->centroid.head<2>().norm() < 0.001);
      if (cover > 0) CHECK(face->quality.arc_deg < 300);  // the hidden part is not counted as seen
    }
  }
}

TEST_CASE("A recessed can lid with most of its rolled rim hidden by taller neighbours gets the rim's circle (seeded)") {
  // A lid `recess` below its rolled rim (R - 1.8 mm .. R), taller neighbours close round it over
  // `hidden` of the circle (higher beyond the rim there: those sectors say nothing), the rest
  // of the rim seen as a low step up from the lid. Less than half the sectors show the step.
  PerceptionConfig cfg;
  cfg.region_profile = "pellets";
  for (int trial = 0; trial < 6; ++trial) {
    Rng rng(610 + static_cast<uint64_t>(trial));
    const double R = rng.uniform(0.026, 0.042), recess = rng.uniform(0.002, 0.004), hidden = rng.uniform(0.55, 0.68);
    const double towards = rng.uniform(-kPi, kPi), h = 0.08, inset = 0.0018, step = 0.0003;
    CAPTURE(trial, R, recess, hidden);
    auto covered = [&](double x, double y) { return std::abs(std::remainder(std::atan2(y, x) - towards, 2 * kPi)) < hidden * kPi; };
    std::vector<Eigen::Vector3f> pts;
    for (double x = -R - 0.013; x <= R + 0.013; x += step)
      for (double y = -R - 0.013; y <= R + 0.013; y += step) {
        const double rho = std::hypot(x, y);
        double z;
        if (rho < R - inset) z = h - recess;                    // the lid
        else if (rho < R) z = h;                                 // the rolled rim
        else if (rho > R + 0.001 && rho < R + 0.012 && covered(x, y)) z = h + 0.03;  // the neighbours
        else continue;
        pts.emplace_back(Eigen::Vector3d(x, y, z + rng.normal(0, 0.00005)).cast<float>());
      }
    for (double a = 0; a < 2 * kPi; a += step / R)  // the can's side below the rim where it is open
      if (!covered(std::cos(a), std::sin(a)))
        for (double z = h - 0.0003; z > h - 0.01; z -= step) pts.emplace_back(Eigen::Vector3d(R * std::cos(a), R * std::sin(a), z).cast<float>());
    const auto out = perceiveFromAbove(oneRow(std::move(pts)), cfg);
    const Detection* lid = nullptr;
    for (const auto& d : out.detections)
      if (d.kind == DetectionKind::TopFace && std::abs(d.centroid.z() - (h - recess)) < 0.002 && d.centroid.head<2>().norm() < 0.01) lid = &d;
    REQUIRE(lid != nullptr);
    CAPTURE(lid->radius_m, lid->centroid.transpose(), lid->quality.arc_deg);
    CHECK(lid->radius_from_rim);
    CHECK(lid->recessed);
    CHECK(lid->radius_m == Approx(R).margin(0.001));
    CHECK(lid->centroid.head<2>().norm() < 0.001);
    CHECK(lid->quality.arc_deg < 360 * (1 - hidden) + 30);  // what is hidden is not counted as seen
  }
}

TEST_CASE("Top faces of any size from the laser alone: the raw rim gives the radius within a quarter millimetre (seeded)") {
  PerceptionConfig cfg;
  cfg.region_profile = "pellets";
  Rng pick(77);
  for (int k = 0; k < 8; ++k) {
    cfg.scale = k % 2 ? "fixed" : "auto";  // the raw rim needs the measured spacing in both modes
    const double r = pick.uniform(0.01, 0.038);
    CAPTURE(k, r, cfg.scale);
    const OrganizedCloud oc = topFaceScene(r, 0.05, 0.0, 100 + static_cast<uint64_t>(k));
    const auto out = perceiveFromAbove(oc, cfg);
    const Detection* face = nullptr;
    for (const auto& d : out.detections)
      if (d.kind == DetectionKind::TopFace && d.centroid.head<2>().norm() < 0.003) face = &d;
    REQUIRE(face != nullptr);
    CHECK(face->radius_from_rim);
    CHECK(face->radius_m == Approx(r).margin(0.00025));
    CHECK(face->centroid.head<2>().norm() < 0.00025);
    // Without the raw refit: the voxel centroids' circle, within a voxel.
    PerceptionConfig coarse = cfg;
    coarse.top_face.rim_raw = false;
    const auto out_c = perceiveFromAbove(oc, coarse);
    for (const auto& d : out_c.detections)
      if (d.kind == DetectionKind::TopFace && d.centroid.head<2>().norm() < 0.003) CHECK(d.radius_m == Approx(r).margin(out_c.scale.voxel_m));
  }
}

TEST_CASE("The raw rim refit from a circle far off the face settles on it, and never runs onto a neighbour (seeded)") {
  // The voxels' circle of a face can come out small and a few millimetres off (a dark top
  // whose outer voxels on one side were lost); the raw scan still reaches the rim there. One
  // refit about that circle sees only part of the far rim; made again about its own result it
  // settles on the face. A neighbour in the same plane beside the face (another standing part of
  // the same height) does not pull it more than kMaxShiftVoxels off where it started. A circle
  // that only the patch's size gave (no rim fitted on the voxels) is refitted the same way.
  PerceptionConfig cfg;
  Scale scale;
  scale.spacing_m = 0.0003;
  scale.noise_m = 0.00005;
  const double v = cfg.voxel_m;
  for (int trial = 0; trial < 36; ++trial) {
    Rng rng(940 + static_cast<uint64_t>(trial));
    const double r = rng.uniform(0.011, 0.016), h = 0.05, step = 0.0003;
    const bool neighbour = trial % 3 == 2;
    const double towards = rng.uniform(-kPi, kPi);
    const Eigen::Vector2d nb = (r + 0.0015 + 0.012) * Eigen::Vector2d(std::cos(towards), std::sin(towards));
    CAPTURE(trial, r, neighbour);
    std::vector<Eigen::Vector3f> pts;
    for (double x = -r - 0.03; x <= r + 0.03; x += step)
      for (double y = -r - 0.03; y <= r + 0.03; y += step) {
        const bool on_face = std::hypot(x, y) < r;
        const bool on_nb = neighbour && (Eigen::Vector2d(x, y) - nb).norm() < 0.012;
        if ((on_face || on_nb) && rng.bernoulli(0.4))  // a dark top: most spots give no peak
          pts.emplace_back(Eigen::Vector3d(x, y, h + rng.normal(0, 0.00005)).cast<float>());
        else if (std::hypot(x, y) > r + 0.002) pts.emplace_back(Eigen::Vector3d(x, y, rng.normal(0, 0.00005)).cast<float>());  // the floor
      }
    const OrganizedCloud oc = oneRow(std::move(pts));
    const RawRims raw(oc);
    // The start: 2 to 3 mm small (a refit may grow the circle by 1.5 voxels) and 5 to 5.8 mm
    // off (within the shift allowed): the ring the first refit looks in (2.5 voxels inside the
    // circle to 2 outside) misses the far side of the rim.
    const double off = rng.uniform(0.005, 0.0058), dir = rng.uniform(-kPi, kPi), small = rng.uniform(0.002, 0.003);
    Detection d;
    d.kind = DetectionKind::TopFace;
    d.axis = Eigen::Vector3d::UnitZ();
    d.centroid = Eigen::Vector3d(off * std::cos(dir), off * std::sin(dir), h);
    d.radius_m = r - small;
    d.radius_from_rim = trial % 2 == 0;  // else a circle the patch's size gave: refitted the same
    d.approach_normal = Eigen::Vector3d::UnitZ();
    d.T_B_T = approachPose(d.centroid, d.approach_normal, Eigen::Vector3d::UnitX());
    const Pose cup = d.T_B_T;
    const Eigen::Vector3d start = d.centroid;
    raw.refine(d, cfg, scale, 0.0);
    // The cup's pose goes with the refitted centre, turned as it was.
    CHECK((d.T_B_T.translation() - d.centroid).norm() < 1e-9);
    CHECK(d.T_B_T.linear().isApprox(cup.linear()));
    CAPTURE(off, small, d.radius_m, d.centroid.transpose(), d.quality.arc_deg);
    CHECK((d.centroid - start).norm() <= RawRims::kMaxShiftVoxels * v + 1e-9);
    CHECK(std::abs(d.radius_m - (r - small)) <= RawRims::kMaxShiftVoxels * v + 1e-9);
    if (neighbour) {
      // Not onto the neighbour: its circle stays the face's or the start's side of it.
      CHECK(d.radius_m < r + 0.001);
      continue;
    }
    CHECK(d.radius_from_rim);
    CHECK(d.radius_m == Approx(r).margin(0.0003));
    CHECK(d.centroid.head<2>().norm() < 0.0003);
    // A circle that is not a number, or of no size, is left as it is.
    for (const double bad : {std::nan(""), std::numeric_limits<double>::infinity(), 0.0, -0.01, 1e300}) {
      Detection b = d;
      b.radius_from_rim = false;
      b.radius_m = bad;
      raw.refine(b, cfg, scale, 0.0);
      CHECK_FALSE(b.radius_from_rim);
      b.radius_m = r;
      b.centroid.x() = std::isfinite(bad) ? 0.0 : bad;
      if (!std::isfinite(bad)) {
        raw.refine(b, cfg, scale, 0.0);
        CHECK_FALSE(b.radius_from_rim);
      }
    }
  }
}

namespace {
// An open tube standing on the floor: outer radius r, wall w, its end at height h, seen from
// above on a 0.3 mm grid with 0.05 mm noise: the ring, the inner wall below it as far as the
// sensor's slight slant shows it, the floor around and inside.
// `hidden`: sectors of the tube (centre angle, half width, rad) that nothing is seen of (a
// neighbour in front of them).
OrganizedCloud openTubeScene(double r, double w, double h, uint64_t seed, const std::vector<std::pair<double, double>>& hidden = {}) {
  Rng rng(seed);
  auto seen = [&](double x, double y) {
    for (const auto& [c, half] : hidden)
      if (std::abs(std::remainder(std::atan2(y, x) - c, 2 * kPi)) < half) return false;
    return true;
  };
  std::vector<Eigen::Vector3f> pts;
  const double step = 0.0003;
  for (double x = -r; x <= r; x += step)
    for (double y = -r; y <= r; y += step)
      if (const double rho = std::hypot(x, y); rho <= r && rho >= r - w && seen(x, y)) pts.emplace_back(Eigen::Vector3d(x, y, h + rng.normal(0, 0.00005)).cast<float>());
  // The floor (wider than any top face), less where the tube's shadow falls.
  for (double x = -0.12; x <= 0.12; x += 0.001)
    for (double y = -0.12; y <= 0.12; y += 0.001)
      if (const double rho = std::hypot(x, y); rho > r + 0.004 || rho < r - w - 0.004) pts.emplace_back(Eigen::Vector3d(x, y, rng.normal(0, 0.00005)).cast<float>());
  for (double a = 0; a < 2 * kPi; a += step / r) {
    const Eigen::Vector2d u(std::cos(a), std::sin(a));
    if (!seen(u.x(), u.y())) continue;
    for (double z = h - 0.0003; z > h - 0.006 * (1 + u.x()); z -= step)  // the inner wall, more of it on one side
      pts.emplace_back(Eigen::Vector3d((r - w) * u.x(), (r - w) * u.y(), z).cast<float>());
    for (double z = h - 0.0003; z > h - 0.01; z -= step) pts.emplace_back(Eigen::Vector3d(r * u.x(), r * u.y(), z).cast<float>());
  }
  return oneRow(std::move(pts));
}
}  // namespace

TEST_CASE("An open tube standing is found by its ring: a top face, not graspable, its outer radius and centre (seeded)") {
  PerceptionConfig cfg;
  Rng pick(41);
  for (int k = 0; k < 6; ++k) {
    const double r = pick.uniform(0.01, 0.025), w = pick.uniform(0.0015, 0.003), h = pick.uniform(0.06, 0.15);
    CAPTURE(k, r, w, h);
    const OrganizedCloud oc = openTubeScene(r, w, h, 300 + static_cast<uint64_t>(k));
    const auto out = perceiveFromAbove(oc, cfg);
    int near = 0;
    const Detection* ring = nullptr;
    for (const auto& d : out.detections) {
      if (d.centroid.head<2>().norm() > r + 0.005 || d.centroid.z() < h / 2) continue;
      ++near;
      if (d.kind == DetectionKind::TopFace) ring = &d;
    }
    REQUIRE(ring != nullptr);
    CHECK(near == 1);  // one detection for the tube
    CHECK_FALSE(ring->graspable);
    CHECK(std::string(ring->refusal ? ring->refusal : "") == "a ring, no face in the middle (an open end)");
    CHECK(ring->radius_m == Approx(r).margin(0.001));
    CHECK(ring->centroid.head<2>().norm() < 0.001);
    CHECK(ring->centroid.z() == Approx(h).margin(0.001));
    CHECK(ring->axis.z() > 0.99);
    REQUIRE(ring->patch >= 0);
    CHECK(static_cast<std::size_t>(ring->patch) < out.patches.size());
    // Without the ring stage the tube's end is nothing or pieces of it.
    PerceptionConfig off = cfg;
    off.top_face.ring_detect = false;
    for (const auto& d : perceiveFromAbove(oc, off).detections)
      CHECK_FALSE((d.kind == DetectionKind::TopFace && d.centroid.z() > h / 2 && std::abs(d.radius_m - r) < 0.001));
  }
  // A closed face (a pellet's top) is no ring.
  const OrganizedCloud disc = topFaceScene(0.02, 0.05, 0.0, 9);
  for (const auto& d : perceiveFromAbove(disc, cfg).detections)
    CHECK(std::string(d.refusal ? d.refusal : "") != "a ring, no face in the middle (an open end)");
}

TEST_CASE("An open tube whose ring is seen in pieces (parts of it hidden) is one ring, one piece alone is none (seeded)") {
  PerceptionConfig cfg;
  Rng pick(43);
  for (int k = 0; k < 6; ++k) {
    const double r = pick.uniform(0.012, 0.025), w = pick.uniform(0.0015, 0.003), h = pick.uniform(0.06, 0.15);
    // Two hidden sectors: two arcs, each under the ring's coverage on its own (at most 160 of
    // 360 deg), together well over it.
    const double a0 = pick.uniform(-kPi, kPi), half = deg2rad(pick.uniform(20, 25));
    const double gap_at = a0 + kPi + deg2rad(pick.uniform(-20, 20));
    CAPTURE(k, r, w, h, rad2deg(half));
    const OrganizedCloud pieces = openTubeScene(r, w, h, 500 + static_cast<uint64_t>(k), {{a0, half}, {gap_at, half}});
    const Detection* ring = nullptr;
    for (const auto& d : perceiveFromAbove(pieces, cfg).detections)
      if (d.kind == DetectionKind::TopFace && d.centroid.head<2>().norm() < 0.002 && d.centroid.z() > h / 2) ring = &d;
    REQUIRE(ring != nullptr);
    CHECK_FALSE(ring->graspable);
    CHECK(std::string(ring->refusal ? ring->refusal : "") == "a ring, no face in the middle (an open end)");
    CHECK(ring->radius_m == Approx(r).margin(0.001));
    CHECK(ring->centroid.z() == Approx(h).margin(0.001));
    // The larger piece alone (the other one hidden as well) covers too little for a ring.
    const double lo = std::remainder(gap_at - a0, 2 * kPi) > 0 ? a0 : gap_at;
    const double span = std::abs(std::remainder(gap_at - a0, 2 * kPi));
    REQUIRE((std::max(span, 2 * kPi - span) - 2 * half) / (2 * kPi) < cfg.top_face.ring_min_coverage - 0.05);
    const OrganizedCloud one = openTubeScene(r, w, h, 500 + static_cast<uint64_t>(k), {{a0, half}, {gap_at, half}, {lo + span / 2, span / 2 - half}});
    for (const auto& d : perceiveFromAbove(one, cfg).detections)
      CHECK_FALSE((d.kind == DetectionKind::TopFace && d.centroid.z() > h / 2 && std::string(d.refusal ? d.refusal : "") == "a ring, no face in the middle (an open end)"));
  }
}

TEST_CASE("An open tube with a part lying across its end is still a ring: what lies above the ring is no lid (seeded)") {
  PerceptionConfig cfg;
  Rng pick(47);
  for (int k = 0; k < 4; ++k) {
    const double r = pick.uniform(0.015, 0.025), w = pick.uniform(0.0015, 0.003), h = pick.uniform(0.06, 0.12);
    const double rb = pick.uniform(0.006, 0.009);  // the part's radius, lying along x on the tube's end
    CAPTURE(k, r, w, h, rb);
    const double half = std::asin(rb / r);
    std::vector<Eigen::Vector3f> pts = openTubeScene(r, w, h, 700 + static_cast<uint64_t>(k), {{0.0, half}, {kPi, half}}).xyz;
    Rng rng(800 + static_cast<uint64_t>(k));
    for (double x = -0.07; x <= 0.07; x += 0.0004)
      for (double a = -1.3; a <= 1.3; a += 0.0004 / rb)  // its upper side, as the sensor above sees it
        pts.emplace_back(Eigen::Vector3d(x, rb * std::sin(a), h + rb + rb * std::cos(a) + rng.normal(0, 0.00005)).cast<float>());
    const auto out = perceiveFromAbove(oneRow(std::move(pts)), cfg);
    const Detection* ring = nullptr;
    for (const auto& d : out.detections)
      if (d.kind == DetectionKind::TopFace && std::string(d.refusal ? d.refusal : "") == "a ring, no face in the middle (an open end)") ring = &d;
    REQUIRE(ring != nullptr);
    CHECK(ring->radius_m == Approx(r).margin(0.001));
    CHECK(ring->centroid.head<2>().norm() < 0.002);
    CHECK(ring->centroid.z() == Approx(h).margin(0.001));
  }
}

TEST_CASE("A piece of a large plane is no top face") {
  PerceptionConfig cfg;
  Rng rng(5);
  std::vector<Eigen::Vector3f> pts;
  for (double x = -0.15; x <= 0.15; x += 0.001)
    for (double y = -0.15; y <= 0.15; y += 0.001) pts.emplace_back(Eigen::Vector3d(x, y, 0.01 + rng.normal(0, 0.0015)).cast<float>());
  const auto out = perceiveFromAbove(oneRow(std::move(pts)), cfg);
  int graspable = 0;
  for (const auto& d : out.detections) graspable += d.graspable ? 1 : 0;
  CHECK(graspable == 0);
}

TEST_CASE("A top face with neighbours' steep sides crossing its height just beyond its rim is still a face, a face on a larger plane is not (seeded)") {
  for (int trial = 0; trial < 8; ++trial) {
    Rng rng(130 + static_cast<uint64_t>(trial));
    const double r = rng.uniform(0.011, 0.02), H = rng.uniform(0.04, 0.1), gap = rng.uniform(0.004, 0.0043);
    const double slope = std::tan(deg2rad(rng.uniform(58, 66)));
    CAPTURE(trial, r, H, gap, slope);
    // A standing top, a shadow round it (no data, wide enough that the regions stay apart), and
    // beyond it, inside the survey's ring, surfaces sloping through the top's height (the sides
    // of the pile round it): level with the face there, not facing as it does.
    const double cross = r + gap + 0.0003;
    std::vector<Eigen::Vector3f> pts, flat;
    for (double x = -0.035; x <= 0.035; x += 0.0008)
      for (double y = -0.035; y <= 0.035; y += 0.0008) {
        const double rho = std::hypot(x, y);
        flat.emplace_back(Eigen::Vector3d(x, y, H + rng.normal(0, 0.0001)).cast<float>());
        if (rho >= r && rho < r + gap) continue;
        const double z = rho < r ? H : H + (rho - cross) * slope;
        pts.emplace_back(Eigen::Vector3d(x, y, z + rng.normal(0, 0.0001)).cast<float>());
      }
    PerceptionConfig cfg;
    cfg.top_face.rim_raw = false;  // the voxels' circle (the raw refit may take the slope's level points for rim)
    const auto out = perceiveFromAbove(oneRow(std::move(pts)), cfg);
    const Detection* top = nullptr;
    for (const auto& d : out.detections)
      if (d.kind == DetectionKind::TopFace && std::abs(d.centroid.z() - H) < 0.002 && d.centroid.head<2>().norm() < 0.003) top = &d;
    REQUIRE(top != nullptr);
    CAPTURE(top->radius_from_rim, top->graspable, top->quality.arc_deg, top->patch_size_m);
    CHECK(top->radius_m == Approx(r).margin(0.0015));
    // The same face as part of a plane that goes on level: no top face there.
    for (const auto& d : perceiveFromAbove(oneRow(std::move(flat)), cfg).detections)
      CHECK_FALSE((d.kind == DetectionKind::TopFace && d.graspable));
  }
}

TEST_CASE("A top face with holes its region did not take is still a face - the same face on a plane going on beyond it is not (seeded)") {
  // A dark can's lid: its region leaves out a fifth of the face's voxels (too rough to join),
  // nothing seen beyond its rim (the side too steep, the floor in the shadow). Those left-out
  // voxels are the face's own: they once made the ring round it all coplanar, and the face a
  // piece of a larger plane.
  PerceptionConfig cfg;
  Scale scale;
  scale.noise_m = 0.0002;
  scale.spacing_m = 0.001;
  PerceptionInput in;
  in.viewpoint = Eigen::Vector3f(0, 0, 1);
  const double v = cfg.voxel_m;
  for (int trial = 0; trial < 6; ++trial) {
    Rng rng(1300 + static_cast<uint64_t>(trial));
    const double R = rng.uniform(0.025, 0.04), H = 0.12, holes = rng.uniform(0.1, 0.25);
    CAPTURE(trial, R, holes);
    for (const bool plane_goes_on : {false, true}) {
      Cloud c;
      std::vector<int> region;
      for (double x = -R - 0.02; x <= R + 0.02; x += v)
        for (double y = -R - 0.02; y <= R + 0.02; y += v) {
          const double rho = std::hypot(x, y);
          if (rho >= R && !plane_goes_on) continue;
          if (rho < R && (rho > R - 2 * v || !rng.bernoulli(holes))) region.push_back(static_cast<int>(c.size()));
          c.xyz.emplace_back(Eigen::Vector3d(x, y, H + rng.normal(0, 0.0002)).cast<float>());
          c.normals.emplace_back(Eigen::Vector3f::UnitZ());
        }
      for (double x = -0.12; x <= 0.12; x += 0.003)  // the floor, far below
        for (double y = -0.12; y <= 0.12; y += 0.003)
          if (std::hypot(x, y) > R + 0.03) {
            c.xyz.emplace_back(Eigen::Vector3d(x, y, 0).cast<float>());
            c.normals.emplace_back(Eigen::Vector3f::UnitZ());
          }
      CAPTURE(plane_goes_on, region.size());
      const auto d = detectPatch(c, region, 0, in, cfg, scale);
      if (plane_goes_on) {
        CHECK_FALSE((d && d->kind == DetectionKind::TopFace));
        continue;
      }
      REQUIRE(d.has_value());
      CHECK(d->kind == DetectionKind::TopFace);
      CHECK(d->radius_from_rim);
      CHECK(d->centroid.head<2>().norm() < 0.001);
      CHECK(d->radius_m == Approx(R).margin(v));
    }
  }
}

TEST_CASE("A small top face as flat as the noise tells is planar - a narrow strip of a lying cylinder is not (seeded)") {
  // A dark pellet's top among noisier surroundings: its points 0.6 mm off their plane, the
  // cloud's measured noise 0.7 mm. Its surface variation is above planar_curvature_max (a face
  // that small and that rough), and the cylinder fit calls it flat: without the noise rule it
  // was neither and nothing was detected.
  PerceptionConfig base;
  Scale scale;
  scale.automatic = true;
  scale.noise_m = 0.0007;
  scale.spacing_m = 0.0015;
  const PerceptionConfig cfg = scaledConfig(base, scale);
  PerceptionInput in;
  in.viewpoint = Eigen::Vector3f(0, 0, 1);
  auto withFloor = [](Cloud& c, Rng& rng, double clear) {  // the floor 5 cm below, beyond a shadow
    for (double x = -0.05; x <= 0.05; x += 0.0015)
      for (double y = -0.05; y <= 0.05; y += 0.0015)
        if (std::hypot(x, y) > clear) {
          c.xyz.emplace_back(Eigen::Vector3d(x, y, rng.normal(0, 0.0002)).cast<float>());
          c.normals.emplace_back(Eigen::Vector3f::UnitZ());
        }
  };
  for (int trial = 0; trial < 8; ++trial) {
    Rng rng(900 + static_cast<uint64_t>(trial));
    const double r = rng.uniform(0.0095, 0.0115), H = 0.05, sigma = rng.uniform(0.00058, 0.00064);
    CAPTURE(trial, r, sigma);
    Cloud c;
    std::vector<int> face;
    for (double x = -r; x <= r; x += 0.0015)
      for (double y = -r; y <= r; y += 0.0015) {
        if (std::hypot(x, y) >= r) continue;
        face.push_back(static_cast<int>(c.size()));
        c.xyz.emplace_back(Eigen::Vector3d(x, y, H + rng.normal(0, sigma)).cast<float>());
        c.normals.emplace_back(Eigen::Vector3d(rng.normal(0, 0.05), rng.normal(0, 0.05), 1).normalized().cast<float>());
      }
    withFloor(c, rng, r + 0.006);
    const PatchPca pca = patchPca(extractPatch(c, face));
    CAPTURE(pca.surface_variation, pca.plane_rms);
    REQUIRE_FALSE(isPlanar(pca, cfg.planar_curvature_max));  // the case: not planar by the variation alone
    const auto d = detectPatch(c, face, 0, in, cfg, scale);
    REQUIRE(d.has_value());
    CHECK(d->kind == DetectionKind::TopFace);
    CHECK(d->centroid.head<2>().norm() < 0.001);
    CHECK(d->radius_m == Approx(r).margin(0.0015));
    PerceptionConfig strict = cfg;
    strict.top_face.planar_rms_per_noise = 0;
    const auto none = detectPatch(c, face, 0, in, strict, scale);
    CHECK_FALSE((none && none->kind == DetectionKind::TopFace));
  }
  // A lying pellet of which only a narrow strip along its top is seen, as rough: no top face.
  for (int trial = 0; trial < 6; ++trial) {
    Rng rng(950 + static_cast<uint64_t>(trial));
    const double r = rng.uniform(0.011, 0.013), half = deg2rad(rng.uniform(15, 20)), sigma = rng.uniform(0.0002, 0.0003);
    CAPTURE(trial, r, rad2deg(half));
    Cloud c;
    std::vector<int> strip;
    for (double x = -0.025; x <= 0.025; x += 0.0015)
      for (double a = -half; a <= half; a += 0.0015 / r) {
        strip.push_back(static_cast<int>(c.size()));
        c.xyz.emplace_back(Eigen::Vector3d(x, r * std::sin(a), r + r * std::cos(a) + rng.normal(0, sigma)).cast<float>());
        c.normals.emplace_back(Eigen::Vector3d(0, std::sin(a), std::cos(a)).cast<float>());
      }
    const PatchPca pca = patchPca(extractPatch(c, strip));
    CAPTURE(pca.plane_rms, pca.breadth, pca.length);
    REQUIRE(pca.plane_rms < scale.noise_m);  // as flat as the noise tells, but a strip
    const auto d = detectPatch(c, strip, 0, in, cfg, scale);
    CHECK_FALSE((d && d->kind == DetectionKind::TopFace));
  }
}

TEST_CASE("Scale: an unorganized cloud's noise comes from the voxels' off-plane spread") {
  CropConfig crop;
  for (const double sigma : {0.0001, 0.0003}) {
    CAPTURE(sigma);
    OrganizedCloud grid = noisyPlane(0.0003, sigma, 9, 300);
    OrganizedCloud flat;  // the same points with no rows
    flat.resize(1, grid.rows * grid.cols);
    flat.xyz = grid.xyz;
    VoxelStats st;
    st.want_residuals = true;
    cropAndVoxelize(flat, nullptr, crop, 0.002, &st);
    const Scale m = measureScale(st);
    CHECK(m.noise_m == Approx(sigma).epsilon(0.35));
    CHECK(m.spacing_m == Approx(0.0003).epsilon(0.35));
  }
}

TEST_CASE("Perception takes clouds with NaN, infinite and absurd coordinates without harm") {
  // A pellet-sized lying cylinder patch among points at +-inf, NaN and +-1e30 (float range):
  // the absurd points are no points (or land in far voxels) and the object is still found.
  PerceptionConfig cfg;
  for (const char* mode : {"auto", "fixed"}) {
    CAPTURE(mode);
    cfg.scale = mode;
    Rng rng(17);
    std::vector<Eigen::Vector3f> pts;
    for (double x = -0.03; x <= 0.03; x += 0.0004)
      for (double a = -1.2; a <= 1.2; a += 0.02)
        pts.emplace_back(Eigen::Vector3d(x, 0.012 * std::sin(a), 0.012 * std::cos(a) + rng.normal(0, 0.0001)).cast<float>());
    const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
    const float absurd[] = {inf, -inf, nan, 1e30f, -1e30f, 3.4e38f};
    for (int i = 0; i < 3000; ++i)
      pts.emplace_back(absurd[rng.engine()() % 6], absurd[rng.engine()() % 6], static_cast<float>(rng.uniform(-1e30, 1e30)));
    const auto out = perceiveFromAbove(oneRow(std::move(pts)), cfg);
    CHECK(std::isfinite(out.scale.voxel_m));
    CHECK(out.scale.voxel_m <= std::max(cfg.voxel_m, cfg.scale_rule.max_voxel_m));
    bool found = false;
    for (const auto& d : out.detections) {
      CHECK(d.centroid.allFinite());
      if (d.kind == DetectionKind::Cylinder && std::abs(d.radius_m - 0.012) < 0.001) found = true;
    }
    CHECK(found);
  }
}

TEST_CASE("parallelEach: every item once, in its own slot, whatever the count, an item's exception reaches the caller") {
  for (const std::size_t n : {std::size_t{0}, std::size_t{1}, std::size_t{7}, std::size_t{8}, std::size_t{1001}}) {
    CAPTURE(n);
    std::vector<int> hits(n, 0);
    parallelEach(n, 8, [&](std::size_t i) { ++hits[i]; });
    CHECK(std::count(hits.begin(), hits.end(), 1) == static_cast<std::ptrdiff_t>(n));
  }
  std::vector<int> hits(500, 0);
  CHECK_THROWS_WITH(parallelEach(hits.size(), 8,
                                 [&](std::size_t i) {
                                   if (i == 137) throw std::runtime_error("item 137");
                                   ++hits[i];
                                 }),
                    "item 137");
  CHECK(hits[137] == 0);
}

TEST_CASE("Coaxial pieces: equal radii merge into one detection, a thinner one beside a body is a neck") {
  Rng rng(21);
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX();
  // A bottle lying along x: the body (r 30 mm) and, past a 35 mm shoulder, the neck (r 11 mm);
  // a tube (r 20 mm) in three pieces with 50 mm gaps (the last fitted with its axis reversed);
  // a pellet (r 12 mm) coaxial with nothing.
  const std::vector<Cloud> parts = {cylinderPatch(rng, {-0.03, 0, 0.03}, x, 0.03, 0.12, 3000, 0.0001, 0),
                                    cylinderPatch(rng, {0.1, 0, 0.03}, x, 0.011, 0.04, 1200, 0.0001, 0),
                                    cylinderPatch(rng, {-0.08, 0.12, 0.02}, x, 0.02, 0.07, 2000, 0.0001, 0),
                                    cylinderPatch(rng, {0.04, 0.12, 0.02}, x, 0.02, 0.07, 2000, 0.0001, 0),
                                    cylinderPatch(rng, {0.16, 0.12, 0.02}, -x, 0.02, 0.07, 2000, 0.0001, 0),
                                    cylinderPatch(rng, {0.0, -0.12, 0.012}, x, 0.012, 0.05, 1500, 0.0001, 0)};
  PerceptionOutput out;
  for (const Cloud& c : parts) {
    std::vector<int> idx;
    for (std::size_t i = 0; i < c.size(); ++i) {
      idx.push_back(static_cast<int>(out.cloud.xyz.size()));
      out.cloud.xyz.push_back(c.xyz[i]);
      out.cloud.normals.push_back(c.normals[i]);
      out.cloud.curvature.push_back(0.05f);
    }
    out.patches.push_back(idx);
  }
  PerceptionInput in;
  in.viewpoint = Eigen::Vector3f(0, 0, 1);
  PerceptionConfig cfg;
  cfg.coaxial.merge = false;
  fitPatches(out, in, cfg);
  REQUIRE(out.detections.size() == 6);
  for (const auto& d : out.detections) CHECK(d.graspable);
  cfg.coaxial.merge = true;
  fitPatches(out, in, cfg);
  REQUIRE(out.detections.size() == 4);
  for (const auto& d : out.detections) {
    CAPTURE(d.radius_m, d.centroid.transpose());
    if (std::abs(d.radius_m - 0.011) < 0.001) {
      CHECK_FALSE(d.graspable);
      CHECK(std::string(d.refusal).find("neck") != std::string::npos);
    } else if (std::abs(d.radius_m - 0.02) < 0.001) {
      CHECK(d.pieces == 3);
      CHECK(d.length_m == Approx(0.31).margin(0.008));  // over all three pieces and both gaps
      CHECK(d.length_seen_m == Approx(0.21).margin(0.008));
      CHECK(d.graspable);
    } else {
      CHECK(d.pieces == 1);
      CHECK(d.graspable);
    }
  }
}

TEST_CASE("A standing bottle's side and its narrower cap above it are one detection, the cap, a narrower face below the side is not merged (seeded)") {
  for (int trial = 0; trial < 4; ++trial) {
    Rng rng(70 + static_cast<uint64_t>(trial));
    const double body_r = rng.uniform(0.022, 0.04), cap_r = rng.uniform(0.011, 0.015), body_top = rng.uniform(0.1, 0.16);
    const double cap_z = body_top + rng.uniform(0.03, 0.07);
    CAPTURE(trial, body_r, cap_r, body_top, cap_z);
    auto scene = [&](double face_z) {
      PerceptionOutput out;
      std::vector<int> side, cap;
      for (int i = 0; i < 3000; ++i) {  // the body's side, seen from +x
        const double t = rng.uniform(0.005, body_top), phi = rng.uniform(-1.2, 1.2);
        side.push_back(static_cast<int>(out.cloud.xyz.size()));
        out.cloud.xyz.emplace_back(Eigen::Vector3d(body_r * std::cos(phi), body_r * std::sin(phi), t).cast<float>());
        out.cloud.normals.emplace_back(Eigen::Vector3d(std::cos(phi), std::sin(phi), 0).cast<float>());
        out.cloud.curvature.push_back(0.05f);
      }
      for (int i = 0; i < 900; ++i) {  // the cap's top
        const double rho = cap_r * std::sqrt(rng.uniform()), th = rng.uniform(0, 2 * kPi);
        cap.push_back(static_cast<int>(out.cloud.xyz.size()));
        out.cloud.xyz.emplace_back(Eigen::Vector3d(rho * std::cos(th), rho * std::sin(th), face_z + rng.normal(0, 0.00005)).cast<float>());
        out.cloud.normals.emplace_back(Eigen::Vector3f::UnitZ());
        out.cloud.curvature.push_back(0.0f);
      }
      out.patches = {side, cap};
      return out;
    };
    PerceptionInput in;
    in.viewpoint = Eigen::Vector3f(0.4f, 0, 1.2f);  // above, to the side the body is seen from
    PerceptionConfig cfg;
    cfg.top_face.require_rim = false;  // the cap's circle from its patch: graspable
    cfg.coaxial.merge = false;
    PerceptionOutput out = scene(cap_z);
    fitPatches(out, in, cfg);
    REQUIRE(out.detections.size() == 2);
    for (const auto& d : out.detections) CHECK(d.graspable);
    cfg.coaxial.merge = true;
    fitPatches(out, in, cfg);
    REQUIRE(out.detections.size() == 1);
    CHECK(out.detections[0].kind == DetectionKind::TopFace);
    CHECK(out.detections[0].centroid.z() == Approx(cap_z).margin(0.001));
    // The same face below the side's middle is something else on the axis.
    PerceptionOutput low = scene(-0.05);
    fitPatches(low, in, cfg);
    CHECK(low.detections.size() == 2);
  }
}

namespace {
// Adds points to out's cloud (the normals up unless given), optionally as a new patch.
void addPoints(PerceptionOutput& out, const Cloud& c, bool as_patch, float curvature) {
  std::vector<int> idx;
  for (std::size_t i = 0; i < c.size(); ++i) {
    idx.push_back(static_cast<int>(out.cloud.xyz.size()));
    out.cloud.xyz.push_back(c.xyz[i]);
    out.cloud.normals.push_back(i < c.normals.size() ? c.normals[i] : Eigen::Vector3f::UnitZ());
    out.cloud.curvature.push_back(curvature);
  }
  if (as_patch) out.patches.push_back(idx);
}
}  // namespace

TEST_CASE("Coaxial pieces farther apart than max_gap_per_radius: one object when the gap is hidden, two when something lower is seen through it (seeded)") {
  for (int trial = 0; trial < 6; ++trial) {
    Rng rng(90 + static_cast<uint64_t>(trial));
    const double r = rng.uniform(0.012, 0.025), len = rng.uniform(0.04, 0.08), gap = r * rng.uniform(5.0, 10.0);
    const double phi = rng.uniform(0, kPi);
    const Eigen::Vector3d a(std::cos(phi), std::sin(phi), 0), across(-a.y(), a.x(), 0), c(0.01, -0.02, r);
    CAPTURE(trial, r, len, gap / r);
    // In the gap: nothing (a shadow), a part lying across above the tube, or the floor.
    for (const char* between : {"nothing", "occluder", "floor"}) {
      CAPTURE(between);
      PerceptionOutput out;
      for (const double sgn : {-1.0, 1.0})
        addPoints(out, cylinderPatch(rng, c + sgn * (len + gap) / 2 * a, sgn * a, r, len, 2000, 0.0001, 0), true, 0.05f);
      Cloud fill;
      const double z = std::string(between) == "floor" ? 0.0 : 2 * r + 0.015;
      if (std::string(between) != "nothing")
        for (int i = 0; i < 1500; ++i)
          fill.xyz.emplace_back((c + rng.uniform(-gap / 2, gap / 2) * a + rng.uniform(-2 * r, 2 * r) * across +
                                 Eigen::Vector3d(0, 0, z - r + rng.normal(0, 0.0001))).cast<float>());
      addPoints(out, fill, false, 0.0f);
      PerceptionInput in;
      in.viewpoint = Eigen::Vector3f(0, 0, 1);
      PerceptionConfig cfg;
      fitPatches(out, in, cfg);
      std::vector<Detection> tubes;
      for (const auto& d : out.detections)
        if (d.kind == DetectionKind::Cylinder && std::abs(d.radius_m - r) < 0.0015) tubes.push_back(d);
      if (std::string(between) == "floor") {
        CHECK(tubes.size() == 2);
      } else {
        REQUIRE(tubes.size() == 1);
        CHECK(tubes[0].pieces == 2);
        CHECK(tubes[0].length_m == Approx(2 * len + gap).margin(0.008));
        CHECK(tubes[0].length_seen_m == Approx(2 * len).margin(0.008));
      }
      // Without the hidden-gap rule the pieces stay two whatever lies between them.
      cfg.coaxial.max_hidden_gap_per_radius = cfg.coaxial.max_gap_per_radius;
      fitPatches(out, in, cfg);
      int n = 0;
      for (const auto& d : out.detections) n += d.kind == DetectionKind::Cylinder && std::abs(d.radius_m - r) < 0.0015 ? 1 : 0;
      CHECK(n == 2);
    }
  }
  // Pieces on an axis along the line of sight (one above the other) cannot be judged through
  // the gap: beyond max_gap_per_radius they stay two.
  Rng rng(97);
  const double r = 0.02, len = 0.04, gap = 6 * r;
  const Eigen::Vector3d a(std::sin(deg2rad(2.0)), 0, std::cos(deg2rad(2.0)));
  PerceptionOutput out;
  for (const double sgn : {-1.0, 1.0})
    addPoints(out, cylinderPatch(rng, Eigen::Vector3d(0, 0, 0.2) + sgn * (len + gap) / 2 * a, a, r, len, 2000, 0.0001, 0), true, 0.05f);
  PerceptionInput in;
  in.viewpoint = Eigen::Vector3f(0, 0, 1);
  PerceptionConfig cfg;
  cfg.coaxial.merge = false;
  fitPatches(out, in, cfg);
  int before = 0;
  for (const auto& d : out.detections) before += d.kind == DetectionKind::Cylinder && std::abs(d.radius_m - r) < 0.0015 ? 1 : 0;
  REQUIRE(before == 2);
  cfg.coaxial.merge = true;
  fitPatches(out, in, cfg);
  int after = 0;
  for (const auto& d : out.detections) after += d.kind == DetectionKind::Cylinder && std::abs(d.radius_m - r) < 0.0015 ? 1 : 0;
  CHECK(after == 2);
}

TEST_CASE("A standing can's top found twice is one detection, and a short side piece with a loose axis goes into it, tops apart stay apart (seeded)") {
  for (int trial = 0; trial < 4; ++trial) {
    Rng rng(110 + static_cast<uint64_t>(trial));
    const double R = rng.uniform(0.025, 0.04), H = rng.uniform(0.1, 0.16), tilt = deg2rad(rng.uniform(3.5, 4.5));
    CAPTURE(trial, R, H, rad2deg(tilt));
    auto disc = [&](const Eigen::Vector3d& centre, double radius) {
      Cloud c;
      for (int i = 0; i < 900; ++i) {
        const double rho = radius * std::sqrt(rng.uniform()), th = rng.uniform(0, 2 * kPi);
        c.xyz.emplace_back((centre + Eigen::Vector3d(rho * std::cos(th), rho * std::sin(th), rng.normal(0, 0.00005))).cast<float>());
      }
      return c;
    };
    PerceptionInput in;
    in.viewpoint = Eigen::Vector3f(0.4f, 0, 1.2f);
    PerceptionConfig cfg;
    cfg.top_face.require_rim = false;
    // The top twice (two patches on one circle, the second 0.5 mm higher) and the body's side
    // low down, 20 mm of it, fitted along an axis that leans by `tilt` about its middle.
    PerceptionOutput out;
    addPoints(out, disc({0, 0, H}, R), true, 0.0f);
    addPoints(out, disc({0, 0, H + 0.0005}, R), true, 0.0f);
    const Eigen::Vector3d lean(std::sin(tilt), 0.0, std::cos(tilt));
    Cloud side;
    const Eigen::Vector3d e1 = lean.unitOrthogonal(), e2 = lean.cross(e1);
    for (int i = 0; i < 2500; ++i) {
      const double t = rng.uniform(-0.01, 0.01), ph = rng.uniform(-1.2, 1.2);
      const Eigen::Vector3d radial = std::cos(ph) * e1 + std::sin(ph) * e2;
      side.xyz.emplace_back((Eigen::Vector3d(0, 0, 0.02) + t * lean + (R + rng.normal(0, 0.00005)) * radial).cast<float>());
      side.normals.emplace_back(radial.cast<float>());
    }
    addPoints(out, side, true, 0.05f);
    cfg.coaxial.merge = false;
    fitPatches(out, in, cfg);
    REQUIRE(out.detections.size() == 3);
    cfg.coaxial.merge = true;
    fitPatches(out, in, cfg);
    REQUIRE(out.detections.size() == 1);
    CHECK(out.detections[0].kind == DetectionKind::TopFace);
    CHECK(out.detections[0].centroid.z() == Approx(H).margin(0.001));
    // Two equal tops side by side (2 cm between them), and one 50 mm above the other (a can on a can), are two.
    for (const bool stacked : {false, true}) {
      CAPTURE(stacked);
      PerceptionOutput two;
      addPoints(two, disc({0, 0, H}, R), true, 0.0f);
      addPoints(two, stacked ? disc({0, 0, H + 0.05}, R) : disc({2 * R + 0.02, 0, H}, R), true, 0.0f);
      fitPatches(two, in, cfg);
      CHECK(two.detections.size() == 2);
    }
  }
}

namespace {
// The whole cloud as one patch, fitted (curvature set high: not a planar face).
PerceptionOutput fitWhole(const Cloud& c, const PerceptionConfig& cfg) {
  PerceptionOutput out;
  out.cloud = c;
  out.cloud.curvature.assign(c.size(), 0.05f);
  std::vector<int> idx(c.size());
  for (std::size_t i = 0; i < c.size(); ++i) idx[i] = static_cast<int>(i);
  out.patches = {idx};
  PerceptionInput in;
  in.viewpoint = Eigen::Vector3f(0, 0, 1);
  fitPatches(out, in, cfg);
  return out;
}
}  // namespace

TEST_CASE("Quality gate: a fit whose normals do not cross its axis is no cylinder") {
  Rng rng(5);
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX();
  for (double tilt_deg : {0.0, 8.0}) {
    CAPTURE(tilt_deg);
    Cloud c = cylinderPatch(rng, {0, 0, 0.03}, x, 0.03, 0.1, 3000, 0.0001, 0);
    // The points stay on the cylinder; their normals lean along the axis, as a cone's do.
    for (auto& n : c.normals)
      n = (n.cast<double>() * std::cos(deg2rad(tilt_deg)) + x * std::sin(deg2rad(tilt_deg))).normalized().cast<float>();
    PerceptionConfig cfg;
    cfg.estimator.normal_deg = 30;  // the fit itself still takes the leaning normals
    const PerceptionOutput out = fitWhole(c, cfg);
    REQUIRE(out.detections.size() == 1);
    const Detection& d = out.detections[0];
    CHECK(d.radius_m == Approx(0.03).margin(0.001));
    if (tilt_deg == 0) {
      CHECK(d.quality.axial_normal < 0.03);
      CHECK(d.graspable);
    } else {
      CHECK(d.quality.axial_normal == Approx(std::sin(deg2rad(tilt_deg))).margin(0.02));
      CHECK_FALSE(d.graspable);
      REQUIRE(d.refusal != nullptr);
      CHECK(std::string(d.refusal).find("cone") != std::string::npos);
    }
  }
}

TEST_CASE("Quality gate: a cylinder fitted along a cone's slope (a bottle's shoulder) is refused, cylinders are not, over generated ones") {
  Rng rng(808);
  const double max_taper = PerceptionConfig{}.quality.max_taper;
  // Cylinders of generated radius, length and noise: the section's radius is the same along
  // them, whatever their size.
  int cylinders = 0;
  for (int trial = 0; trial < 30; ++trial) {
    const double r = rng.uniform(0.012, 0.045), len = rng.uniform(0.05, 0.2), noise = rng.uniform(0.00005, 0.0003);
    const double yaw = rng.uniform(0, kPi);
    const Eigen::Vector3d a(std::cos(yaw), std::sin(yaw), 0);
    CAPTURE(trial, r, len, noise);
    const PerceptionOutput out = fitWhole(cylinderPatch(rng, {0, 0, r}, a, r, len, 3000, noise, 0), PerceptionConfig{});
    REQUIRE(out.detections.size() == 1);
    const Detection& d = out.detections[0];
    if (d.kind != DetectionKind::Cylinder) continue;
    ++cylinders;
    CHECK(d.quality.taper < max_taper);
    if (d.refusal) CHECK(std::string(d.refusal).find("radius changes") == std::string::npos);
  }
  CHECK(cylinders >= 28);
  // A bottle's shoulder: a cone from the body (r 25-35 mm) up to the neck, seen from above
  // and the side. Its normals cross its slope, so the axial-normal gate cannot tell; the
  // section's radius growing along the fitted axis does.
  int cones = 0, refused = 0;
  for (int trial = 0; trial < 12; ++trial) {
    const double R = rng.uniform(0.025, 0.035), half_angle = deg2rad(rng.uniform(35, 55)), h = rng.uniform(0.02, 0.035);
    const double rn = std::max(0.009, R - h * std::tan(half_angle));
    CAPTURE(trial, R, rad2deg(half_angle), h);
    Cloud c;
    const Eigen::Vector3d view_dir = Eigen::Vector3d(0.6, 0, 0.8).normalized();  // the side the scanner sees
    for (int i = 0; i < 3000; ++i) {
      const double z = rng.uniform(0, h), rad = R + (rn - R) * z / h;
      const double phi = rng.uniform(-1.3, 1.3);
      const Eigen::Vector3d radial(std::cos(phi), std::sin(phi), 0);
      Eigen::Vector3d n = (radial * std::cos(half_angle) + Eigen::Vector3d::UnitZ() * std::sin(half_angle)).normalized();
      if (n.dot(view_dir) < 0.2) continue;
      c.xyz.push_back((rad * radial + Eigen::Vector3d(0, 0, 0.2 + z) + n * rng.normal(0, 0.0001)).cast<float>());
      c.normals.push_back(n.cast<float>());
    }
    const PerceptionOutput out = fitWhole(c, PerceptionConfig{});
    for (const Detection& d : out.detections) {
      if (d.kind != DetectionKind::Cylinder) continue;
      ++cones;
      CHECK_FALSE(d.graspable);
      CHECK(d.quality.taper > max_taper);  // whichever gate refused it first
      refused += d.refusal && std::string(d.refusal).find("cone") != std::string::npos ? 1 : 0;
      INFO(d.refusal);
    }
  }
  CHECK(cones >= 6);
  CHECK(refused >= cones / 2);
}

#include <catch2/catch.hpp>
#include <opencv2/calib3d.hpp>
#include <vector>

#include "common/camera_model.h"
#include "common/rng.h"

namespace {
cell::CameraIntrinsics lensWithDistortion() {
  cell::CameraIntrinsics k;
  k.k1 = -0.12;
  k.k2 = 0.05;
  k.p1 = 0.001;
  k.p2 = -0.0015;
  k.k3 = -0.01;
  return k;
}
}  // namespace

TEST_CASE("Projection matches OpenCV's projectPoints with distortion") {
  const cell::CameraModel cam(lensWithDistortion());
  const auto& k = cam.intrinsics();
  cell::Rng rng(7);
  std::vector<cv::Point3d> pts;
  for (int i = 0; i < 200; ++i) {
    pts.emplace_back(rng.uniform(-0.3, 0.3), rng.uniform(-0.25, 0.25), rng.uniform(0.5, 1.5));
  }
  const cv::Matx33d kmat(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  const std::vector<double> dist{k.k1, k.k2, k.p1, k.p2, k.k3};
  std::vector<cv::Point2d> ref;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), kmat, dist, ref);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const auto uv = cam.project({pts[i].x, pts[i].y, pts[i].z});
    REQUIRE(uv.has_value());
    CHECK(uv->x() == Approx(ref[i].x).margin(1e-6));
    CHECK(uv->y() == Approx(ref[i].y).margin(1e-6));
  }
}

TEST_CASE("Back-projection inverts projection with distortion") {
  const cell::CameraModel cam(lensWithDistortion());
  double worst_px = 0;
  for (double u = 0; u < 2448; u += 97) {
    for (double v = 0; v < 2048; v += 89) {
      const Eigen::Vector3d ray = cam.backProject({u, v});
      const auto uv = cam.project(ray * 0.8);
      REQUIRE(uv.has_value());
      worst_px = std::max(worst_px, (*uv - Eigen::Vector2d(u, v)).norm());
    }
  }
  CHECK(worst_px < 1e-6);
}

TEST_CASE("Points behind the camera do not project") {
  const cell::CameraModel cam(cell::CameraIntrinsics{});
  CHECK_FALSE(cam.project({0, 0, -1}).has_value());
  CHECK_FALSE(cam.project({0.1, 0, 0}).has_value());
  const auto c = cam.project({0, 0, 1});
  REQUIRE(c.has_value());
  CHECK(c->x() == Approx(1223.5));
  CHECK(cam.inImage(*c));
  CHECK_FALSE(cam.inImage({2448, 10}));
}

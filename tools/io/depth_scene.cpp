#include "depth_scene.h"

#include <cmath>
#include <limits>

#include "common/rng.h"

namespace cell::io {

DepthScene renderDepthScene(const DepthSensorModel& m, std::vector<sim::SimObject> objects, uint64_t seed) {
  BinGeometry table;  // a "bin" far wider than the view and 1 mm deep: a table with no walls in sight
  table.T_B_bin = PoseConfig{{0, 0, 0}, {0, 0, 0}};
  table.inner_size_m = {3.0, 3.0};
  table.wall_height_m = 0.01;
  sim::World world(table, 0.6, 0.6);
  for (auto& o : objects) world.objects().push_back(o);
  DepthScene out;
  out.objects = std::move(objects);
  // Sensor: looking at the origin from distance_m, tilted about the world x axis.
  const double t = deg2rad(m.tilt_deg);
  const Eigen::Vector3d eye(0, -m.distance_m * std::sin(t), m.distance_m * std::cos(t));
  const Eigen::Vector3d z = (-eye).normalized();
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d y = z.cross(x).normalized();
  out.T_W_S.linear().col(0) = x;
  out.T_W_S.linear().col(1) = y;
  out.T_W_S.linear().col(2) = z;
  out.T_W_S.translation() = eye;
  Rng rng(seed);
  const int bw = (m.width + 7) / 8, bh = (m.height + 7) / 8;
  std::vector<double> blob(static_cast<std::size_t>(bw) * static_cast<std::size_t>(bh));
  const double shared = std::sqrt(m.correlated_share), own = std::sqrt(1.0 - m.correlated_share);
  for (double& b : blob) b = rng.normal(0.0, 1.0);
  out.cloud.resize(m.height, m.width);
  const double cx = (m.width - 1) / 2.0, cy = (m.height - 1) / 2.0;
  for (int v = 0; v < m.height; ++v) {
    for (int u = 0; u < m.width; ++u) {
      const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(m.width) + static_cast<std::size_t>(u);
      const Eigen::Vector3d d_S = Eigen::Vector3d((u - cx) / m.fx, (v - cy) / m.fx, 1.0).normalized();
      sim::Hit hit;
      if (!world.raycast(eye, out.T_W_S.linear() * d_S, 1e-6, 5.0, hit)) continue;
      if (rng.bernoulli(m.dropout)) continue;
      const double depth = hit.t * d_S.z();
      const double sigma = m.noise_m * (depth * depth) / (m.distance_m * m.distance_m);
      const double e = sigma * (shared * blob[static_cast<std::size_t>(v / 8) * static_cast<std::size_t>(bw) + static_cast<std::size_t>(u / 8)] +
                                own * rng.normal(0.0, 1.0));
      out.cloud.xyz[i] = ((hit.t + e) * d_S).cast<float>();
      out.cloud.intensity[i] = 500;
    }
  }
  return out;
}

}  // namespace cell::io

#include "drivers/sim/sim_sensors.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <thread>

namespace cell::sim {

SimScannerModel::SimScannerModel(const ScannerConfig& scanner, const SimConfig& sim)
    : sc_(scanner), sim_(sim) {
  const int n = sc_.points_per_profile;
  const double half = deg2rad(sc_.fan_angle_deg) / 2;
  beams_.reserve(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double th = -half + 2 * half * i / std::max(1, n - 1);
    beams_.emplace_back(std::sin(th), 0.0, std::cos(th));
  }
}

const MaterialConfig& SimScannerModel::material(Material m) const {
  switch (m) {
    case Material::DarkMatte: return sim_.dark_matte;
    case Material::WhiteGlossy: return sim_.white_glossy;
    case Material::Transparent: return sim_.transparent;
    case Material::Metal: return sim_.metal;
  }
  return sim_.dark_matte;
}

void SimScannerModel::render(const World& world, const Pose& T_B_L, Rng& rng, Profile& out,
                             std::vector<int>* hit_objects) const {
  const std::size_t n = beams_.size();
  out.resize(n);
  if (hit_objects) hit_objects->assign(n, -3);
  const Eigen::Vector3d o = T_B_L.translation();
  const Eigen::Matrix3d R = T_B_L.linear();
  const Eigen::Vector3d receiver = T_B_L * Eigen::Vector3d(0, sc_.baseline_m, 0);
  const Eigen::Vector3d plane_n = R.col(1);
  // Only objects whose bounding sphere meets the laser plane can be hit by a beam; the
  // receiver rays leave the plane, so they are tested against every object.
  std::vector<int> in_plane;
  for (int i = 0; i < static_cast<int>(world.objects().size()); ++i) {
    const SimObject& obj = world.objects()[i];
    if (obj.present && std::abs(plane_n.dot(obj.T_B_O.translation() - o)) < obj.boundingRadius()) {
      in_plane.push_back(i);
    }
  }
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = R * beams_[i];
    const double cos_th = beams_[i].z();
    const double t_max = sc_.z_max_m / cos_th;
    const double t_min = sc_.z_min_m / cos_th;
    out.valid[i] = 0;
    out.x_m[i] = nan;
    out.z_m[i] = nan;
    out.intensity[i] = 0;
    Hit hit;
    int skip = -1;
    bool have = world.raycast(o, d, 1e-6, t_max, hit, -1, &in_plane);
    double extra_noise = 1.0;
    if (have && hit.object >= 0) {
      const MaterialConfig& mat = material(world.objects()[hit.object].material);
      if (mat.pass_through > 0 && rng.bernoulli(mat.pass_through)) {
        // Transparent wall: the beam goes through and may return from what lies behind.
        skip = hit.object;
        extra_noise = mat.noise_scale;
        have = world.raycast(o, d, 1e-6, t_max, hit, skip, &in_plane);
      }
    }
    if (!have || hit.t < t_min) continue;
    // Receiver occlusion: the spot must be visible from the receiver.
    const Eigen::Vector3d to_rx = receiver - hit.p;
    const double rx_dist = to_rx.norm();
    Hit block;
    if (world.raycast(hit.p + hit.n * 1e-6, to_rx / rx_dist, 1e-6, rx_dist - 1e-6, block, skip)) continue;
    const double cos_i = std::clamp(-hit.n.dot(d), 0.0, 1.0);
    double dropout = sim_.dark_matte.dropout * 0.3;  // floor and walls: bright, few drop-outs
    double grazing = 0.3;
    double noise_scale = extra_noise;
    double spurious = 0.0;
    if (hit.object >= 0) {
      const MaterialConfig& mat = material(world.objects()[hit.object].material);
      dropout = mat.dropout;
      grazing = mat.grazing_dropout;
      noise_scale *= mat.noise_scale;
      spurious = mat.spurious;
    }
    const double g = 1.0 - cos_i;
    if (rng.bernoulli(dropout + grazing * g * g * g)) continue;
    double t = hit.t + rng.normal(0.0, sim_.range_noise_m * noise_scale);
    if (rng.bernoulli(spurious + sim_.outlier_fraction)) {
      t = rng.uniform(t_min, t_max);  // multi-path / speckle outlier along the beam
    }
    out.valid[i] = 1;
    if (hit_objects) (*hit_objects)[i] = hit.object;
    out.x_m[i] = static_cast<float>(t * beams_[i].x());
    out.z_m[i] = static_cast<float>(t * beams_[i].z());
    out.intensity[i] = static_cast<uint16_t>(std::clamp(1023.0 * hit.albedo * cos_i, 1.0, 1023.0));
  }
}

SimCameraModel::SimCameraModel(const CameraIntrinsics& k, const SimConfig& sim) : model_(k), sim_(sim) {
  rays_C_.resize(static_cast<std::size_t>(k.width) * static_cast<std::size_t>(k.height));
  for (int v = 0; v < k.height; ++v) {
    for (int u = 0; u < k.width; ++u) {
      rays_C_[static_cast<std::size_t>(v) * k.width + u] =
          model_.backProject({u, v}).normalized().cast<float>();
    }
  }
}

void SimCameraModel::render(const World& world, const Pose& T_B_C, Rng& rng, Image& out) const {
  const auto& k = model_.intrinsics();
  out.resize(k.width, k.height);
  constexpr int kTile = 32;
  const int tiles_x = (k.width + kTile - 1) / kTile;
  const int tiles_y = (k.height + kTile - 1) / kTile;
  // Candidate objects per tile from each object's projected bounding sphere.
  std::vector<std::vector<int>> tiles(static_cast<std::size_t>(tiles_x * tiles_y));
  const Pose T_C_B = T_B_C.inverse();
  for (int i = 0; i < static_cast<int>(world.objects().size()); ++i) {
    const SimObject& obj = world.objects()[i];
    if (!obj.present) continue;
    const Eigen::Vector3d c = T_C_B * obj.T_B_O.translation();
    const double br = obj.boundingRadius();
    int u0 = 0, u1 = k.width - 1, v0 = 0, v1 = k.height - 1;
    if (c.z() > br * 1.05) {
      const auto uv = model_.project(c);
      if (!uv) continue;
      const double r_px = 1.3 * k.fx * br / (c.z() - br) + 8;
      u0 = std::max(0, static_cast<int>(uv->x() - r_px));
      u1 = std::min(k.width - 1, static_cast<int>(uv->x() + r_px));
      v0 = std::max(0, static_cast<int>(uv->y() - r_px));
      v1 = std::min(k.height - 1, static_cast<int>(uv->y() + r_px));
      if (u0 > u1 || v0 > v1) continue;
    }
    for (int ty = v0 / kTile; ty <= v1 / kTile; ++ty)
      for (int tx = u0 / kTile; tx <= u1 / kTile; ++tx) tiles[ty * tiles_x + tx].push_back(i);
  }
  const double brightness = std::max(0.1, 1.0 + rng.normal(0.0, sim_.illumination_change));
  const uint64_t frame_seed = rng.engine()();
  const Eigen::Matrix3d R = T_B_C.linear();
  const Eigen::Vector3d o = T_B_C.translation();
  auto render_rows = [&](int row_begin, int row_end) {
    for (int v = row_begin; v < row_end; ++v) {
      Rng row_rng(frame_seed ^ (0x9E3779B97F4A7C15ull * static_cast<uint64_t>(v + 1)));
      for (int u = 0; u < k.width; ++u) {
        const std::size_t idx = static_cast<std::size_t>(v) * k.width + u;
        const Eigen::Vector3d d = R * rays_C_[idx].cast<double>();
        Hit hit;
        double level = 0.0;
        if (world.raycast(o, d, 1e-6, 20.0, hit, -1, &tiles[(v / kTile) * tiles_x + u / kTile])) {
          const double cos_i = std::max(0.0, -hit.n.dot(d));
          level = 255.0 * brightness * hit.albedo * (0.25 + 0.75 * cos_i);
        }
        level += row_rng.normal(0.0, sim_.camera_noise);
        out.data[idx] = static_cast<uint8_t>(std::clamp(std::lround(level), 0L, 255L));
      }
    }
  };
  const int half = k.height / 2;
  std::thread worker(render_rows, half, k.height);
  render_rows(0, half);
  worker.join();
}

}  // namespace cell::sim

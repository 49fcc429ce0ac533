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

namespace {

constexpr double kGhostBand = 0.06;  // [m] spots farther from a wall than this leave no visible mirror image

}  // namespace

bool SimScannerModel::wallGhost(const World& world, const Pose& T_B_L, const Eigen::Vector3d& receiver,
                                const Eigen::Vector3d& spot, Eigen::Vector3d& ghost_L) const {
  // The receiver may see the spot's mirror image in a wall's inner face; it triangulates that
  // image as if it lay in the laser plane, where the ray to it crosses the plane.
  const Pose T_bin_B = world.T_B_bin().inverse();
  const Eigen::Vector3d s = T_bin_B * spot;
  const Eigen::Vector3d rx = T_bin_B * receiver;
  const Eigen::Vector3d o = T_bin_B * T_B_L.translation();
  const Eigen::Vector3d plane_n = T_bin_B.linear() * T_B_L.linear().col(1);
  const double half[2] = {world.bin().inner_size_m[0] / 2, world.bin().inner_size_m[1] / 2};
  for (int axis = 0; axis < 2; ++axis) {
    for (double side : {-1.0, 1.0}) {
      const double ds = half[axis] - side * s[axis];  // spot to the face, inside the bin
      if (ds <= 0 || ds > kGhostBand) continue;
      Eigen::Vector3d image = s;
      image[axis] = side * half[axis] + side * ds;
      const Eigen::Vector3d ray = image - rx;
      if (std::abs(ray[axis]) < 1e-12) continue;
      const double u = (side * half[axis] - rx[axis]) / ray[axis];
      const Eigen::Vector3d m = rx + u * ray;  // where the receiver's ray meets the face
      const int other = 1 - axis;
      if (u <= 0 || u >= 1 || m.z() < 0 || m.z() > world.bin().wall_height_m || std::abs(m[other]) > half[other]) continue;
      const double den = plane_n.dot(ray);
      if (std::abs(den) < 1e-9) continue;
      const Eigen::Vector3d g_bin = rx + ray * (plane_n.dot(o - rx) / den);
      ghost_L = T_B_L.inverse() * (world.T_B_bin() * g_bin);
      if (ghost_L.z() > sc_.z_min_m && ghost_L.z() < sc_.z_max_m) return true;
    }
  }
  return false;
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
  const SimRealism& re = sim_.realism;
  const double z_mid = 0.5 * (sc_.z_min_m + sc_.z_max_m);
  // The receiver's field of view may be narrower than the fan: its ends return nothing.
  const double seen_sin = std::sin(std::max(0.0, deg2rad(sc_.fan_angle_deg / 2 - re.fan_edge_deg)));
  auto visible_from_receiver = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& n_p, int skip_obj) {
    const Eigen::Vector3d to_rx = receiver - p;
    const double dist = to_rx.norm();
    Hit block;
    return !world.raycast(p + n_p * 1e-6, to_rx / dist, 1e-6, dist - 1e-6, block, skip_obj);
  };
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = R * beams_[i];
    const double cos_th = beams_[i].z();
    const double t_max = sc_.z_max_m / cos_th;
    const double t_min = sc_.z_min_m / cos_th;
    out.valid[i] = 0;
    out.x_m[i] = nan;
    out.z_m[i] = nan;
    out.intensity[i] = 0;
    if (re.fan_edge_deg > 0 && std::abs(beams_[i].x()) > seen_sin + 1e-12) continue;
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
    if (!visible_from_receiver(hit.p, hit.n, skip)) continue;
    if (re.wall_ghost > 0 && hit.object != -2) {
      Eigen::Vector3d g;
      if (wallGhost(world, T_B_L, receiver, hit.p, g) && rng.bernoulli(re.wall_ghost)) {
        out.valid[i] = 1;
        if (hit_objects) (*hit_objects)[i] = -4;
        out.x_m[i] = static_cast<float>(g.x());
        out.z_m[i] = static_cast<float>(g.z() + rng.normal(0.0, sim_.range_noise_m));
        out.intensity[i] = static_cast<uint16_t>(std::clamp(300.0 * hit.albedo, 1.0, 1023.0));
        continue;
      }
    }
    const double cos_i = std::clamp(-hit.n.dot(d), 0.0, 1.0);
    double dropout = sim_.dark_matte.dropout * 0.3;  // floor and walls: bright, few drop-outs
    double grazing = 0.3;
    double noise_scale = extra_noise;
    double spurious = 0.0;
    double range_error = 0.0;
    if (hit.object >= 0) {
      const Material m = world.objects()[hit.object].material;
      const MaterialConfig& mat = material(m);
      dropout = mat.dropout;
      grazing = mat.grazing_dropout;
      noise_scale *= mat.noise_scale;
      spurious = mat.spurious;
      if (m == Material::DarkMatte) dropout += re.dark_dropout;
      if ((m == Material::Metal || m == Material::WhiteGlossy) && re.glint > 0) {
        // Near the mirror direction the receiver saturates: no peak, or a shifted one.
        const Eigen::Vector3d mirror = d - 2 * d.dot(hit.n) * hit.n;
        const double cos_g = mirror.dot((receiver - hit.p).normalized());
        if (cos_g > std::cos(deg2rad(re.glint_deg)) && rng.bernoulli(re.glint)) {
          if (rng.bernoulli(0.5)) continue;
          range_error = rng.uniform(-0.002, 0.002);
        }
      }
    }
    const double g = 1.0 - cos_i;
    const double incidence = std::acos(cos_i) / (kPi / 2);
    if (rng.bernoulli(dropout + grazing * g * g * g + re.incidence_dropout * incidence * incidence)) continue;
    const double z = hit.t * cos_th;
    const double sigma = sim_.range_noise_m * noise_scale *
                         (re.noise_exponent > 0 ? std::pow(z / z_mid, re.noise_exponent) : 1.0);
    double t = hit.t + range_error + rng.normal(0.0, sigma);
    if (rng.bernoulli(spurious + sim_.outlier_fraction)) {
      t = rng.uniform(t_min, t_max);  // multi-path / speckle outlier along the beam
    }
    out.valid[i] = 1;
    if (hit_objects) (*hit_objects)[i] = hit.object;
    out.x_m[i] = static_cast<float>(t * beams_[i].x());
    out.z_m[i] = static_cast<float>(t * beams_[i].z());
    out.intensity[i] = static_cast<uint16_t>(std::clamp(1023.0 * hit.albedo * cos_i, 1.0, 1023.0));
  }
  if (re.mixed_pixels > 0) {
    // Mixed pixels: a spot on a depth edge lies partly on both surfaces; its peak comes from
    // in between. One of the two points beside each edge is moved along its beam.
    for (std::size_t i = 0; i + 1 < n; ++i) {
      if (!out.valid[i] || !out.valid[i + 1]) continue;
      const double ti = std::hypot(out.x_m[i], out.z_m[i]);
      const double tj = std::hypot(out.x_m[i + 1], out.z_m[i + 1]);
      if (std::abs(ti - tj) < 0.002 || !rng.bernoulli(re.mixed_pixels)) continue;
      const std::size_t k = rng.bernoulli(0.5) ? i : i + 1;
      const double t_mix = ti + rng.uniform(0.1, 0.9) * (tj - ti);
      out.x_m[k] = static_cast<float>(t_mix * beams_[k].x());
      out.z_m[k] = static_cast<float>(t_mix * beams_[k].z());
      ++i;  // the pair is done
    }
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
        if (world.raycast(o, d, 1e-6, 20.0, hit, -1, &tiles[(v / kTile) * tiles_x + u / kTile], 1.0 / k.fx)) {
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

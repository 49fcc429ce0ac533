// bench-accuracy: the published experiments on seeded simulated data, for the estimators
// msac, ransac, deterministic and pcl. Prints JSON; --plots writes error-vs-outlier figures.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>

#include "controller/config_loader.h"
#include "drivers/sim/grasp.h"
#include "io/depth_scene.h"
#include "io/plot.h"
#include "io/sim_scan.h"
#include "io/synthetic_patch.h"
#include "common/cli.h"
#include "io/output_path.h"
#include "perception/cylinder.h"
#include "perception/patch.h"
#include "perception/pipeline.h"
#include "perception/preprocess.h"

using namespace cell;
using perception::Cloud;

namespace {

const char* kMethods[] = {"msac", "ransac", "deterministic", "pcl"};

nlohmann::json medianErrors(const std::vector<io::FitErrors>& v) {
  std::vector<double> c, a, r;
  for (const auto& e : v) {
    c.push_back(e.centroid_mm);
    a.push_back(e.axis_deg);
    r.push_back(e.radius_mm);
  }
  return {{"centroid_mm", io::median(c)}, {"axis_deg", io::median(a)}, {"radius_mm", io::median(r)}};
}

// The object a detection belongs to: the nearest surface to its centroid.
int nearestObject(const sim::World& w, const Eigen::Vector3d& p, double* dist) {
  int best = -1;
  double bd = 1e9;
  for (int i = 0; i < static_cast<int>(w.objects().size()); ++i) {
    if (!w.objects()[i].present) continue;
    const double d = std::abs(w.objects()[i].surfaceDistance(p));
    if (d < bd) {
      bd = d;
      best = i;
    }
  }
  if (dist) *dist = bd;
  return best;
}

struct BinStats {
  int graspable = 0, accepted = 0, full_ok = 0;
};

BinStats pickAccuracy(const CellConfig& base, const std::string& mix, int seeds, uint64_t seed0, bool verbose) {
  BinStats st;
  for (int s = 0; s < seeds; ++s) {
    CellConfig cfg = base;
    cfg.sim.mix = mix;
    cfg.perception.region_profile = mix == "pellets" ? "pellets" : "general";
    sim::SimCell cell(cfg.bin, cfg.frames, cfg.camera, cfg.scanner, cfg.sim);
    cell.generate(seed0 + static_cast<uint64_t>(s));
    Rng rng(seed0 * 31 + static_cast<uint64_t>(s));
    const auto scan = io::simulateScan(cell, cfg, rng);
    Image img;
    io::simulateImage(cell, cfg, rng, img);
    const CameraModel cam(cfg.camera.intrinsics.k);
    perception::PerceptionInput in;
    in.cloud = &scan.cloud;
    in.bin = &cfg.bin;
    in.viewpoint = (cfg.bin.T_B_bin.pose() * Eigen::Vector3d(0, 0, 1)).cast<float>();
    in.image = {img.width, img.height, img.data.data()};
    in.camera = &cam;
    in.T_B_C = cfg.camera.view_pose.pose() * cfg.frames.T_E_C.pose();
    const auto out = perception::perceive(in, cfg.perception);
    for (const auto& d : out.detections) {
      if (!d.graspable) continue;
      ++st.graspable;
      const auto g = sim::evaluateGrasp(cell.world(), d.T_B_T, sim::GripperGeometry{}, cfg.sim);
      const bool pose_ok = g.result != sim::GraspResult::NoObject && g.result != sim::GraspResult::PositionOff &&
                           g.result != sim::GraspResult::AngleOff;
      st.accepted += pose_ok ? 1 : 0;
      if (verbose && !pose_ok) {
        double dist = 0;
        const int obj = nearestObject(cell.world(), d.centroid, &dist);
        const auto& o = cell.world().objects()[static_cast<std::size_t>(std::max(0, obj))];
        std::cerr << mix << " seed " << seed0 + static_cast<uint64_t>(s) << ": " << toString(d.kind) << " " << sim::toString(g.result)
                  << " dist_mm " << g.distance_m * 1e3 << " angle " << g.angle_deg << " r_est " << d.radius_m * 1e3
                  << " len " << d.length_m * 1e3 << " inl " << d.inliers << " | nearest " << sim::toString(o.kind) << "/"
                  << sim::toString(o.material) << " r " << o.radius * 1e3 << " L " << o.length * 1e3
                  << " axis_z " << o.axis().z() << " centroid " << d.centroid.transpose() << "\n";
      }
      st.full_ok += g.result == sim::GraspResult::Ok ? 1 : 0;
    }
  }
  return st;
}


// Other sensors: stereo / time-of-flight clouds of objects on a table at 0.5-1 m with
// millimetre noise, in the sensor's frame, through the same configuration as the bin scans.
struct DepthStats {
  int lying = 0, lying_found = 0, standing = 0, standing_found = 0, graspable = 0, graspable_ok = 0;
  std::vector<double> radius_err_mm, axis_err_deg;
  std::vector<nlohmann::json> scales;
};

void depthSensorScenes(const CellConfig& cfg, uint64_t seed, int scenes, bool verbose, DepthStats& st) {
  const double distances[3] = {0.5, 0.7, 1.0};
  for (int s = 0; s < scenes; ++s) {
    Rng rng(seed * 613 + static_cast<uint64_t>(s));
    io::DepthSensorModel m;
    m.distance_m = distances[s % 3];
    m.noise_m = rng.uniform(0.0008, 0.002);
    m.tilt_deg = rng.uniform(15.0, 35.0);
    std::vector<sim::SimObject> objs;
    // A standing can and a lying cylinder, apart from each other.
    const double rs = rng.uniform(0.025, 0.04), hs = rng.uniform(0.09, 0.13);
    sim::SimObject stand = sim::SimObject::cylinder(0, sim::ObjectKind::Can, sim::Material::DarkMatte, rs, hs);
    stand.T_B_O = Eigen::Translation3d(rng.uniform(-0.08, -0.04), rng.uniform(-0.03, 0.03), hs / 2) * Eigen::Isometry3d::Identity();
    const double rl = rng.uniform(0.025, 0.04), ll = rng.uniform(0.12, 0.18);
    sim::SimObject lie = sim::SimObject::cylinder(1, sim::ObjectKind::Tube, sim::Material::DarkMatte, rl, ll);
    const double yaw = rng.uniform(-0.6, 0.6);
    lie.T_B_O = Eigen::Translation3d(rng.uniform(0.05, 0.1), rng.uniform(-0.03, 0.03), rl) *
                Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitY());
    objs.push_back(stand);
    objs.push_back(lie);
    const io::DepthScene scene = io::renderDepthScene(m, objs, seed * 97 + static_cast<uint64_t>(s));
    perception::PerceptionInput in;
    in.cloud = &scene.cloud;
    in.viewpoint = Eigen::Vector3f::Zero();
    const auto out = perception::perceive(in, cfg.perception);
    st.scales.push_back({{"distance_m", m.distance_m}, {"noise_mm", m.noise_m * 1e3}, {"voxel_mm", out.scale.voxel_m * 1e3},
                         {"spacing_mm", out.scale.spacing_m * 1e3}, {"measured_noise_mm", out.scale.noise_m * 1e3}});
    bool found[2] = {false, false};
    for (const auto& d : out.detections) {
      // Detections back in the table frame.
      const Eigen::Vector3d c = scene.T_W_S * d.centroid;
      const Eigen::Vector3d a = scene.T_W_S.linear() * d.axis;
      bool ok = false;
      for (int k = 0; k < 2; ++k) {
        const auto& o = objs[static_cast<std::size_t>(k)];
        const double surf = std::abs(o.surfaceDistance(c));
        const double ang = rad2deg(std::acos(std::min(1.0, std::abs(a.dot(o.axis())))));
        const double dr = std::abs(d.radius_m - o.radius);
        bool match = false;
        if (d.kind == perception::DetectionKind::Cylinder) match = surf < 0.003 && ang < 5.0 && dr < 0.002;
        else match = k == 0 && (c - o.T_B_O * Eigen::Vector3d(0, 0, o.length / 2)).norm() < 0.005 + o.radius && ang < 5.0 && dr < 0.002;
        if (verbose)
          std::cerr << "depth scene " << s << " d " << m.distance_m << ": " << toString(d.kind) << " r " << d.radius_m * 1e3
                    << " vs obj " << k << " r " << o.radius * 1e3 << " surf_mm " << surf * 1e3 << " ang " << ang
                    << " graspable " << d.graspable << " arc " << d.quality.arc_deg << " inl " << d.quality.inlier_ratio
                    << " rms " << d.quality.rms_m * 1e3 << " plane " << d.quality.plane_rms_m * 1e3
                    << (d.refusal ? d.refusal : "") << (match ? " MATCH" : "") << "\n";
        if (match) {
          ok = true;
          if (!found[k]) {
            st.radius_err_mm.push_back(dr * 1e3);
            st.axis_err_deg.push_back(ang);
          }
          found[k] = true;
        }
      }
      if (d.graspable) {
        ++st.graspable;
        st.graspable_ok += ok ? 1 : 0;
      }
    }
    ++st.standing;
    ++st.lying;
    st.standing_found += found[0] ? 1 : 0;
    st.lying_found += found[1] ? 1 : 0;
  }
}


// The realistic experiment: mixed bins with the scanner's and the objects' realism on
// (sim.realism = harsh), each bin's share of standing objects, scored against the truth.
struct ClassStats {
  int graspable = 0, graspable_ok = 0, graspable_first = 0, visible = 0, recalled = 0;
  nlohmann::json json() const {
    auto rate = [](int a, int b) { return b ? static_cast<double>(a) / b : 0.0; };
    return {{"pick_accuracy", rate(graspable_ok, graspable)}, {"precision", rate(graspable_first, graspable)},
            {"recall", rate(recalled, visible)}, {"graspable_detections", graspable}, {"visible", visible}};
  }
  void add(const ClassStats& o) {
    graspable += o.graspable;
    graspable_ok += o.graspable_ok;
    graspable_first += o.graspable_first;
    visible += o.visible;
    recalled += o.recalled;
  }
};

struct RealisticStats {
  ClassStats lying, standing;
  int detections = 0, extra = 0, bins = 0, standing_objects = 0, objects = 0;
  std::vector<double> rim60_radius_mm, rim60_signed_mm, rim60_centre_mm, rim60_coverage;
  std::map<std::string, int> wrong;  ///< why graspable detections were wrong
  nlohmann::json json() const {
    ClassStats all = lying;
    all.add(standing);
    nlohmann::json j = all.json();
    j["lying"] = lying.json();
    j["standing"] = standing.json();
    j["standing_rim60"] = {{"radius_err_mm_median", io::median(rim60_radius_mm)},
                           {"radius_bias_mm_median", io::median(rim60_signed_mm)},
                           {"centre_err_mm_median", io::median(rim60_centre_mm)},
                           {"found", static_cast<int>(rim60_radius_mm.size())}};
    j["detections"] = detections;
    j["extra_detections"] = extra;
    j["bins"] = bins;
    j["standing_share"] = objects ? static_cast<double>(standing_objects) / objects : 0.0;
    j["wrong"] = wrong;
    return j;
  }
};

bool isStanding(const sim::SimObject& o) { return std::abs(o.axis().z()) > 0.9; }

// The fraction of a standing object's top rim that the scan saw: 72 sectors of the ring
// [r - 2.5 mm, r + 1 mm] within 1.5 mm of the top plane, each with a point or not.
double rimCoverage(const sim::SimObject& o, const perception::OrganizedCloud& cloud) {
  const Eigen::Vector3d a = o.axis().z() > 0 ? o.axis() : Eigen::Vector3d(-o.axis());
  const Eigen::Vector3d top = o.T_B_O.translation() + a * (o.length / 2);
  const Eigen::Vector3d u = a.unitOrthogonal(), v = a.cross(u);
  std::array<bool, 72> seen{};
  for (std::size_t i = 0; i < cloud.xyz.size(); ++i) {
    const Eigen::Vector3d q = cloud.xyz[i].cast<double>() - top;
    if (!q.allFinite() || std::abs(q.dot(a)) > 0.0015) continue;
    const double x = q.dot(u), y = q.dot(v), rho = std::hypot(x, y);
    if (rho < o.radius - 0.0025 || rho > o.radius + 0.001) continue;
    seen[static_cast<std::size_t>(std::clamp(static_cast<int>((std::atan2(y, x) + kPi) / (2 * kPi) * 72), 0, 71))] = true;
  }
  return static_cast<double>(std::count(seen.begin(), seen.end(), true)) / 72.0;
}

// A top face's truth: the height of the object's flat face (facing along the axis towards
// `p`'s side) nearest to p, and the top's radius there: the outline seen along the axis within
// 3 mm of that face. A can's lid is inside its rim: the rim is the top's circle; a chamfered
// pellet's top is its full radius; a standing bottle's top is its cap; an open tube's is its
// ring (with nothing at its centre).
struct TopTruth {
  double z = 0, radius = 0;
};
TopTruth topTruth(const sim::SimObject& o, const Eigen::Vector3d& p_O) {
  const double up = p_O.z() >= 0 ? 1.0 : -1.0;
  const std::size_t n = o.outline.size();
  TopTruth t{up * o.length / 2, 0.0};
  double best_dz = 1e9;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& a = o.outline[i];
    const Eigen::Vector2d& b = o.outline[(i + 1) % n];
    if (std::abs(a.y() - b.y()) > 1e-12 || (b.x() - a.x()) * up > 0) continue;  // flat and facing `up`
    if (std::abs(a.y() - p_O.z()) < best_dz) {
      best_dz = std::abs(a.y() - p_O.z());
      t.z = a.y();
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& a = o.outline[i];
    const Eigen::Vector2d& b = o.outline[(i + 1) % n];
    for (double f : {0.0, 1.0, 0.25, 0.5, 0.75}) {
      const Eigen::Vector2d q = a + f * (b - a);
      if (std::abs(q.y() - t.z) <= 0.003) t.radius = std::max(t.radius, q.x());
    }
  }
  if (t.radius <= 0) t.radius = o.radius;
  return t;
}
double faceRadius(const sim::SimObject& o, const Eigen::Vector3d& p_B) { return topTruth(o, o.T_B_O.inverse() * p_B).radius; }

// Does detection d describe object o? Axis within 5 deg; a cylinder: centroid within 3 mm of
// the surface, radius within 1.5 mm of the body's (a bottle: the body, not the neck); a top
// face: centre within 3 mm of the top's centre (across the axis and in height), radius within
// 1.5 mm of the top's.
bool describes(const perception::Detection& d, const sim::SimObject& o, std::string* why) {
  const double ang = rad2deg(std::acos(std::min(1.0, std::abs(d.axis.dot(o.axis())))));
  double off = 0, dr = 0;
  if (d.kind == perception::DetectionKind::TopFace) {
    const Eigen::Vector3d p = o.T_B_O.inverse() * d.centroid;
    const TopTruth t = topTruth(o, p);
    off = std::max(std::hypot(p.x(), p.y()), std::abs(p.z() - t.z));
    dr = std::abs(d.radius_m - t.radius);
  } else {
    off = std::abs(o.surfaceDistance(d.centroid));
    dr = std::abs(d.radius_m - o.radius);
  }
  if (why) *why = off >= 0.003 ? "centroid" : ang >= 5.0 ? "axis" : dr >= 0.0015 ? "radius" : "";
  return off < 0.003 && ang < 5.0 && dr < 0.0015;
}

// The object a detection is scored against: the nearest one it describes (a lid's centre
// under a part lying across it is as near the part as the lid; an open tube's ring has its
// centre in the air, nearer a part lying across the end than the tube's wall), else the
// nearest.
int scoredObject(const sim::World& w, const perception::Detection& d, double* dist) {
  const int nearest = nearestObject(w, d.centroid, dist);
  int best = -1;
  double bd = std::numeric_limits<double>::infinity();
  for (int i = 0; i < static_cast<int>(w.objects().size()); ++i) {
    const sim::SimObject& o = w.objects()[static_cast<std::size_t>(i)];
    if (!o.present) continue;
    const double di = std::abs(o.surfaceDistance(d.centroid));
    if (di < bd && describes(d, o, nullptr)) {
      bd = di;
      best = i;
    }
  }
  if (best < 0 || best == nearest) return nearest;
  if (dist) *dist = bd;
  return best;
}

void scoreBin(const sim::World& w, const SimConfig& sim_cfg, const perception::OrganizedCloud& cloud, const std::vector<int>& hits,
              const perception::PerceptionOutput& out, RealisticStats& st, bool verbose, uint64_t seed) {
  const auto& objs = w.objects();
  std::vector<int> correct_any(objs.size(), 0), correct_graspable(objs.size(), 0);
  std::vector<const perception::Detection*> first_graspable(objs.size(), nullptr);
  ++st.bins;
  if (verbose) std::cerr << "scale seed " << seed << " voxel " << out.scale.voxel_m * 1e3 << " normal_r " << out.scale.normal_radius_m * 1e3 << " noise " << out.scale.noise_m * 1e3 << " spacing " << out.scale.spacing_m * 1e3 << "\n";
  for (const auto& d : out.detections) {
    ++st.detections;
    double dist = 0;
    const int k = scoredObject(w, d, &dist);
    if (k < 0) continue;
    const sim::SimObject& o = objs[static_cast<std::size_t>(k)];
    std::string why;
    const bool ok = describes(d, o, &why);
    ClassStats& cs = isStanding(o) ? st.standing : st.lying;
    if (ok && correct_any[static_cast<std::size_t>(k)]++) ++st.extra;
    if (!d.graspable) continue;
    // A graspable detection must also put the cup on the object (an open tube's ring would not).
    const auto g = sim::evaluateGrasp(w, d.T_B_T, sim::GripperGeometry{}, sim_cfg);
    if (ok && (g.result == sim::GraspResult::NoObject || g.result == sim::GraspResult::PositionOff ||
               g.result == sim::GraspResult::AngleOff))
      why = std::string("grasp ") + sim::toString(g.result);
    const bool correct = why.empty();
    if (verbose && d.kind == perception::DetectionKind::Cylinder)
      std::cerr << "cylq " << (correct ? "ok" : "wrong") << " inl " << d.quality.inlier_ratio << " arc " << d.quality.arc_deg
                << " rms/noise " << d.quality.rms_m / std::max(1e-9, out.scale.noise_m) << " plane/rms "
                << d.quality.plane_rms_m / std::max(1e-9, d.quality.rms_m) << " axial " << d.quality.axial_normal << " r " << d.radius_m * 1e3 << " " << sim::toString(o.kind) << " axz " << std::abs(d.axis.z()) << " apz " << d.approach_normal.z() << " inl_n " << d.inliers << " len " << d.length_m * 1e3 << " taper " << d.quality.taper << "\n";
    ++cs.graspable;
    if (correct) {
      ++cs.graspable_ok;
      if (correct_graspable[static_cast<std::size_t>(k)]++ == 0) {
        ++cs.graspable_first;
        first_graspable[static_cast<std::size_t>(k)] = &d;
      } else if (verbose) {
        const perception::Detection& f = *first_graspable[static_cast<std::size_t>(k)];
        std::cerr << "realistic seed " << seed << ": " << toString(d.kind) << " another graspable detection of "
                  << sim::toString(o.kind) << "/" << sim::toString(o.material) << " r " << o.radius * 1e3 << " L " << o.length * 1e3
                  << " axis_z " << o.axis().z() << " (r " << d.radius_m * 1e3 << ", length " << d.length_m * 1e3 << " at "
                  << d.centroid.transpose() << ", " << d.pieces << " pieces; the first: " << toString(f.kind) << " r "
                  << f.radius_m * 1e3 << ", length " << f.length_m * 1e3 << " at " << f.centroid.transpose() << ", axis "
                  << f.axis.transpose() << " vs " << d.axis.transpose() << ")\n";
      }
    } else {
      ++st.wrong[std::string(toString(d.kind)) + " " + sim::toString(o.kind) + " " + why];
      if (verbose)
        std::cerr << "realistic seed " << seed << ": " << toString(d.kind) << " wrong (" << why << ") r "
                  << d.radius_m * 1e3 << " vs " << sim::toString(o.kind) << "/" << sim::toString(o.material)
                  << " r " << o.radius * 1e3 << " face r " << faceRadius(o, d.centroid) * 1e3 << " L " << o.length * 1e3 << " axis_z " << o.axis().z()
                  << " surf_mm " << dist * 1e3 << " rim_cov " << (isStanding(o) ? rimCoverage(o, cloud) : -1.0)
                  << " from_rim " << d.radius_from_rim << " image " << d.radius_from_image << "\n";
    }
  }
  for (std::size_t i = 0; i < objs.size(); ++i) {
    if (!objs[i].present) continue;
    ++st.objects;
    st.standing_objects += isStanding(objs[i]) ? 1 : 0;
    if (hits[i] < 500) continue;  // not visible enough to count
    ClassStats& cs = isStanding(objs[i]) ? st.standing : st.lying;
    ++cs.visible;
    cs.recalled += correct_any[i] ? 1 : 0;
    if (verbose && !correct_any[i]) {
      std::cerr << "missed seed " << seed << ": " << sim::toString(objs[i].kind) << "/" << sim::toString(objs[i].material)
                << " r " << objs[i].radius * 1e3 << " L " << objs[i].length * 1e3 << " axis_z " << objs[i].axis().z() << " hits "
                << hits[i] << " rim_cov " << (isStanding(objs[i]) ? rimCoverage(objs[i], cloud) : -1.0) << " at " << objs[i].T_B_O.translation().transpose();
      for (const auto& d : out.detections) {
        double dd = 0;
        if (scoredObject(w, d, &dd) != static_cast<int>(i)) continue;
        std::string why;
        describes(d, objs[i], &why);
        std::cerr << " | " << toString(d.kind) << " r " << d.radius_m * 1e3 << " off:" << why << " " << (d.refusal ? d.refusal : "");
        if (d.kind == perception::DetectionKind::TopFace) {
          const Eigen::Vector3d p = objs[i].T_B_O.inverse() * d.centroid;
          std::cerr << " (across " << std::hypot(p.x(), p.y()) * 1e3 << " mm, height " << (p.z() - topTruth(objs[i], p).z) * 1e3 << " mm)";
        }
      }
      std::cerr << "\n";
      if (isStanding(objs[i])) {
        const Eigen::Vector3d a = objs[i].axis().z() > 0 ? objs[i].axis() : Eigen::Vector3d(-objs[i].axis());
        const Eigen::Vector3d top = objs[i].T_B_O.translation() + a * (objs[i].length / 2);
        for (const auto& idx : out.patches) {
          const auto pca = perception::patchPca(perception::extractPatch(out.cloud, idx));
          int near_top = 0;
          for (int k : idx) {
            const Eigen::Vector3d qk = out.cloud.xyz[static_cast<std::size_t>(k)].cast<double>() - top;
            near_top += ((qk - qk.dot(a) * a).norm() < objs[i].radius && std::abs(qk.dot(a)) < 0.003) ? 1 : 0;
          }
          if (near_top < 5) continue;
          const Eigen::Vector3d q = pca.mean - top;
          std::cerr << "   near_top " << near_top << " of " << idx.size() << " mean_off_mm " << (q - q.dot(a) * a).norm() * 1e3;
          int a10 = 0, a20 = 0;
          for (int k : idx) {
            const double c = std::abs(out.cloud.normals[static_cast<std::size_t>(k)].cast<double>().dot(pca.normal));
            a10 += c > std::cos(deg2rad(10)) ? 1 : 0;
            a20 += c > std::cos(deg2rad(20)) ? 1 : 0;
          }
          std::cerr << "   patch n " << idx.size() << " a10 " << a10 / static_cast<double>(idx.size()) << " a20 " << a20 / static_cast<double>(idx.size()) << " rms " << pca.plane_rms * 1e3 << " sv " << pca.surface_variation << " h_mm " << q.dot(a) * 1e3
                    << " tilt " << rad2deg(std::acos(std::abs(pca.normal.z()))) << " len " << pca.length * 1e3 << " br " << pca.breadth * 1e3 << "\n";
        }
      }
    }
    if (!isStanding(objs[i])) continue;
    const double cov = rimCoverage(objs[i], cloud);
    if (cov < 0.6) continue;
    // The top-face detection nearest the top centre; the centre error across the axis.
    const sim::SimObject& o = objs[i];
    const Eigen::Vector3d a = o.axis().z() > 0 ? o.axis() : Eigen::Vector3d(-o.axis());
    const Eigen::Vector3d top = o.T_B_O.translation() + a * (o.length / 2);
    const perception::Detection* best = nullptr;
    double bd = o.radius;
    for (const auto& d : out.detections) {
      if (d.kind != perception::DetectionKind::TopFace) continue;
      const Eigen::Vector3d q = d.centroid - top;
      const double lateral = (q - q.dot(a) * a).norm();
      if (lateral < bd && std::abs(q.dot(a)) < 0.01) {
        bd = lateral;
        best = &d;
      }
    }
    if (!best) continue;
    st.rim60_centre_mm.push_back(bd * 1e3);
    st.rim60_radius_mm.push_back(std::abs(best->radius_m - faceRadius(o, best->centroid)) * 1e3);
    st.rim60_signed_mm.push_back((best->radius_m - faceRadius(o, best->centroid)) * 1e3);
    if (verbose)
      std::cerr << "rim60 seed " << seed << ": " << sim::toString(o.kind) << "/" << sim::toString(o.material) << " face r "
                << faceRadius(o, best->centroid) * 1e3 << " err " << (best->radius_m - faceRadius(o, best->centroid)) * 1e3
                << " centre " << bd * 1e3 << " cov " << cov << " from_rim " << best->radius_from_rim << " recessed "
                << best->recessed << " image " << best->radius_from_image << "\n";
    st.rim60_coverage.push_back(cov);
  }
}

void realisticBins(const CellConfig& base, uint64_t seed0, int bins, double noise_scale, bool verbose,
                   RealisticStats& laser, RealisticStats* with_image) {
  for (int s = 0; s < bins; ++s) {
    CellConfig cfg = base;
    cfg.sim.mix = "mixed";
    cfg.sim.standing_fraction = 0.3;
    cfg.sim.realism = SimRealism::harsh();
    cfg.sim.range_noise_m *= noise_scale;
    cfg.perception.region_profile = "general";
    sim::SimCell cell(cfg.bin, cfg.frames, cfg.camera, cfg.scanner, cfg.sim);
    const uint64_t bin_seed = seed0 + static_cast<uint64_t>(s);
    cell.generate(bin_seed);
    Rng rng(bin_seed * 53 + 7);
    const auto scan = io::simulateScan(cell, cfg, rng);
    perception::PerceptionInput in;
    in.cloud = &scan.cloud;
    in.bin = &cfg.bin;
    in.viewpoint = (cfg.bin.T_B_bin.pose() * Eigen::Vector3d(0, 0, 1)).cast<float>();
    scoreBin(cell.world(), cfg.sim, scan.cloud, scan.hits_per_object, perception::perceive(in, cfg.perception), laser, verbose, bin_seed);
    if (!with_image) continue;
    Image img;
    io::simulateImage(cell, cfg, rng, img);
    const CameraModel cam(cfg.camera.intrinsics.k);
    in.image = {img.width, img.height, img.data.data()};
    in.camera = &cam;
    in.T_B_C = cfg.camera.view_pose.pose() * cfg.frames.T_E_C.pose();
    scoreBin(cell.world(), cfg.sim, scan.cloud, scan.hits_per_object, perception::perceive(in, cfg.perception), *with_image, verbose, bin_seed);
  }
}

}  // namespace

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("bench-accuracy", "Pose accuracy of the perception on simulated scans, as JSON (and plots).");
  cmd.withConfig();
  std::uint64_t seed = 1;
  bool quick = false, verbose = false;
  std::string json_out, plots, only;
  cmd.option("--seed", seed, "seed of the generated scenes", {0, 9.2e18});
  cmd.flag("--quick", quick, "fewer repetitions (the smoke test)");
  cmd.flag("--verbose", verbose, "per-object diagnostics on stderr");
  cmd.choice("--only", only, "run one section", {"single_pellet", "outlier_sweep", "standing", "depth_sensor", "realistic", "pick_accuracy"});
  cmd.path("--json", json_out, "write the figures here", cell::cli::PathKind::Output, cell::cli::Need::Required);
  cmd.path("--plots", plots, "write PNG plots into this folder", cell::cli::PathKind::OutputDir);
  cmd.parse(argc, argv);
  auto common = cmd.common();

  auto want = [&](const char* section) { return only.empty() || only == section; };
  const CellConfig cfg = loadConfigOrExit(common, "bench-accuracy");
  const auto t_start = std::chrono::steady_clock::now();
  const int reps = quick ? 2 : 15;
  const double noise = 0.0001;

  auto estimatorFor = [&](const char* m) {
    perception::EstimatorConfig e = cfg.perception.estimator;
    e.method = m;
    e.known_radius_m = 0.012;
    e.known_length_m = 0.05;
    return perception::makeEstimator(e);
  };

  nlohmann::json j;
  j["seed"] = seed;
  j["quick"] = quick;
  // Single sleeping pellet with the scanner's usual few outliers (5 %).
  if (want("single_pellet")) {
    std::map<std::string, std::vector<io::FitErrors>> errs;
    for (int r = 0; r < reps; ++r) {
      Rng rng(seed * 1000 + static_cast<uint64_t>(r));
      io::TruePellet t;
      const Cloud patch = io::pelletPatch(rng, 2000, 0.05, noise, t);
      for (const char* m : kMethods) errs[m].push_back(io::fitErrors(estimatorFor(m)->fit(patch), t));
    }
    for (const char* m : kMethods) j["single_pellet"][m] = medianErrors(errs[m]);
  }
  // Outlier sweep.
  std::map<std::string, std::array<io::Series, 3>> series;
  if (want("outlier_sweep")) j["outlier_sweep"] = nlohmann::json::array();
  for (int k = 1; k <= 8 && want("outlier_sweep"); ++k) {
    const double f = 0.1 * k;
    nlohmann::json row = {{"outliers", f}};
    std::map<std::string, std::vector<io::FitErrors>> errs;
    for (int r = 0; r < reps; ++r) {
      Rng rng(seed * 7919 + static_cast<uint64_t>(k * 100 + r));
      io::TruePellet t;
      const Cloud patch = io::pelletPatch(rng, 2000, f, noise, t);
      for (const char* m : kMethods) errs[m].push_back(io::fitErrors(estimatorFor(m)->fit(patch), t));
    }
    for (const char* m : kMethods) {
      row[m] = medianErrors(errs[m]);
      auto& s = series[m];
      const double vals[3] = {row[m]["centroid_mm"], row[m]["axis_deg"], row[m]["radius_mm"]};
      for (int q = 0; q < 3; ++q) {
        s[q].label = m;
        s[q].x.push_back(f);
        s[q].y.push_back(vals[q]);
      }
    }
    j["outlier_sweep"].push_back(row);
  }
  // Standing pellets through the top-face path.
  if (want("standing")) {
    CellConfig c = cfg;
    c.sim.mix = "pellets";
    c.sim.standing_fraction = 1.0;
    c.sim.big_pellet_fraction = 0.0;
    c.sim.objects = 12;
    c.perception.region_profile = "pellets";
    int visible = 0, detected = 0, detected_laser = 0, from_rim = 0;
    std::vector<double> centre_mm, radius_mm, centre_laser_mm, radius_laser_mm;
    const int scenes = quick ? 1 : 6;
    for (int s = 0; s < scenes; ++s) {
      sim::SimCell cell(c.bin, c.frames, c.camera, c.scanner, c.sim);
      cell.generate(seed + 500 + static_cast<uint64_t>(s));
      Rng rng(seed + 900 + static_cast<uint64_t>(s));
      const auto scan = io::simulateScan(cell, c, rng);
      Image img;
      io::simulateImage(cell, c, rng, img);
      const CameraModel cam(c.camera.intrinsics.k);
      perception::PerceptionInput in;
      in.cloud = &scan.cloud;
      in.bin = &c.bin;
      in.viewpoint = (c.bin.T_B_bin.pose() * Eigen::Vector3d(0, 0, 1)).cast<float>();
      in.image = {img.width, img.height, img.data.data()};
      in.camera = &cam;
      in.T_B_C = c.camera.view_pose.pose() * c.frames.T_E_C.pose();
      const auto out = perception::perceive(in, c.perception);
      perception::PerceptionInput laser_only = in;
      laser_only.image = {};
      laser_only.camera = nullptr;
      const auto out_laser = perception::perceive(laser_only, c.perception);
      const auto& objs = cell.world().objects();
      for (std::size_t i = 0; i < objs.size(); ++i) {
        const Eigen::Vector3d axis = objs[i].axis();
        if (std::abs(axis.z()) < 0.9 || scan.hits_per_object[i] < 50) continue;  // standing and seen
        ++visible;
        const Eigen::Vector3d top = objs[i].T_B_O * Eigen::Vector3d(0, 0, (axis.z() > 0 ? 1 : -1) * objs[i].length / 2);
        auto nearest = [&](const perception::PerceptionOutput& o) -> const perception::Detection* {
          const perception::Detection* best = nullptr;
          double bd = 0.008;
          for (const auto& d : o.detections)
            if (d.kind == perception::DetectionKind::TopFace && (d.centroid - top).norm() < bd) {
              bd = (d.centroid - top).norm();
              best = &d;
            }
          return best;
        };
        if (const auto* d = nearest(out)) {
          ++detected;
          centre_mm.push_back((d->centroid - top).norm() * 1e3);
          radius_mm.push_back(std::abs(d->radius_m - objs[i].radius) * 1e3);
        }
        if (const auto* d = nearest(out_laser)) {
          ++detected_laser;
          centre_laser_mm.push_back((d->centroid - top).norm() * 1e3);
          radius_laser_mm.push_back(std::abs(d->radius_m - objs[i].radius) * 1e3);
          if (verbose) std::cerr << "standing laser err " << (d->radius_m - objs[i].radius) * 1e3 << " voxel " << out_laser.scale.voxel_m * 1e3 << " spacing " << out_laser.scale.spacing_m * 1e3 << "\n";
          from_rim += d->radius_from_rim ? 1 : 0;
        }
      }
    }
    j["standing"] = {{"detection_rate", visible ? static_cast<double>(detected) / visible : 0.0},
                     {"centre_mm", io::median(centre_mm)},
                     {"radius_err_mm", io::median(radius_mm)},
                     {"visible", visible}};
    j["standing_laser_only"] = {{"detection_rate", visible ? static_cast<double>(detected_laser) / visible : 0.0},
                                {"centre_mm", io::median(centre_laser_mm)},
                                {"radius_err_mm", io::median(radius_laser_mm)},
                                {"from_rim", detected_laser ? static_cast<double>(from_rim) / detected_laser : 0.0},
                                {"visible", visible}};
  }
  // Other sensors through the same configuration.
  if (want("depth_sensor")) {
    DepthStats d;
    depthSensorScenes(cfg, seed, quick ? 3 : 12, verbose, d);
    auto rate = [](int a, int b) { return b ? static_cast<double>(a) / b : 0.0; };
    j["depth_sensor"] = {{"scenes", quick ? 3 : 12},
                         {"lying_found", rate(d.lying_found, d.lying)},
                         {"standing_found", rate(d.standing_found, d.standing)},
                         {"graspable_correct", rate(d.graspable_ok, d.graspable)},
                         {"graspable_detections", d.graspable},
                         {"radius_err_mm_median", io::median(d.radius_err_mm)},
                         {"axis_err_deg_median", io::median(d.axis_err_deg)},
                         {"scales", d.scales}};
  }
  // Realistic bins: laser only, with the camera image, and at three times the range noise.
  if (want("realistic")) {
    const int bins = quick ? 2 : 10;
    RealisticStats laser, image, noisy;
    realisticBins(cfg, seed + 3000, bins, 1.0, verbose, laser, &image);
    realisticBins(cfg, seed + 3000, bins, 3.0, verbose, noisy, nullptr);
    j["realistic"] = laser.json();
    j["realistic_image"] = image.json();
    const nlohmann::json n3 = noisy.json();
    j["noise_3x"] = {{"pick_accuracy", n3["pick_accuracy"]}, {"graspable_detections", n3["graspable_detections"]},
                     {"recall", n3["recall"]}, {"wrong", n3["wrong"]}};
  }
  // Pick accuracy over full bins.
  if (want("pick_accuracy")) {
    const int seeds = quick ? 2 : 10;
    const BinStats p = pickAccuracy(cfg, "pellets", seeds, seed + 100, verbose);
    const BinStats g = pickAccuracy(cfg, "general", seeds, seed + 200, verbose);
    auto rate = [](int a, int b) { return b ? static_cast<double>(a) / b : 0.0; };
    j["pick_accuracy"] = {{"pellets", rate(p.accepted, p.graspable)},
                          {"general", rate(g.accepted, g.graspable)},
                          {"graspable_detections", {{"pellets", p.graspable}, {"general", g.graspable}}},
                          {"with_rod_clear", {{"pellets", rate(p.full_ok, p.graspable)}, {"general", rate(g.full_ok, g.graspable)}}},
                          {"bins", seeds}};
  }
  j["wall_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  if (!plots.empty() && want("outlier_sweep")) {
    std::filesystem::create_directories(plots);
    const char* names[3] = {"centroid_mm", "axis_deg", "radius_mm"};
    for (int q = 0; q < 3; ++q) {
      std::vector<io::Series> ss;
      for (const char* m : kMethods) ss.push_back(series[m][q]);
      io::linePlot(plots + "/outlier_" + names[q] + ".png", std::string("Sleeping pellet: ") + names[q] + " vs outliers",
                   "outlier fraction", names[q], ss, true);
    }
  }
  cell::io::writeText(json_out, j.dump(1) + "\n");
  std::cout << j.dump(1) << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("bench-accuracy", [&] { return toolMain(argc, argv); });
}

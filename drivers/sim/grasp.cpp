#include "drivers/sim/grasp.h"

#include <algorithm>
#include <cmath>

#include "drivers/sim/scene_generator.h"

namespace cell::sim {

const char* toString(GraspResult r) {
  switch (r) {
    case GraspResult::Ok: return "ok";
    case GraspResult::NoObject: return "no_object";
    case GraspResult::PositionOff: return "position_off";
    case GraspResult::AngleOff: return "angle_off";
    case GraspResult::RodHitsWall: return "rod_hits_wall";
    case GraspResult::RodHitsObject: return "rod_hits_object";
  }
  return "?";
}

namespace {

double boxDistance(const Box& b, const Eigen::Vector3d& p_B) {
  const Eigen::Vector3d p = b.T_B_box.inverse() * p_B;
  const Eigen::Vector3d q = p.cwiseAbs() - b.half;
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}

// Points along the rod axis from the cup (s = 0) back to the flange.
template <class F>
bool anyRodPoint(const Pose& T_B_T, const GripperGeometry& g, double s_begin, F&& f) {
  const Eigen::Vector3d tip = T_B_T.translation();
  const Eigen::Vector3d back = -T_B_T.linear().col(2);
  for (double s = s_begin; s <= g.rod_length_m; s += 0.004) {
    if (f(tip + back * s)) return true;
  }
  return false;
}

}  // namespace

bool rodHitsWall(const World& world, const Pose& T_B_T, const GripperGeometry& g) {
  return anyRodPoint(T_B_T, g, 0.0, [&](const Eigen::Vector3d& p) {
    for (const Box& w : world.walls())
      if (boxDistance(w, p) < g.rod_radius_m) return true;
    return false;
  });
}

HeldPart holdPart(const World& world, int index, const Pose& T_B_T) {
  HeldPart h;
  h.object = index;
  const SimObject& o = world.objects()[static_cast<std::size_t>(index)];
  const Pose T_T_O = T_B_T.inverse() * o.T_B_O;
  for (const Eigen::Vector3d& p : o.surfaceSamples(0.008)) h.samples_T.push_back(T_T_O * p);
  h.centre_T = T_T_O * Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : h.samples_T) h.radius = std::max(h.radius, (p - h.centre_T).norm());
  return h;
}

bool transitHitsWall(const World& world, const Pose& T_B_T, const GripperGeometry& g, const HeldPart* held) {
  if (rodHitsWall(world, T_B_T, g)) return true;
  if (!held) return false;
  const Eigen::Vector3d c = T_B_T * held->centre_T;
  bool near = false;
  for (const Box& w : world.walls()) near = near || boxDistance(w, c) < held->radius;
  if (!near) return false;
  for (const Eigen::Vector3d& p : held->samples_T) {
    const Eigen::Vector3d q = T_B_T * p;
    for (const Box& w : world.walls())
      if (boxDistance(w, q) < 0) return true;
  }
  return false;
}

GraspOutcome evaluateGrasp(const World& world, const Pose& T_B_T, const GripperGeometry& g,
                           const SimConfig& cfg) {
  GraspOutcome out;
  const Eigen::Vector3d cup = T_B_T.translation();
  const Eigen::Vector3d approach = T_B_T.linear().col(2);
  double best = 1e9;
  Eigen::Vector3d best_n(0, 0, 1);
  const auto& objs = world.objects();
  for (int i = 0; i < static_cast<int>(objs.size()); ++i) {
    if (!objs[i].present) continue;
    Eigen::Vector3d n;
    const double d = std::abs(objs[i].surfaceDistance(cup, &n));
    if (d < best) {
      best = d;
      best_n = n;
      out.object = i;
    }
  }
  out.distance_m = best;
  if (out.object < 0 || best > 3 * cfg.grasp_position_tol_m) {
    out.result = GraspResult::NoObject;
    return out;
  }
  out.angle_deg = rad2deg(std::acos(std::clamp(-approach.dot(best_n), -1.0, 1.0)));
  if (rodHitsWall(world, T_B_T, g)) {
    out.result = GraspResult::RodHitsWall;
  } else if (anyRodPoint(T_B_T, g, 0.0, [&](const Eigen::Vector3d& p) {
               for (int i = 0; i < static_cast<int>(objs.size()); ++i) {
                 if (!objs[i].present) continue;
                 // The grasped object only blocks the rod if the rod goes into it.
                 const double clearance = (i == out.object) ? -0.003 : g.rod_radius_m * 0.8;
                 if (i == out.object && (p - cup).norm() < 0.01) continue;
                 if (objs[i].surfaceDistance(p) < clearance) {
                   out.hit_object = i;
                   out.hit_along_m = (p - cup).norm();
                   return true;
                 }
               }
               return false;
             })) {
    out.result = GraspResult::RodHitsObject;
  } else if (best > cfg.grasp_position_tol_m) {
    out.result = GraspResult::PositionOff;
  } else if (out.angle_deg > cfg.grasp_angle_tol_deg) {
    out.result = GraspResult::AngleOff;
  } else {
    out.result = GraspResult::Ok;
  }
  return out;
}

std::vector<int> liftObject(World& world, int index, const SimConfig& cfg, Rng& rng) {
  auto& objs = world.objects();
  const SimObject lifted = objs[index];
  objs[index].present = false;
  // Neighbours that touched the lifted object: a surface sample within 2 mm of it.
  std::vector<int> touching;
  for (int i = 0; i < static_cast<int>(objs.size()); ++i) {
    if (!objs[i].present) continue;
    const double dc = (objs[i].T_B_O.translation() - lifted.T_B_O.translation()).norm();
    if (dc > objs[i].boundingRadius() + lifted.boundingRadius() + 0.002) continue;
    for (const auto& s : objs[i].surfaceSamples(0.005)) {
      if (lifted.surfaceDistance(objs[i].T_B_O * s) < 0.002) {
        touching.push_back(i);
        break;
      }
    }
  }
  std::vector<int> moved;
  // Settle from the bottom up so that supports come to rest before what lies on them.
  std::sort(touching.begin(), touching.end(), [&](int a, int b) {
    return objs[a].T_B_O.translation().z() < objs[b].T_B_O.translation().z();
  });
  for (int i : touching) {
    const Pose before = objs[i].T_B_O;
    if (rng.bernoulli(cfg.nudge_probability)) {
      const double ang = rng.uniform(-kPi, kPi);
      const double dist = rng.uniform(0.005, 0.015);
      Pose p = objs[i].T_B_O;
      p.translation() += world.T_B_bin().linear() * Eigen::Vector3d(std::cos(ang), std::sin(ang), 0) * dist;
      p.linear() = Eigen::AngleAxisd(rng.uniform(-0.15, 0.15), world.T_B_bin().linear().col(2)) * p.linear();
      objs[i].T_B_O = p;
      if (world.collides(objs[i], i, 0.0003)) objs[i].T_B_O = before;  // no room: stays put
    }
    if (!SceneGenerator::drop(world, i)) objs[i].T_B_O = before;
    if ((objs[i].T_B_O.translation() - before.translation()).norm() > 1e-4 ||
        !objs[i].T_B_O.linear().isApprox(before.linear(), 1e-9)) {
      moved.push_back(i);
    }
  }
  return moved;
}

}  // namespace cell::sim

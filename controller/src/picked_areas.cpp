#include "controller/picked_areas.h"

#include <algorithm>

#include "controller/approachability.h"
#include "controller/transit.h"
#include "perception/disturbance.h"

namespace cell {
namespace {
constexpr double kBandM = 0.015;  ///< a move this close to a picked part's area may reach into it
}  // namespace

PickedAreaJudgement judgePickedAreas(const perception::Mask& changed, const perception::Cloud& cloud,
                                     const std::vector<std::vector<int>>& patches, const std::vector<uint8_t>& alive,
                                     const std::vector<perception::Detection>& picked, const CameraModel& camera,
                                     const Pose& T_B_C, double floor_z, double margin_m, double with_part_m,
                                     const perception::DisturbanceConfig& cfg) {
  PickedAreaJudgement out;
  std::vector<Solid> bodies;
  for (const perception::Detection& d : picked) bodies.push_back(solidOf(d, floor_z));
  // The picked parts' areas in the image, left out of what moved.
  const perception::Mask blank{changed.width, changed.height, std::vector<uint8_t>(changed.data.size(), 0)};
  auto capsule = [&](const Solid& b, double radius) {
    perception::Mask m = blank;
    perception::markCapsule(m, camera, T_B_C, b.mid - b.half * b.u, b.mid + b.half * b.u, radius);
    return m;
  };
  std::vector<perception::Mask> own;
  out.moved = changed;
  for (const Solid& b : bodies) {
    own.push_back(capsule(b, b.radius + margin_m));
    for (std::size_t i = 0; i < out.moved.data.size(); ++i)
      if (own.back().data[i]) out.moved.data[i] = 0;
  }
  // Something that moved up to a picked part's area may have moved into it (or out of it): that
  // area is judged as any other, its changes taken for moves.
  std::vector<uint8_t> into(changed.data.size(), 0);
  for (std::size_t k = 0; k < bodies.size(); ++k) {
    const perception::Mask wide = capsule(bodies[k], bodies[k].radius + margin_m + kBandM);
    std::size_t beside = 0;
    for (std::size_t i = 0; i < wide.data.size(); ++i) beside += wide.data[i] && out.moved.data[i] ? 1 : 0;
    if (beside < static_cast<std::size_t>(cfg.min_changed_px)) continue;
    for (std::size_t i = 0; i < own[k].data.size(); ++i) into[i] = into[i] || own[k].data[i];
  }
  for (std::size_t i = 0; i < into.size(); ++i)
    if (into[i] && changed.data[i]) out.moved.data[i] = 255;
  out.gone.assign(cloud.size(), 0);
  const auto r = perception::applyDisturbance(cloud, patches, out.moved, camera, T_B_C, cfg);
  for (int i : r.removed_points) out.gone[static_cast<std::size_t>(i)] = 1;
  out.touched_patches = r.touched_patches;
  std::vector<uint8_t> with_part(cloud.size(), 0);
  for (const Solid& b : bodies) {
    for (std::size_t i = 0; i < cloud.size(); ++i)
      if ((i >= alive.size() || alive[i]) && insideSolid(b, cloud.xyz[i].cast<double>(), with_part_m)) with_part[i] = 1;
    const std::vector<Eigen::Vector3f> under = undersidePoints(b, 0.005);
    out.under_picked.insert(out.under_picked.end(), under.begin(), under.end());
  }
  for (std::size_t i = 0; i < with_part.size(); ++i) out.gone[i] = out.gone[i] || with_part[i];
  for (int p : perception::touchedPatches(patches, with_part, cfg))
    if (std::find(out.touched_patches.begin(), out.touched_patches.end(), p) == out.touched_patches.end())
      out.with_part_patches.push_back(p);
  return out;
}

bool restedOnPicked(const perception::Detection& d, const std::vector<perception::Detection>& picked, double floor_z,
                    double gap_m) {
  const Solid a = solidOf(d, floor_z);
  for (const perception::Detection& p : picked) {
    const Solid b = solidOf(p, floor_z);
    // The capsules about the two axes: never farther apart than the solids.
    const double apart =
        segmentDistance(a.mid - a.half * a.u, a.mid + a.half * a.u, b.mid - b.half * b.u, b.mid + b.half * b.u) - a.radius - b.radius;
    if (apart < gap_m && a.mid.z() > b.mid.z()) return true;
  }
  return false;
}

}  // namespace cell

#include "controller/pick_record.h"

#include <nlohmann/json.hpp>

#include "perception/uncertainty.h"

namespace cell {
namespace {
nlohmann::json vec3(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// The estimate's covariance and its confidence ellipsoid.
nlohmann::json uncertaintyJson(const perception::Detection& d, double level) {
  if (!d.has_uncertainty) return nullptr;
  const auto e = perception::confidenceEllipsoid(d.centroid, d.centroid_cov, level);
  nlohmann::json cov = nlohmann::json::array(), axes = nlohmann::json::array();
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) {
      cov.push_back(d.centroid_cov(r, k));
      axes.push_back(e.axes(k, r));  // rows: the unit axes
    }
  return {{"centroid_cov_m2", cov},
          {"level", level},
          {"semi_axes_mm", {e.semi_axes_m[0] * 1e3, e.semi_axes_m[1] * 1e3, e.semi_axes_m[2] * 1e3}},
          {"axes", axes}};
}
}  // namespace

std::string journalLine(const PickRecord& r) {
  const perception::Detection& d = *r.det;
  nlohmann::json j = {{"success", r.success},
                      {"kind", toString(d.kind)},
                      {"centroid_m", vec3(d.centroid)},
                      {"approach_normal", vec3(d.approach_normal)},
                      {"radius_m", d.radius_m},
                      {"attempts", r.attempts},
                      {"tilt_deg", r.tilt_deg},
                      {"uncertainty", uncertaintyJson(d, r.uncertainty_level)},
                      {"t_ns", r.t_ns}};
  if (r.success) {
    const KukaPose k = kukaFromPose(r.contact);
    j["pick"] = r.pick;
    j["axis"] = vec3(d.axis);
    j["length_m"] = d.length_m;
    j["pick_pose_kuka"] = {k.x_mm, k.y_mm, k.z_mm, k.a_deg, k.b_deg, k.c_deg};
    j["pick_s"] = r.pick_s;
    j["success_offset_m"] = vec3(r.success_offset_m);
    j["patch_size_m"] = d.patch_size_m;
    j["radius_from_image"] = d.radius_from_image;
  }
  return j.dump();
}

}  // namespace cell

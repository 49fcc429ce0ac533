#include "perception/scan_assembler.h"

#include <algorithm>

namespace cell::perception {

AssembleStats ScanAssembler::assemble(const std::vector<ProfileView>& profiles,
                                      const std::vector<StampedPose>& poses,
                                      OrganizedCloud& out) const {
  AssembleStats st;
  int cols = 0;
  for (const auto& p : profiles) cols = std::max(cols, p.points);
  out.resize(static_cast<int>(profiles.size()), cols);
  for (std::size_t r = 0; r < profiles.size(); ++r) {
    const ProfileView& pv = profiles[r];
    ++st.profiles_in;
    const auto T_B_E = poseAt(poses, pv.stamp_ns, max_extrapolation_ns_);
    if (!T_B_E) {
      ++st.profiles_without_pose;
      continue;
    }
    const Eigen::Isometry3f T_B_L = (*T_B_E * T_E_L_).cast<float>();
    const std::size_t base = r * static_cast<std::size_t>(cols);
    for (int i = 0; i < pv.points; ++i) {
      if (std::isnan(pv.x_m[i])) continue;
      out.xyz[base + i] = T_B_L * Eigen::Vector3f(pv.x_m[i], 0.0f, pv.z_m[i]);
      if (pv.intensity) out.intensity[base + i] = pv.intensity[i];
    }
  }
  return st;
}

}  // namespace cell::perception

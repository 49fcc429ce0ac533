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

int replaceRows(OrganizedCloud& base, const OrganizedCloud& fresh, const Eigen::Vector3d& dir, double c0, double c1) {
  struct Row {
    const OrganizedCloud* from;
    int row;
    double at;
  };
  std::vector<Row> rows;
  auto placeOf = [&](const OrganizedCloud& c, int r, double& at) {
    double sum = 0;
    int n = 0;
    for (int k = 0; k < c.cols; ++k) {
      const std::size_t i = static_cast<std::size_t>(r) * static_cast<std::size_t>(c.cols) + static_cast<std::size_t>(k);
      if (!c.valid(i)) continue;
      sum += c.xyz[i].cast<double>().dot(dir);
      ++n;
    }
    at = n ? sum / n : 0.0;
    return n > 0;
  };
  int replaced = 0;
  for (int r = 0; r < base.rows; ++r) {
    double at = 0;
    if (!placeOf(base, r, at)) continue;
    if (at >= c0 && at <= c1) {
      ++replaced;
      continue;
    }
    rows.push_back({&base, r, at});
  }
  for (int r = 0; r < fresh.rows; ++r) {
    double at = 0;
    if (placeOf(fresh, r, at)) rows.push_back({&fresh, r, at});
  }
  std::stable_sort(rows.begin(), rows.end(), [](const Row& a, const Row& b) { return a.at < b.at; });
  const int cols = std::max(base.cols, fresh.cols);
  OrganizedCloud out;
  out.resize(static_cast<int>(rows.size()), cols);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const OrganizedCloud& c = *rows[r].from;
    for (int k = 0; k < c.cols; ++k) {
      const std::size_t src = static_cast<std::size_t>(rows[r].row) * static_cast<std::size_t>(c.cols) + static_cast<std::size_t>(k);
      const std::size_t dst = r * static_cast<std::size_t>(cols) + static_cast<std::size_t>(k);
      out.xyz[dst] = c.xyz[src];
      out.intensity[dst] = c.intensity[src];
    }
  }
  base = std::move(out);
  return replaced;
}

}  // namespace cell::perception

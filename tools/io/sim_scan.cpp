#include "io/sim_scan.h"

#include "controller/scan_plan.h"
#include "perception/scan_assembler.h"

namespace cell::io {

SimScanResult simulateScan(sim::SimCell& cell, const CellConfig& cfg, Rng& rng) {
  SimScanResult r;
  const ScanSweep sweep = planSweep(cfg.bin, cfg.scan);
  r.profiles = static_cast<int>(sweep.duration_s * cfg.scanner.rate_hz);
  std::vector<Profile> profiles(static_cast<std::size_t>(r.profiles));
  std::vector<StampedPose> poses;
  for (int64_t t = 0; t <= static_cast<int64_t>(sweep.duration_s * 1e9) + 4'000'000; t += 4'000'000) {
    poses.push_back({t, sweep.at(static_cast<double>(t) * 1e-9)});
  }
  r.hits_per_object.assign(cell.world().objects().size(), 0);
  std::vector<int> ids;
  // The cell renders with its true frame; the cloud is assembled with the config's (what the
  // cell believes): the same unless sim.commissioning sets true frames.
  const Pose T_E_L = cfg.frames.T_E_L.pose();
  const Pose T_E_L_true = cell.frames().T_E_L.pose();
  std::vector<perception::ProfileView> views;
  views.reserve(profiles.size());
  for (int k = 0; k < r.profiles; ++k) {
    const int64_t stamp = static_cast<int64_t>(k * 1e9 / cfg.scanner.rate_hz);
    Profile& p = profiles[static_cast<std::size_t>(k)];
    cell.scanner().render(cell.world(), sweep.at(static_cast<double>(stamp) * 1e-9) * T_E_L_true, rng, p, &ids);
    p.stamp_ns = stamp;
    p.counter = static_cast<uint32_t>(k) & kProfileCounterMask;
    for (int id : ids)
      if (id >= 0) ++r.hits_per_object[static_cast<std::size_t>(id)];
    views.push_back({p.stamp_ns, p.x_m.data(), p.z_m.data(), p.intensity.data(), static_cast<int>(p.size())});
  }
  perception::ScanAssembler(T_E_L).assemble(views, poses, r.cloud);
  return r;
}

void simulateImage(sim::SimCell& cell, const CellConfig& cfg, Rng& rng, Image& out) {
  const Pose T_B_C = cfg.camera.view_pose.pose() * cell.frames().T_E_C.pose();
  cell.camera().render(cell.world(), T_B_C, rng, out);
}

}  // namespace cell::io

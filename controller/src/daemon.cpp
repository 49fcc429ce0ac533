#include "controller/daemon.h"

#include <signal.h>
#include <systemd/sd-daemon.h>

#include <algorithm>
#include <chrono>
#include <vector>

#include "common/clock.h"
#include "common/stats.h"
#include "controller/cell_controller.h"
#include "controller/cell_rig.h"
#include "kuka_rsi/rsi_endpoint.h"

namespace cell {
namespace {
std::atomic<bool>* g_stop = nullptr;
std::atomic<int>* g_signal = nullptr;

void onSignal(int sig) {
  if (g_signal) g_signal->store(sig);
  if (g_stop) g_stop->store(true);
}
}  // namespace

void installStopSignals(std::atomic<bool>& stop, std::atomic<int>& signal_seen) {
  g_stop = &stop;
  g_signal = &signal_seen;
  struct sigaction sa {};
  sa.sa_handler = onSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);
}

WatchdogFeeder::WatchdogFeeder(uint64_t interval_us, Hooks hooks) : interval_us_(interval_us), hooks_(std::move(hooks)) {}

WatchdogFeeder::~WatchdogFeeder() { stop(); }

uint64_t WatchdogFeeder::intervalFromEnvironment() {
  uint64_t usec = 0;
  return sd_watchdog_enabled(0, &usec) > 0 ? usec : 0;
}

void WatchdogFeeder::start() {
  done_.store(false);
  thread_ = std::thread([this] { run(); });
}

void WatchdogFeeder::stop() {
  done_.store(true);
  if (thread_.joinable()) thread_.join();
}

bool WatchdogFeeder::check(int64_t now_ns) {
  if (!stopping_sent_ && hooks_.stopping && hooks_.stopping()) {
    sd_notify(0, "STOPPING=1");
    stopping_sent_ = true;
  }
  if (interval_us_ == 0) return false;
  const auto interval_ns = static_cast<int64_t>(interval_us_) * 1000;
  const bool alive = now_ns - hooks_.heartbeat_ns() < interval_ns * 3 / 4;
  if (!alive || !hooks_.healthy() || (last_ping_ns_ != 0 && now_ns - last_ping_ns_ < interval_ns / 2)) return false;
  sd_notify(0, "WATCHDOG=1");
  pings_.fetch_add(1);
  last_ping_ns_ = now_ns;
  return true;
}

void WatchdogFeeder::run() {
  while (!done_.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    check(steadyClock().nowNs());
    if (hooks_.tick) hooks_.tick();
  }
}

StatusBoard::StatusBoard(int objects_total) : status_({{"state", "Init"}, {"picked", 0}, {"objects", objects_total}}) {}

void StatusBoard::set(const std::string& key, nlohmann::json value) {
  std::lock_guard<std::mutex> lock(mutex_);
  status_[key] = std::move(value);
}

nlohmann::json StatusBoard::snapshot() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return status_;
}

nlohmann::json cycleJson(const TimeBook& t, double run_s, uint64_t picked) {
  const double n = picked > 0 ? static_cast<double>(picked) : 1.0;
  const double pick_other = std::max(0.0, t.pick_place_s - t.motion_s - t.settle_s - t.vacuum_s - t.retries_s);
  return {{"cycle_efficiency", run_s > 0 ? t.floor_s / run_s : 0.0},
          {"floor_s", t.floor_s},
          {"run_s", run_s},
          {"picks_per_hour", run_s > 0 ? static_cast<double>(picked) * 3600.0 / run_s : 0.0},
          {"seconds_per_pick",
           {{"motion", t.motion_s / n},
            {"settle", t.settle_s / n},
            {"vacuum", t.vacuum_s / n},
            {"camera", t.camera_s / n},
            {"perception", t.perception_s / n},
            {"planning", t.planning_s / n},
            {"scans", t.scans_s / n},
            {"retries", t.retries_s / n},
            {"other", (pick_other + t.other_s) / n}}}};
}

nlohmann::json runSummary(const CellStats& st, const std::string& final_state, CellRig& rig, double sim_s, double wall_s,
                          uint64_t telemetry_sent, uint64_t telemetry_dropped) {
  const auto h = rig.endpoint().health();
  nlohmann::json summary = {{"picked", st.picked},
                            {"pick_attempts", st.pick_attempts},
                            {"failed_picks", st.failed_picks},
                            {"first_attempt_success", st.first_attempt_success},
                            {"rescans", st.rescans},
                            {"partial_rescans", st.partial_scans},
                            {"isolated_picks", st.isolated_picks},
                            {"planned_during_place", st.planned_during_place},
                            {"complementary_scans", st.complementary_scans},
                            {"bin_moved_mm", st.bin_moved_m < 0 ? -1.0 : st.bin_moved_m * 1e3},
                            {"bin_moved_deg", st.bin_moved_deg},
                            {"scans", st.scans},
                            {"scan_failures", st.scan_failures},
                            {"disturbances_detected", st.disturbances_detected},
                            {"skipped_unreachable", st.skipped_unreachable},
                            {"skipped_kinematics", st.skipped_kinematics},
                            {"blended_motions", st.blended_motions},
                            {"blends_refused", st.blends_refused},
                            {"journal_write_errors", st.journal_write_errors},
                            {"final_state", final_state},
                            {"telemetry", {{"sent", telemetry_sent}, {"dropped", telemetry_dropped}}},
                            {"fault", st.fault},
                            {"sim_duration_s", sim_s},
                            {"wall_duration_s", wall_s},
                            {"perception_ms_median_between_picks", median(st.perception_ms_between_picks)},
                            {"rsi",
                             {{"cycles", h.packets},
                              {"answered", h.answered},
                              {"max_reply_us", static_cast<double>(h.max_reply_ns) * 1e-3},
                              {"parse_errors", h.parse_errors}}}};
  summary["cycle"] = cycleJson(st.time, sim_s, st.picked);
  rig.report(summary);
  if (summary.contains("rsi_late_answers")) summary["rsi"]["late_answers"] = summary["rsi_late_answers"];
  return summary;
}

std::string faultAdvice(const std::string& fault, bool part_on_gripper) {
  struct Hint {
    const char* cause;
    const char* next;
  };
  static const Hint hints[] = {
      {"robot link lost", "check that the robot is in AUT or EXT, its RSI program is running and the cable is in (rsi-probe tests the link)"},
      {"no robot", "start the robot's RSI program; check rsi.listen_address, rsi.robot_address and the robot's config (rsi-probe)"},
      {"refused", "read the robot's message on the teach pendant; jog the arm clear if it is at a limit"},
      {"stalled", "the arm did not follow: check the robot's override, drives and that nothing holds it"},
      {"timed out", "the arm did not arrive in time: check the robot's override and rsi.limits"},
      {"camera", "check the camera's power and cable (camera-probe --address IP)"},
      {"scanner", "check the scanner's power and cable and its profile rate"},
      {"reach", "check bin.T_B_bin, camera.view_pose, controller.place_pose and rsi.kinematics (cell-controller --check-config)"},
      {"journal", "check the disk and controller.journal's folder"},
  };
  std::string out = fault;
  for (const Hint& h : hints)
    if (fault.find(h.cause) != std::string::npos) {
      out += ": " + std::string(h.next);
      break;
    }
  if (part_on_gripper) out += "; the part may be on the gripper: clear it, then cellctl ack-gripper (or start with --ack-gripper)";
  return out;
}

}  // namespace cell

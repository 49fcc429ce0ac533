#include "kuka_rsi/sim_robot.h"

#include "kuka_rsi/rsi_endpoint.h"  // xyzabcNear

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace cell::rsi {

const char* toString(SimRobotStop s) {
  switch (s) {
    case SimRobotStop::Running: return "running";
    case SimRobotStop::NotStarted: return "not_started";
    case SimRobotStop::RsiTimeout: return "rsi_timeout";
    case SimRobotStop::StopRequested: return "stop_requested";
    case SimRobotStop::CorrectionLimit: return "correction_limit";
    case SimRobotStop::Shutdown: return "shutdown";
  }
  return "?";
}

namespace {

// The simulator's reading of <Sen>: tolerant string search (not the RT path).
bool attr(const std::string& s, const std::string& elem, const char* name, double& v) {
  // The element itself, not one whose name merely starts the same (<AK> vs <AKorr>).
  std::size_t e = s.find("<" + elem);
  while (e != std::string::npos && e + elem.size() + 1 < s.size() && s[e + elem.size() + 1] != ' ' &&
         s[e + elem.size() + 1] != '/' && s[e + elem.size() + 1] != '>')
    e = s.find("<" + elem, e + 1);
  if (e == std::string::npos) return false;
  const auto end = s.find('>', e);
  const std::string key = std::string(" ") + name + "=\"";
  const auto a = s.find(key, e);
  if (a == std::string::npos || a > end) return false;
  v = std::strtod(s.c_str() + a + key.size(), nullptr);
  return true;
}

bool text(const std::string& s, const std::string& elem, std::string& out) {
  const auto a = s.find("<" + elem + ">");
  if (a == std::string::npos) return false;
  const auto b = s.find("</" + elem + ">", a);
  if (b == std::string::npos) return false;
  out = s.substr(a + elem.size() + 2, b - a - elem.size() - 2);
  return true;
}


}  // namespace

SimRobotController::SimRobotController(const SimRobotConfig& cfg, const RsiConfig& tags, ManualClock* virtual_clock)
    : cfg_(cfg),
      tags_(tags),
      vclock_(virtual_clock),
      clock_(virtual_clock ? static_cast<const Clock&>(*virtual_clock) : steadyClock()),
      axis_(tags.mode == RsiMode::Axis),
      kin_(tags.kinematics) {
  if (tags_.correction_tag.empty()) tags_.correction_tag = tags.correctionTag();
  for (std::size_t i = 0; i < 6; ++i) start_[i] = actual_[i] = commanded_[i] = cfg.home_xyzabc[i];
  if (axis_) {
    const auto& h = cfg.home_xyzabc;
    const IkStatus st = kin_.inverse(poseFromKuka({h[0], h[1], h[2], h[3], h[4], h[5]}), tags.kinematics.reference_deg, start_j_);
    if (st != IkStatus::Ok)
      throw std::runtime_error(std::string("sim_robot.home_xyzabc: no IK solution for the home pose (") + toString(st) + ")");
    actual_j_ = commanded_j_ = start_j_;
    actual_ = commanded_ = xyzabcNear(kin_.forward(start_j_), actual_);
  }
  history_.push_back({clock_.nowNs(), poseFromKuka({actual_[0], actual_[1], actual_[2], actual_[3], actual_[4], actual_[5]})});
}

SimRobotController::~SimRobotController() {
  shutdown();
  join();
  if (fd_ >= 0) ::close(fd_);
}

void SimRobotController::start(uint64_t max_cycles) {
  fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) throw std::runtime_error("sim robot: socket failed");
  sockaddr_in self{};
  self.sin_family = AF_INET;
  self.sin_port = 0;
  inet_pton(AF_INET, "127.0.0.1", &self.sin_addr);
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&self), sizeof self) != 0) throw std::runtime_error("sim robot: bind failed");
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(cfg_.target_port));
  if (inet_pton(AF_INET, cfg_.target_address.c_str(), &to.sin_addr) != 1)
    throw std::runtime_error("sim robot: target_address must be a numeric IPv4 address");
  if (::connect(fd_, reinterpret_cast<sockaddr*>(&to), sizeof to) != 0) throw std::runtime_error("sim robot: connect failed");
  stop_.store(SimRobotStop::Running);
  thread_ = std::thread([this, max_cycles] { run(max_cycles); });
  if (!vclock_ && cfg_.rt_priority > 0) {  // lockstep spins in short sleeps: never above the cell there
    sched_param sp{};
    sp.sched_priority = cfg_.rt_priority;
    pthread_setschedparam(thread_.native_handle(), SCHED_FIFO, &sp);  // refused: an ordinary thread, as before
  }
}

void SimRobotController::shutdown() { shutdown_.store(true); }

void SimRobotController::join() {
  if (thread_.joinable()) thread_.join();
}

std::string SimRobotController::makeRob(uint64_t ipoc, int delay) const {
  char buf[1024];
  const auto& a = actual_;
  const auto& c = commanded_;
  char axes[256] = "";
  if (axis_) {
    const auto& q = actual_j_;
    const auto& qs = commanded_j_;
    std::snprintf(axes, sizeof axes,
                  "<AIPos A1=\"%.4f\" A2=\"%.4f\" A3=\"%.4f\" A4=\"%.4f\" A5=\"%.4f\" A6=\"%.4f\"/>"
                  "<ASPos A1=\"%.4f\" A2=\"%.4f\" A3=\"%.4f\" A4=\"%.4f\" A5=\"%.4f\" A6=\"%.4f\"/>",
                  q[0], q[1], q[2], q[3], q[4], q[5], qs[0], qs[1], qs[2], qs[3], qs[4], qs[5]);
  }
  std::snprintf(buf, sizeof buf,
                "<Rob Type=\"KUKA\"><RIst X=\"%.4f\" Y=\"%.4f\" Z=\"%.4f\" A=\"%.4f\" B=\"%.4f\" C=\"%.4f\"/>"
                "<RSol X=\"%.4f\" Y=\"%.4f\" Z=\"%.4f\" A=\"%.4f\" B=\"%.4f\" C=\"%.4f\"/>"
                "%s<Delay D=\"%d\"/><%s>%d</%s><IPOC>%llu</IPOC></Rob>",
                a[0], a[1], a[2], a[3], a[4], a[5], c[0], c[1], c[2], c[3], c[4], c[5], axes, delay, tags_.digin_tag.c_str(),
                vacuum_sensor_ ? (1 << tags_.digin_bit) : 0, tags_.digin_tag.c_str(), static_cast<unsigned long long>(ipoc));
  return buf;
}

void SimRobotController::run(uint64_t max_cycles) {
  const auto period_ns = static_cast<int64_t>(cfg_.cycle_ms * 1e6);
  uint64_t ipoc = 4815162342ull;
  int consecutive_late = 0;
  int64_t deadline = steadyClock().nowNs();
  char rx[2048];
  std::size_t replay_i = 0;
  // Lockstep hold: while nothing waits for time, a keep-alive packet every link_timeout / 10 of real
  // time keeps the endpoint's link watch, which runs on real time, content.
  const int64_t keepalive_ns = std::max<int64_t>(1'000'000, static_cast<int64_t>(tags_.link_timeout_ms) * 100'000);
  int64_t last_sent = 0;
  std::string last_pkt;  // the packet last sent fresh, and its IPOC
  uint64_t last_ipoc = 0;
  // A pose stepped to in this cycle is what the next packet reports, and the endpoint stamps it
  // when that packet comes: the history keeps it at that time (the next send), so a sensor that
  // looks the pose up at its own stamp sees what the cell will take the arm's pose for.
  auto reportedAt = [&] { return vclock_ ? clock_.nowNs() + period_ns : std::max(clock_.nowNs(), deadline); };
  while (!shutdown_.load()) {
    if (max_cycles > 0 && cycles_.load() >= max_cycles) break;
    if (vclock_ && vclock_->nowNs() < silent_until_ns_.load()) {
      // silenceFor() in lockstep: silent in simulated time, which goes on while the cell waits.
      if (vclock_->waitedFor()) vclock_->advanceNs(period_ns);
      else std::this_thread::sleep_for(std::chrono::microseconds(20));
      continue;
    }
    if (!vclock_ && steadyClock().nowNs() < silent_until_ns_.load()) {  // silenceFor(): nothing on the wire
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
      deadline = steadyClock().nowNs();
      continue;
    }
    // Lockstep: a cycle moves virtual time (and the arm) on only while some part of the cell
    // waits for time, and only then do packets flow (a keep-alive aside): what the cell
    // computes costs no simulated time, and the endpoint sees the same cycles on any machine.
    const bool advancing = !vclock_ || vclock_->waitedFor();
    if (!advancing && steadyClock().nowNs() - last_sent < keepalive_ns) {
      std::this_thread::sleep_for(std::chrono::microseconds(20));
      continue;
    }
    deadline += period_ns;
    // A keep-alive is the last packet again: the endpoint answers it as the same cycle, with
    // nothing stepped on, so when one falls while the cell computes cannot change what it sees.
    const bool fresh = advancing || last_pkt.empty();
    if (fresh) {
      std::lock_guard lock(mutex_);
      if (!replay_.empty()) {
        last_pkt = replay_[replay_i++ % replay_.size()];
      } else {
        last_pkt = makeRob(ipoc, consecutive_late);
      }
      last_ipoc = ipoc;
    }
    const std::string& pkt = last_pkt;
    const int64_t sent_at = steadyClock().nowNs();
    last_sent = sent_at;
    ::send(fd_, pkt.data(), pkt.size(), 0);
    cycles_.fetch_add(1);
    // Wait for the answer to this cycle until the deadline. A real
    // controller sends on its clock; when this one was itself scheduled late the endpoint still
    // gets a whole cycle from the send, so the simulator's own delays are not the endpoint's late.
    bool got = false;
    std::string ans;
    const int64_t send_delay = sent_at - (deadline - period_ns);
    // Lockstep waits as long as a busy machine may take to run the endpoint (10 s): an answer
    // that comes is never counted late there, or the run would depend on the machine's load.
    const int64_t wait_until = vclock_ ? sent_at + 10'000'000'000 : std::max(deadline, sent_at + period_ns);
    while (!got && !shutdown_.load()) {
      const int64_t left_ms = std::min<int64_t>(100, (wait_until - steadyClock().nowNs()) / 1'000'000);
      pollfd pfd{fd_, POLLIN, 0};
      const int pr = ::poll(&pfd, 1, static_cast<int>(std::max<int64_t>(0, left_ms)));
      if (pr <= 0) {
        if (steadyClock().nowNs() >= wait_until) break;
        continue;
      }
      const ssize_t n = ::recv(fd_, rx, sizeof rx - 1, MSG_DONTWAIT);
      if (n <= 0) continue;
      rx[n] = 0;
      ans.assign(rx, static_cast<std::size_t>(n));
      std::string ip;
      if (!text(ans, "IPOC", ip)) continue;
      if (replay_.empty() && ip != std::to_string(last_ipoc)) {
        std::lock_guard lock(mutex_);
        ++stats_.wrong_ipoc;
        continue;  // an answer to another cycle: late
      }
      got = true;
    }
    const int64_t reply = steadyClock().nowNs() - sent_at;
    bool stop_now = false;
    {
      std::lock_guard lock(mutex_);
      if (record_) stats_.reply_ns.push_back(got ? reply : -1);
      if (!vclock_) {
        stats_.max_send_delay_ns = std::max(stats_.max_send_delay_ns, send_delay);
        if (send_delay > period_ns / 2) ++stats_.late_sends;
      }
      if (got) {
        ++stats_.answers;
        stats_.max_reply_ns = std::max(stats_.max_reply_ns, reply);
        consecutive_late = 0;
        // A keep-alive in a lockstep hold happens at no simulated time: its answer's corrections
        // and outputs wait for the next real cycle (else when one falls between the cell's
        // command and its wait would decide the run); a stop is obeyed at once.
        if (replay_.empty() && advancing) {
          // Absolute correction relative to the start pose; HOLDON=1 keeps the last value.
          static const char* kCart[6] = {"X", "Y", "Z", "A", "B", "C"};
          static const char* kAxis[6] = {"A1", "A2", "A3", "A4", "A5", "A6"};
          for (std::size_t i = 0; i < 6; ++i) {
            double v = 0;
            if (!attr(ans, tags_.correction_tag, axis_ ? kAxis[i] : kCart[i], v)) {
              if (i == 0) ++stats_.corrections_missing;
              continue;
            }
            if (axis_) {
              if (std::abs(v) > cfg_.max_axis_correction_deg) stop_now = true;
              commanded_j_[i] = start_j_[i] + v;
            } else {
              if (std::abs(v) > cfg_.max_correction_mm) stop_now = true;
              commanded_[i] = start_[i] + v;
            }
          }
          if (axis_) commanded_ = xyzabcNear(kin_.forward(commanded_j_), commanded_);
          std::string s;
          if (!tags_.digout_tag.empty() && text(ans, tags_.digout_tag, s)) {
            const bool on = s == "1";
            if (on != vacuum_out_) {
              vacuum_out_ = on;
              const Pose flange = poseFromKuka({actual_[0], actual_[1], actual_[2], actual_[3], actual_[4], actual_[5]});
              vacuum_sensor_ = vacuum_fn_ ? vacuum_fn_(on, flange) : on;
            }
          }
        }
        std::string s;
        if (replay_.empty() && tags_.send_stop && text(ans, tags_.stop_tag, s) && s == "1") {
          stop_.store(SimRobotStop::StopRequested);
          break;
        }
      } else {
        ++stats_.late;
        ++consecutive_late;
      }
      ++stats_.cycles;
      if (stop_now) {
        stop_.store(SimRobotStop::CorrectionLimit);
        break;
      }
      if (advancing && axis_) {
        // Each joint follows its command with a speed limit; the flange pose is the FK.
        for (std::size_t i = 0; i < 6; ++i) {
          const double max_deg = std::min(cfg_.max_joint_speed_dps, kin_.config().max_speed_dps[i]) * cfg_.cycle_ms * 1e-3;
          actual_j_[i] += std::clamp(commanded_j_[i] - actual_j_[i], -max_deg, max_deg);
        }
        const Pose flange = kin_.forward(actual_j_);
        actual_ = xyzabcNear(flange, actual_);
        const int64_t t = reportedAt();
        history_.push_back({t, flange});
        if (history_.size() > 200000) history_.erase(history_.begin(), history_.begin() + 100000);
        if (motion_fn_) motion_fn_(flange);
      } else if (advancing) {
        // The arm follows the commanded pose with a speed limit per cycle.
        const double max_mm = cfg_.max_axis_speed_mps * 1e3 * cfg_.cycle_ms * 1e-3;
        double d2 = 0;
        for (int i = 0; i < 3; ++i) d2 += std::pow(commanded_[static_cast<std::size_t>(i)] - actual_[static_cast<std::size_t>(i)], 2);
        const double d = std::sqrt(d2);
        const double s = d > max_mm ? max_mm / d : 1.0;
        for (std::size_t i = 0; i < 3; ++i) actual_[i] += (commanded_[i] - actual_[i]) * s;
        for (std::size_t i = 3; i < 6; ++i) actual_[i] = commanded_[i];
        const int64_t t = reportedAt();
        history_.push_back({t, poseFromKuka({actual_[0], actual_[1], actual_[2], actual_[3], actual_[4], actual_[5]})});
        if (history_.size() > 200000) history_.erase(history_.begin(), history_.begin() + 100000);
        if (motion_fn_) motion_fn_(history_.back().T_B_E);
      }
    }
    if (consecutive_late >= cfg_.timeout_packets) {
      stop_.store(SimRobotStop::RsiTimeout);
      break;
    }
    if (fresh) ipoc += cfg_.cycle_ms >= 12 ? 12 : 4;
    if (vclock_) {
      if (advancing) vclock_->advanceNs(period_ns);
    } else {
      const int64_t now = steadyClock().nowNs();
      if (deadline > now) std::this_thread::sleep_for(std::chrono::nanoseconds(deadline - now));
      else deadline = now;  // overran: re-anchor rather than burst
    }
  }
  // Lockstep: a robot that has ended RSI (a stop, a limit, a timeout) is silent, but simulated
  // time goes on while the cell waits, so the endpoint's link watch sees the silence, until
  // the simulation shuts down.
  if (vclock_ && stop_.load() != SimRobotStop::Running) {
    while (!shutdown_.load()) {
      if (vclock_->waitedFor()) vclock_->advanceNs(period_ns);
      else std::this_thread::sleep_for(std::chrono::microseconds(20));
    }
  }
  if (stop_.load() == SimRobotStop::Running) stop_.store(SimRobotStop::Shutdown);
}

void SimRobotController::silenceFor(int ms) {
  const int64_t now = vclock_ ? vclock_->nowNs() : steadyClock().nowNs();
  silent_until_ns_.store(now + static_cast<int64_t>(ms) * 1'000'000);
}

Pose SimRobotController::flangeAt(int64_t t_ns) const {
  std::lock_guard lock(mutex_);
  const auto p = poseAt(history_, t_ns, std::numeric_limits<int64_t>::max() / 4);
  return p ? *p : history_.back().T_B_E;
}

Pose SimRobotController::flangeNow() const {
  std::lock_guard lock(mutex_);
  return history_.back().T_B_E;
}

Joints SimRobotController::jointsNow() const {
  std::lock_guard lock(mutex_);
  return actual_j_;
}

SimRobotStats SimRobotController::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

}  // namespace cell::rsi

#include "kuka_rsi/rsi_endpoint.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <spdlog/spdlog.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace cell::rsi {
namespace {

void tagOrThrow(std::array<char, kMaxTag>& dst, const std::string& name, const char* key) {
  if (!setTag(dst, name.c_str())) throw std::runtime_error(std::string("rsi.") + key + ": '" + name + "' is not a valid XML tag name");
}

uint64_t ipocValue(const RobFrame& f) noexcept {
  uint64_t v = 0;
  for (uint8_t i = 0; i < f.ipoc_len; ++i) v = v * 10 + static_cast<uint64_t>(f.ipoc[i] - '0');
  return v;
}

}  // namespace

std::array<double, 6> xyzabcNear(const Pose& p, const std::array<double, 6>& ref) noexcept {
  const KukaPose k = kukaFromPose(p);
  std::array<double, 6> v{k.x_mm, k.y_mm, k.z_mm, k.a_deg, k.b_deg, k.c_deg};
  for (int i = 3; i < 6; ++i) {
    while (v[static_cast<std::size_t>(i)] - ref[static_cast<std::size_t>(i)] > 180.0) v[static_cast<std::size_t>(i)] -= 360.0;
    while (v[static_cast<std::size_t>(i)] - ref[static_cast<std::size_t>(i)] < -180.0) v[static_cast<std::size_t>(i)] += 360.0;
  }
  return v;
}

void clampCorrection(const std::array<double, 6>& start, const std::array<double, 6>& prev, std::array<double, 6>& next,
                     const RsiConfig& cfg, bool& step_clamped, bool& ws_clamped) noexcept {
  step_clamped = false;
  ws_clamped = false;
  // Translation: the step is limited as a vector, so the direction of motion is kept.
  double d[3];
  double n2 = 0;
  for (int i = 0; i < 3; ++i) {
    d[i] = next[static_cast<std::size_t>(i)] - prev[static_cast<std::size_t>(i)];
    n2 += d[i] * d[i];
  }
  const double n = std::sqrt(n2);
  if (!std::isfinite(n)) {
    for (int i = 0; i < 3; ++i) next[static_cast<std::size_t>(i)] = prev[static_cast<std::size_t>(i)];  // hold
    step_clamped = true;
  } else if (n > cfg.limits.max_step_mm) {
    const double s = cfg.limits.max_step_mm / n;
    for (int i = 0; i < 3; ++i) next[static_cast<std::size_t>(i)] = prev[static_cast<std::size_t>(i)] + d[i] * s;
    step_clamped = true;
  }
  for (std::size_t i = 3; i < 6; ++i) {
    double a = next[i] - prev[i];
    if (!std::isfinite(a)) a = 0;
    if (std::abs(a) > cfg.limits.max_step_deg) {
      a = std::copysign(cfg.limits.max_step_deg, a);
      step_clamped = true;
    }
    next[i] = prev[i] + a;
  }
  // Workspace: the flange position start + correction stays inside the box.
  for (std::size_t i = 0; i < 3; ++i) {
    const double lo = cfg.workspace_min_m[i] * 1e3;
    const double hi = cfg.workspace_max_m[i] * 1e3;
    const double abs_mm = start[i] + next[i];
    if (abs_mm < lo || abs_mm > hi) {
      next[i] = std::min(std::max(abs_mm, lo), hi) - start[i];
      ws_clamped = true;
    }
  }
}

void clampAxisCorrection(const std::array<double, 6>& start, const std::array<double, 6>& prev, std::array<double, 6>& next,
                         const RsiConfig& cfg, bool& step_clamped, bool& limit_clamped) noexcept {
  step_clamped = false;
  limit_clamped = false;
  const double step = cfg.limits.max_axis_step_deg;
  for (std::size_t i = 0; i < 6; ++i) {
    double d = next[i] - prev[i];
    if (!std::isfinite(d)) {
      d = 0;
      step_clamped = true;
    }
    if (std::abs(d) > step) {
      d = std::copysign(step, d);
      step_clamped = true;
    }
    next[i] = prev[i] + d;
    const double abs_deg = start[i] + next[i];
    const double lo = cfg.kinematics.min_deg[i], hi = cfg.kinematics.max_deg[i];
    if (abs_deg < lo || abs_deg > hi) {
      next[i] = std::min(std::max(abs_deg, lo), hi) - start[i];
      limit_clamped = true;
    }
  }
}

RsiEndpoint::RsiEndpoint(const RsiConfig& cfg, const Clock& clock) : cfg_(cfg), clock_(clock), kin_(cfg.kinematics) {
  cfg.validate();
  tagOrThrow(rob_schema_.digin_tag, cfg.digin_tag, "digin_tag");
  tagOrThrow(sen_schema_.sentype, cfg.sentype, "sentype");
  tagOrThrow(sen_schema_.correction_tag, cfg.correctionTag(), "correction_tag");
  tagOrThrow(sen_schema_.stop_tag, cfg.stop_tag, "stop_tag");
  if (cfg.digout_tag.empty()) sen_schema_.digout_tag[0] = 0;
  else tagOrThrow(sen_schema_.digout_tag, cfg.digout_tag, "digout_tag");
  sen_schema_.axis = cfg.mode == "axis";
  rt_.axis_mode = sen_schema_.axis;
  state_.store(rt_);
  sen_schema_.send_stop = cfg.send_stop;
  std::memset(tx_, 0, sizeof tx_);
  if (cfg.standby_cpu >= 0 && cfg.cover_after_us >= 0)
    cover_ns_ = (cfg.cover_after_us > 0 ? cfg.cover_after_us : static_cast<int64_t>(cfg.cycle_ms * 250.0)) * 1000;
}

EndpointHealth RsiEndpoint::health() const {
  EndpointHealth h = health_.load();
  const uint64_t c = covered_.load(std::memory_order_relaxed);
  h.covered = c;
  h.answered += c;
  h.packets += covered_rx_.load(std::memory_order_relaxed);
  h.dropped_foreign += covered_foreign_.load(std::memory_order_relaxed);
  return h;
}

RsiEndpoint::~RsiEndpoint() { stop(); }

void RsiEndpoint::start() {
  if (running_.load()) return;
  in_addr robot{};
  if (inet_pton(AF_INET, cfg_.robot_address.c_str(), &robot) != 1)
    throw std::runtime_error("rsi.robot_address: '" + cfg_.robot_address + "' is not a numeric IPv4 address");
  robot_addr_ = robot.s_addr;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(cfg_.listen_port));
  if (inet_pton(AF_INET, cfg_.listen_address.c_str(), &addr.sin_addr) != 1)
    throw std::runtime_error("rsi.listen_address: '" + cfg_.listen_address + "' is not a numeric IPv4 address");
  fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) throw std::runtime_error(std::string("rsi: socket: ") + std::strerror(errno));
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    const int e = errno;
    ::close(fd_);
    fd_ = -1;
    throw std::runtime_error("rsi: cannot bind " + cfg_.listen_address + ":" + std::to_string(cfg_.listen_port) + ": " +
                             std::strerror(e));
  }
  socklen_t sl = sizeof addr;
  ::getsockname(fd_, reinterpret_cast<sockaddr*>(&addr), &sl);
  port_ = ntohs(addr.sin_port);
  if (cfg_.lock_memory && ::mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    spdlog::warn("rsi: mlockall failed ({}); page faults may delay answers. Grant CAP_IPC_LOCK "
                 "(LimitMEMLOCK=infinity in the systemd unit)", std::strerror(errno));
  }
  running_.store(true);
  thread_ = std::thread([this] { run(false); });
  pthread_setname_np(thread_.native_handle(), "rsi");  // as ps and top show it
  sched_report_ = configureThread(thread_, cfg_.cpu, "RSI thread");
  if (cfg_.standby_cpu >= 0) {
    standby_ = std::thread([this] { run(true); });
    pthread_setname_np(standby_.native_handle(), "rsi-standby");
    sched_report_ += ", standby on CPU " + std::to_string(cfg_.standby_cpu) + " " + configureThread(standby_, cfg_.standby_cpu, "standby RSI thread");
  }
  spdlog::info("rsi: listening on {}:{} for robot {} ({})", cfg_.listen_address, port_, cfg_.robot_address, sched_report_);
}

std::string RsiEndpoint::configureThread(std::thread& t, int cpu, const char* what) {
  // SCHED_FIFO when permitted: set it, read it back, say how to fix it when refused.
  std::string report;
  sched_param sp{};
  sp.sched_priority = cfg_.rt_priority;
  int policy = SCHED_OTHER;
  if (cfg_.rt_priority > 0) {
    const int rc = pthread_setschedparam(t.native_handle(), SCHED_FIFO, &sp);
    sched_param back{};
    pthread_getschedparam(t.native_handle(), &policy, &back);
    if (rc == 0 && policy == SCHED_FIFO && back.sched_priority == cfg_.rt_priority) {
      report = "SCHED_FIFO " + std::to_string(back.sched_priority);
    } else {
      report = std::string("SCHED_OTHER (SCHED_FIFO refused: ") + std::strerror(rc) + ")";
      spdlog::warn("rsi: real-time priority not permitted for the {} ({}); grant CAP_SYS_NICE or LimitRTPRIO={} "
                   "(the systemd unit does) to avoid late answers under load", what, std::strerror(rc), cfg_.rt_priority);
    }
  } else {
    report = "SCHED_OTHER (rt_priority 0)";
  }
  if (cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<unsigned>(cpu), &set);
    if (pthread_setaffinity_np(t.native_handle(), sizeof set, &set) != 0)
      spdlog::warn("rsi: cannot pin the {} to CPU {}", what, cpu);
  }
  return report;
}

void RsiEndpoint::stop() {
  if (!running_.exchange(false)) return;
  if (thread_.joinable()) thread_.join();
  if (standby_.joinable()) standby_.join();
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

uint64_t RsiEndpoint::sendTrajectory(const Pose* targets, int n, double max_velocity_mps) {
  const EndpointState s = state_.load();
  refusal_.clear();
  if (!s.link_up) refusal_ = "link down";
  else if (!s.have_start) refusal_ = "no RSI start pose yet";
  else if (s.stopping) refusal_ = "stopping";
  else if (n < 1 || n > Trajectory::kMaxSegments) refusal_ = "waypoint count " + std::to_string(n) + " outside 1.." + std::to_string(Trajectory::kMaxSegments);
  if (!refusal_.empty()) return 0;
  const Pose from = poseFromKuka({s.commanded[0], s.commanded[1], s.commanded[2], s.commanded[3], s.commanded[4], s.commanded[5]});
  int slot = -1;
  Trajectory* t = mailbox_.beginWrite(slot);
  if (!t) {
    refusal_ = "no free trajectory slot";
    return 0;
  }
  const uint64_t id = next_id_.fetch_add(1);
  MotionLimits limits = cfg_.limits;
  if (max_velocity_mps > 0) limits.max_velocity_mps = std::min(limits.max_velocity_mps, max_velocity_mps);
  if (!t->build(from, targets, n, limits, id)) {
    refusal_ = "trajectory could not be built";
    return 0;
  }
  if (s.axis_mode && !pathReachable(*t, s.joints_commanded)) return 0;  // the slot stays unpublished
  mailbox_.publish(slot);
  return id;
}

bool RsiEndpoint::pathReachable(const Trajectory& t, const std::array<double, 6>& from_joints) {
  // The RT thread follows the nearest IK branch cycle by cycle; check here, at a finer step
  // than any joint could jump, that such a chain exists without a branch change.
  Joints q = from_joints;
  const double dt = std::max(0.002, std::min(0.02, t.duration() / 2000.0));
  for (double ts = 0;; ts += dt) {
    const double tc = std::min(ts, t.duration());
    Joints next{};
    const IkStatus st = kin_.inverse(t.sample(tc), q, next);
    if (st != IkStatus::Ok) {
      refusal_ = std::string("pose at t=") + std::to_string(tc) + " s has no IK solution (" + toString(st) + ")";
      return false;
    }
    for (std::size_t i = 0; i < 6; ++i) {
      if (std::abs(next[i] - q[i]) > 30.0 && ts > 0) {
        refusal_ = "IK branch change at t=" + std::to_string(tc) + " s (A" + std::to_string(i + 1) + " jumps " +
                   std::to_string(next[i] - q[i]) + " deg)";
        return false;
      }
    }
    q = next;
    if (tc >= t.duration()) return true;
  }
}

void RsiEndpoint::axisCorrection(int64_t now, std::array<double, 6>& next) noexcept {
  const double ts = static_cast<double>(now - traj_t0_ns_) * 1e-9;
  Joints q{};
  const IkStatus st = kin_.inverse(active_->sample(ts), rt_.joints_commanded, q);
  if (st != IkStatus::Ok) {
    // Unreachable (sendTrajectory checked the path, so this is a changed start): hold.
    ++h_.ik_failures;
    active_ = nullptr;
    mailbox_.clearActive();
    rt_.trajectory_active = false;
    rt_.trajectory_aborted = true;
    return;
  }
  for (std::size_t i = 0; i < 6; ++i) next[i] = q[i] - rt_.joints_start[i];
  if (ts >= active_->duration()) rt_.trajectory_done = true;
}

PacketWait waitForPacket(int fd, int64_t last_rx_ns, int64_t period_ns, int64_t window_ns, int poll_ms,
                         int64_t wake_ns) noexcept {
  pollfd pfd{fd, POLLIN, 0};
  const Clock& steady = steadyClock();
  int64_t now = steady.nowNs();
  int64_t max_sleep = static_cast<int64_t>(poll_ms) * 1'000'000;
  if (wake_ns > 0) max_sleep = std::max<int64_t>(0, std::min(max_sleep, wake_ns - now));
  if (window_ns > 0 && last_rx_ns != 0) {
    int64_t due = last_rx_ns + period_ns;
    // Past that window (the packet came late, or another thread took it): the robot's next is
    // due whole periods on. Sleeping in poll() instead would not wake for packets that another
    // thread drains first, and would miss the windows until its timeout.
    if (now >= due + window_ns) due += ((now - due - window_ns) / period_ns + 1) * period_ns;
    if (now < due - window_ns) {
      const int64_t sleep = std::min(due - window_ns - now, max_sleep);
      const timespec ts{static_cast<time_t>(sleep / 1'000'000'000), static_cast<long>(sleep % 1'000'000'000)};
      if (::ppoll(&pfd, 1, &ts, nullptr) > 0) return PacketWait::Readable;
      now = steady.nowNs();
      if (now < due - window_ns) return PacketWait::Timeout;  // poll_ms or wake_ns passed: let the caller look
    }
    while (now < due + window_ns) {
      if (::poll(&pfd, 1, 0) > 0) return PacketWait::ReadableInWindow;
      now = steady.nowNs();
    }
    return PacketWait::Timeout;
  }
  const timespec ts{static_cast<time_t>(max_sleep / 1'000'000'000), static_cast<long>(max_sleep % 1'000'000'000)};
  return ::ppoll(&pfd, 1, &ts, nullptr) > 0 ? PacketWait::Readable : PacketWait::Timeout;
}

struct RsiEndpoint::RxBuffers {
  alignas(64) char rx[2][kMaxPacket + 1];
  sockaddr_in src[2];
  char cover[sizeof(HoldAnswer::prefix) + 48];
  int64_t handled_claim_ns = 0;  ///< the held-up claim this thread has covered what it could of
};

int RsiEndpoint::drainNewest(RxBuffers& b, std::size_t& len, uint64_t& robot, uint64_t& foreign) noexcept {
  int newest = -1;
  int k = 0;
  while (true) {
    socklen_t sl = sizeof(sockaddr_in);
    const ssize_t n = ::recvfrom(fd_, b.rx[k], kMaxPacket + 1, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&b.src[k]), &sl);
    if (n < 0) return newest;
    if (b.src[k].sin_addr.s_addr != robot_addr_) {
      ++foreign;
      continue;
    }
    ++robot;
    newest = k;
    len = static_cast<std::size_t>(n);
    k ^= 1;
  }
}

void RsiEndpoint::run(bool standby) noexcept {
  // Touch the stack the loop will use so that no page fault happens on the first packets.
  volatile char prefault[32 * 1024];
  for (std::size_t i = 0; i < sizeof prefault; i += 4096) prefault[i] = 0;
  RxBuffers b{};
  const int poll_ms = std::max(1, std::min(cfg_.link_timeout_ms / 4, 20));
  const int64_t period_ns = static_cast<int64_t>(cfg_.cycle_ms * 1e6);
  // The standby sleeps in poll() only: busy polling is the primary's, on its own CPU.
  const int64_t window_ns = standby ? 0 : static_cast<int64_t>(cfg_.busy_poll_us) * 1000;
  while (running_.load(std::memory_order_acquire)) {
    const PacketWait w = waitForPacket(fd_, wait_hint_ns_.load(std::memory_order_relaxed), period_ns, window_ns, poll_ms,
                                       coverWake(steadyClock().nowNs(), period_ns, b.handled_claim_ns));
    if (!claim()) {
      // The other thread is serving (or about to drain what woke us): cover its cycle if it is
      // held up, and look again shortly.
      tryCover(b);
      const timespec nap{0, 20'000};
      ::nanosleep(&nap, nullptr);
      continue;
    }
    serve(w != PacketWait::Timeout, w == PacketWait::ReadableInWindow, standby, b);
    release();
  }
}

void RsiEndpoint::serve(bool readable, bool busy_polled, bool standby, RxBuffers& b) noexcept {
  const int64_t link_timeout_ns = static_cast<int64_t>(cfg_.link_timeout_ms) * 1'000'000;
  const int64_t now_steady = steadyClock().nowNs();
  if (!readable) {
    if (rt_.link_up && now_steady - last_rx_ns_ > link_timeout_ns) {
      // The robot went silent: hold. A returning robot starts a new RSI session.
      rt_.link_up = false;
      rt_.have_start = false;
      active_ = nullptr;
      mailbox_.clearActive();
      rt_.trajectory_active = false;
      ++h_.link_losses;
      wait_hint_ns_.store(0, std::memory_order_relaxed);
      anchor_ns_ = 0;
      state_.store(rt_);
      health_.store(h_);
    }
    return;
  }
  std::size_t newest_len = 0;
  uint64_t robot = 0, foreign = 0;
  const int newest = drainNewest(b, newest_len, robot, foreign);
  h_.packets += robot;
  h_.dropped_foreign += foreign;
  if (robot > 1) h_.stale_skipped += robot - 1;
  if (newest < 0) {
    health_.store(h_);  // foreign datagrams only, or the other thread drained it first
    return;
  }
  if (cover_ns_ > 0) {
    // Packets the other thread covered while this one was away were never seen here.
    const uint64_t c = covered_ipoc_.exchange(0, std::memory_order_acq_rel);
    if (c > last_ipoc_) {
      last_ipoc_ = c;
      tx_len_ = 0;
    }
  }
  if (busy_polled) ++h_.busy_polled;
  if (standby) ++h_.standby_answered;
  serving_standby_ = standby;
  serving_busy_polled_ = busy_polled;
  cycle(b.rx[newest], newest_len, &b.src[newest], sizeof(sockaddr_in), now_steady);
  wait_hint_ns_.store(rt_.link_up ? scheduleAnchor(now_steady, busy_polled) : 0, std::memory_order_relaxed);
}

int64_t RsiEndpoint::scheduleAnchor(int64_t rx_ns, bool busy_polled) noexcept {
  anchor_ns_ = nextScheduleAnchor(anchor_ns_, rx_ns, busy_polled, static_cast<int64_t>(cfg_.cycle_ms * 1e6),
                                  static_cast<int64_t>(cfg_.busy_poll_us) * 1000, late_run_);
  return anchor_ns_;
}

int64_t nextScheduleAnchor(int64_t anchor_ns, int64_t rx_ns, bool busy_polled, int64_t period_ns, int64_t window_ns,
                           int& late_run) noexcept {
  if (anchor_ns == 0 || window_ns == 0 || period_ns <= 0 || rx_ns - anchor_ns > 100 * period_ns) {
    late_run = 0;
    return rx_ns;
  }
  // The slot nearest the arrival (packets the robot skipped leave whole periods).
  const int64_t k = std::max<int64_t>(1, (rx_ns - anchor_ns + period_ns / 2) / period_ns);
  const int64_t expected = anchor_ns + k * period_ns;
  if (busy_polled || rx_ns < expected) {
    late_run = 0;
    return rx_ns;
  }
  if (rx_ns - expected <= window_ns) {
    late_run = 0;
    return expected;
  }
  if (++late_run >= 3) {
    late_run = 0;
    return rx_ns;
  }
  return expected;
}

void RsiEndpoint::cycle(const char* data, std::size_t len, const void* src, unsigned src_len, int64_t rx_ns) noexcept {
  RobFrame f;
  const ParseResult pr = parseRob(data, len, rob_schema_, f);
  ++h_.parse_result[static_cast<std::size_t>(pr)];
  const int64_t now = clock_.nowNs();
  if (last_rx_ns_ != 0) h_.max_gap_ns = std::max(h_.max_gap_ns, rx_ns - last_rx_ns_);
  last_rx_ns_ = rx_ns;
  rt_.last_rx_ns = rx_ns;
  if (!rt_.link_up) {
    rt_.link_up = true;
    ++rt_.session;
    rt_.have_start = false;
    tx_len_ = 0;
  }
  bool answerable = pr == ParseResult::Ok;
  if (pr != ParseResult::Ok) {
    ++h_.parse_errors;
    answerable = f.ipoc_len > 0;  // still answer a packet whose IPOC we have, holding position
  }
  if (!answerable) {
    state_.store(rt_);
    health_.store(h_);
    return;
  }
  if (f.has_delay && f.delay > 0) {
    ++h_.late_seen;
    h_.max_delay = std::max(h_.max_delay, f.delay);
  }
  const uint64_t ipoc = ipocValue(f);
  // The packet just answered, again (a duplicated datagram; a lockstep keep-alive): the same
  // cycle, so the same answer, with nothing stepped on. A pending stop is the exception.
  if (last_ipoc_ != 0 && ipoc == last_ipoc_) {
    ++h_.duplicates;
    if (pr == ParseResult::Ok && tx_len_ > 0 && !(stop_request_.load(std::memory_order_acquire) && !rt_.stopping)) {
      reply(src, src_len, rx_ns, tx_len_);
      return;
    }
  } else if (last_ipoc_ != 0) {
    const int64_t step = static_cast<int64_t>(ipoc - last_ipoc_);
    if (ipoc_step_ == 0 && step > 0) ipoc_step_ = step;
    else if (step != ipoc_step_) ++h_.ipoc_gaps;
  }
  last_ipoc_ = ipoc;
  const uint64_t fresh = fresh_.load(std::memory_order_relaxed) + 1;  // one writer: no read-modify-write
  fresh_.store(fresh, std::memory_order_relaxed);
  uint64_t turn = 0;  // this cycle's turn_ (0: no cover)
  if (cover_ns_ > 0) {
    turn = fresh << 2;
    PendingCycle p;
    p.seq = fresh;
    p.session = rt_.session;
    p.addr = static_cast<const sockaddr_in*>(src)->sin_addr.s_addr;
    p.port = static_cast<const sockaddr_in*>(src)->sin_port;
    p.ipoc_len = static_cast<uint8_t>(std::min<std::size_t>(f.ipoc_len, sizeof p.ipoc - 1));
    std::memcpy(p.ipoc, f.ipoc.data(), p.ipoc_len);
    pending_.store(p);
    turn_.store(turn | kPending, std::memory_order_release);
  }
  if (stall_at_.load(std::memory_order_acquire) == fresh) {  // fault injection (tests)
    const int us = stall_us_.load(std::memory_order_relaxed);
    const timespec stall{us / 1'000'000, (us % 1'000'000) * 1000L};
    ::nanosleep(&stall, nullptr);
  }
  // What the robot holds if this cycle is covered: the step is taken back (see below).
  const std::array<double, 6> corr_before = last_corr_;
  const std::array<double, 6> commanded_before = rt_.commanded;
  const std::array<double, 6> joints_before = rt_.joints_commanded;
  const bool done_before = rt_.trajectory_done;
  const bool ok = pr == ParseResult::Ok;
  if (sen_schema_.axis) {
    const bool have_axis = ok && (f.has_aipos || f.has_aspos);
    if (have_axis) {
      rt_.joints_actual = f.has_aipos ? f.aipos : f.aspos;
      if (!rt_.have_start) {
        rt_.joints_start = f.has_aspos ? f.aspos : f.aipos;
        rt_.joints_commanded = rt_.joints_start;
        const Pose start = kin_.forward(rt_.joints_start);
        rt_.start = xyzabcNear(start, f.has_rist ? f.rist : std::array<double, 6>{});
        rt_.commanded = rt_.start;
        last_corr_ = {};
        rt_.have_start = true;
      }
      rt_.actual = f.has_rist ? f.rist : xyzabcNear(kin_.forward(rt_.joints_actual), rt_.start);
      if (!poses_.push(PoseSample{now, rt_.actual})) poses_dropped_.fetch_add(1, std::memory_order_relaxed);
    } else if (ok) {
      ++h_.missing_axis;
    }
    if (ok && !f.has_rist) ++h_.missing_rist;
  } else if (ok && f.has_rist) {
    rt_.actual = f.rist;
    if (!poses_.push(PoseSample{now, f.rist})) poses_dropped_.fetch_add(1, std::memory_order_relaxed);
    if (!rt_.have_start) {
      rt_.start = f.rist;
      rt_.commanded = f.rist;
      last_corr_ = {};
      rt_.have_start = true;
    }
  } else if (ok) {
    ++h_.missing_rist;
  }
  if (ok && f.has_digin) rt_.vacuum_sensor = ((f.digin >> cfg_.digin_bit) & 1u) != 0;
  if (stop_request_.load(std::memory_order_acquire)) rt_.stopping = true;
  if (hold_request_.exchange(false, std::memory_order_acq_rel) || rt_.stopping) {
    active_ = nullptr;
    mailbox_.clearActive();
    rt_.trajectory_active = false;
  }
  bool changed = false;
  const Trajectory* t = rt_.stopping ? nullptr : mailbox_.take(changed);
  if (changed && t) {
    active_ = t;
    traj_t0_ns_ = now;
    rt_.trajectory_id = t->id();
    rt_.trajectory_done = false;
    rt_.trajectory_aborted = false;
    rt_.trajectory_active = true;
  }
  std::array<double, 6> next = last_corr_;
  if (active_ && rt_.have_start && sen_schema_.axis) {
    axisCorrection(now, next);
  } else if (active_ && rt_.have_start) {
    const double ts = static_cast<double>(now - traj_t0_ns_) * 1e-9;
    const std::array<double, 6> target = xyzabcNear(active_->sample(ts), rt_.start);
    for (std::size_t i = 0; i < 6; ++i) next[i] = target[i] - rt_.start[i];
    if (ts >= active_->duration()) rt_.trajectory_done = true;
  }
  bool step_clamped = false, ws_clamped = false;
  if (rt_.have_start && sen_schema_.axis) {
    clampAxisCorrection(rt_.joints_start, last_corr_, next, cfg_, step_clamped, ws_clamped);
    h_.clamped_joint_limits += ws_clamped ? 1 : 0;
  } else if (rt_.have_start) {
    clampCorrection(rt_.start, last_corr_, next, cfg_, step_clamped, ws_clamped);
    h_.clamped_workspace += ws_clamped ? 1 : 0;
  }
  h_.clamped_steps += step_clamped ? 1 : 0;
  // A trajectory is done only when the clamped command has reached its end.
  if (rt_.trajectory_done && step_clamped) rt_.trajectory_done = false;
  last_corr_ = next;
  if (sen_schema_.axis) {
    if (rt_.have_start) {
      for (std::size_t i = 0; i < 6; ++i) rt_.joints_commanded[i] = rt_.joints_start[i] + next[i];
      rt_.commanded = xyzabcNear(kin_.forward(rt_.joints_commanded), rt_.start);
    }
  } else {
    for (std::size_t i = 0; i < 6; ++i) rt_.commanded[i] = rt_.start[i] + next[i];
  }
  SenFrame sen;
  if (rt_.have_start) sen.correction = next;
  sen.digout = vacuum_.load(std::memory_order_acquire);
  sen.stop = rt_.stopping;
  const std::size_t n = writeSen(sen_schema_, sen, f.ipoc.data(), f.ipoc_len, tx_, sizeof tx_);
  if (turn != 0) {
    uint64_t expect = turn | kPending;
    if (!turn_.compare_exchange_strong(expect, turn | kSent, std::memory_order_acq_rel, std::memory_order_acquire)) {
      // Covered while this thread was away: the robot got the last answer again, so the step
      // is taken back and the next cycle's clamp starts from what the robot holds.
      last_corr_ = corr_before;
      rt_.commanded = commanded_before;
      rt_.joints_commanded = joints_before;
      rt_.trajectory_done = done_before;
      tx_len_ = 0;
      state_.store(rt_);
      cycles_.push(CycleSample{rx_ns, steadyClock().nowNs() - rx_ns, serving_standby_, serving_busy_polled_, true});
      health_.store(h_);
      return;
    }
  }
  state_.store(rt_);  // before the answer leaves: what observers read matches what the robot gets
  tx_len_ = n;
  reply(src, src_len, rx_ns, n);
  constexpr std::size_t kSuffix = sizeof("</IPOC></Sen>") - 1;
  if (turn != 0 && n > f.ipoc_len + kSuffix && n - f.ipoc_len - kSuffix <= sizeof(HoldAnswer::prefix)) {
    HoldAnswer a;
    a.session = rt_.session;
    a.prefix_len = static_cast<uint32_t>(n - f.ipoc_len - kSuffix);
    std::memcpy(a.prefix, tx_, a.prefix_len);
    hold_answer_.store(a);
  }
}

int64_t RsiEndpoint::coverWake(int64_t now, int64_t period_ns, int64_t handled_claim_ns) const noexcept {
  if (cover_ns_ == 0) return 0;
  // The other thread at it: look when it has held the claim too long (at once if that has passed).
  const int64_t since = claim_ns_.load(std::memory_order_relaxed);
  if (since != kNotClaimed && since != handled_claim_ns) return std::max(since + cover_ns_, now + 1);
  // Else a cover_after after the next packet is due: by then its cycle should have been answered.
  const int64_t hint = wait_hint_ns_.load(std::memory_order_relaxed);
  if (hint == 0 || period_ns <= 0) return 0;
  int64_t due = hint + period_ns;
  if (due + cover_ns_ <= now) due += ((now - due - cover_ns_) / period_ns + 1) * period_ns;
  return due + cover_ns_;
}

bool RsiEndpoint::sendCover(const HoldAnswer& a, const char* ipoc, std::size_t ipoc_len, uint32_t addr, uint16_t port,
                            char* buf) noexcept {
  static constexpr char kSuffix[] = "</IPOC></Sen>";
  std::memcpy(buf, a.prefix, a.prefix_len);
  std::memcpy(buf + a.prefix_len, ipoc, ipoc_len);
  std::memcpy(buf + a.prefix_len + ipoc_len, kSuffix, sizeof kSuffix - 1);
  const std::size_t n = a.prefix_len + ipoc_len + sizeof kSuffix - 1;
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_addr.s_addr = addr;
  to.sin_port = port;
  if (::sendto(fd_, buf, n, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to) != static_cast<ssize_t>(n)) return false;
  covered_.fetch_add(1, std::memory_order_relaxed);
  uint64_t v = 0;
  for (std::size_t i = 0; i < ipoc_len; ++i) v = v * 10 + static_cast<uint64_t>(ipoc[i] - '0');
  uint64_t prev = covered_ipoc_.load(std::memory_order_relaxed);
  while (v > prev && !covered_ipoc_.compare_exchange_weak(prev, v, std::memory_order_acq_rel)) {}
  return true;
}

void RsiEndpoint::tryCover(RxBuffers& b) noexcept {
  if (cover_ns_ == 0) return;
  // Only a holder stopped for cover_after: a thread at work answers within microseconds.
  const int64_t since = claim_ns_.load(std::memory_order_relaxed);
  if (since == kNotClaimed || steadyClock().nowNs() - since < cover_ns_) return;
  b.handled_claim_ns = since;
  // The last answer is repeated only inside its RSI session: a new one starts from a new pose,
  // against which the old correction would be a jump.
  const uint64_t t = turn_.load(std::memory_order_acquire);
  PendingCycle p;
  HoldAnswer a;
  if (!pending_.tryLoad(p) || !hold_answer_.tryLoad(a) || a.prefix_len == 0 || a.session != p.session) return;
  if ((t & 3) == kPending && p.seq == t >> 2) {
    // Whoever moves the turn on sends; the holder checks the same word before its own send.
    uint64_t expect = t;
    if (turn_.compare_exchange_strong(expect, (t & ~uint64_t{3}) | kCovered, std::memory_order_acq_rel))
      sendCover(a, p.ipoc, p.ipoc_len, p.addr, p.port, b.cover);
  }
  // What the robot sends while the holder is away is answered the same way (the newest): also
  // when the holder was stopped after its own send had begun, whose cycle is not covered.
  std::size_t newest_len = 0;
  uint64_t robot = 0, foreign = 0;
  const int newest = drainNewest(b, newest_len, robot, foreign);
  covered_rx_.fetch_add(robot, std::memory_order_relaxed);
  covered_foreign_.fetch_add(foreign, std::memory_order_relaxed);
  if (newest < 0) return;
  RobFrame f;
  parseRob(b.rx[newest], newest_len, rob_schema_, f);
  if (f.ipoc_len > 0) sendCover(a, f.ipoc.data(), f.ipoc_len, b.src[newest].sin_addr.s_addr, b.src[newest].sin_port, b.cover);
}

void RsiEndpoint::reply(const void* src, unsigned src_len, int64_t rx_ns, std::size_t n) noexcept {
  const ssize_t sent = n ? ::sendto(fd_, tx_, n, 0, static_cast<const sockaddr*>(src), src_len) : -1;
  if (sent == static_cast<ssize_t>(n) && n > 0) ++h_.answered;
  else ++h_.send_errors;
  const int64_t took = steadyClock().nowNs() - rx_ns;
  cycles_.push(CycleSample{rx_ns, took, serving_standby_, serving_busy_polled_});
  h_.max_reply_ns = std::max(h_.max_reply_ns, took);
  const auto us = static_cast<uint64_t>(std::max<int64_t>(1, took / 1000));
  const int bin = std::min(15, 63 - __builtin_clzll(us));
  ++h_.reply_hist[static_cast<std::size_t>(bin)];
  health_.store(h_);
}

}  // namespace cell::rsi

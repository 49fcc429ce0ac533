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

RsiEndpoint::RsiEndpoint(const RsiConfig& cfg, const Clock& clock)
    : cfg_(cfg), clock_(clock), kin_(cfg.kinematics), rsi_(cfg, kin_) {
  publishState();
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

uint64_t RsiEndpoint::sendTrajectory(const Pose* targets, int n, double max_velocity_mps, const SegmentOptions* options) {
  const EndpointState s = state_.load();
  refusal_.clear();
  if (!s.link_up) refusal_ = "link down";
  else if (!s.have_start) refusal_ = "no RSI start pose yet";
  else if (s.stopping || stop_request_.load(std::memory_order_acquire)) refusal_ = "stopping";
  else if (s.ramping) refusal_ = "the arm is still decelerating from a hold";
  else if (n < 1 || n > Trajectory::kMaxSegments) refusal_ = "waypoint count " + std::to_string(n) + " outside 1.." + std::to_string(Trajectory::kMaxSegments);
  if (!refusal_.empty() || !targetsInside(targets, n)) return 0;
  const Pose from = poseFromKuka({s.commanded[0], s.commanded[1], s.commanded[2], s.commanded[3], s.commanded[4], s.commanded[5]});
  int slot = -1;
  Trajectory* t = mailbox_.beginWrite(slot);
  if (!t) {
    refusal_ = "no free trajectory slot";
    return 0;
  }
  const uint64_t id = next_id_.fetch_add(1);
  const MotionLimits limits = rsi_.trajectoryLimits(max_velocity_mps);
  if (!t->build(from, targets, n, limits, id, options)) {
    refusal_ = "trajectory could not be built";
    return 0;
  }
  if (s.axis_mode) {
    // The joints too stay below their step limit: a path that asks a joint to move faster
    // (near the wrist singularity a small turn of the flange is a large one of A4 and A6) is
    // slowed down as a whole, so the clamp never shapes it.
    double rate = 0;
    if (!axisPathReachable(kin_, *t, s.joints_commanded, refusal_, &rate)) return 0;  // the slot stays unpublished
    const double f = axisSlowdown(cfg_, rate);
    if (f < 1.0) {
      const MotionLimits slow = slowedBy(limits, f);
      if (!t->build(from, targets, n, slow, id, options) || !axisPathReachable(kin_, *t, s.joints_commanded, refusal_)) return 0;
    }
  }
  mailbox_.publish(slot);
  return id;
}

bool RsiEndpoint::targetsInside(const Pose* targets, int n) {
  // Refused, not clamped: a target the workspace box would cut is not the target.
  const CycleLimits& l = rsi_.limits();
  for (int i = 0; i < n; ++i) {
    if (!targets[i].matrix().allFinite()) {
      refusal_ = "target " + std::to_string(i + 1) + " is not finite";
      return false;
    }
    const Eigen::Vector3d p = targets[i].translation() * 1e3;
    for (Eigen::Index k = 0; k < 3; ++k) {
      const auto j = static_cast<std::size_t>(k);
      if (p[k] < l.box_min_mm[j] - 1e-6 || p[k] > l.box_max_mm[j] + 1e-6) {
        char b[200];
        std::snprintf(b, sizeof b, "target %d at (%.6g, %.6g, %.6g) mm is outside the workspace box (rsi.workspace_min_m/max_m, %c in [%.1f, %.1f] mm)",
                      i + 1, p[0], p[1], p[2], "XYZ"[k], l.box_min_mm[j], l.box_max_mm[j]);
        refusal_ = b;
        return false;
      }
    }
  }
  return true;
}

void RsiEndpoint::publishState() noexcept {
  EndpointState e;
  e.link_up = link_up_;
  e.session = session_;
  e.have_start = cs_.have_start;
  e.trajectory_active = cs_.m.active != nullptr;
  e.trajectory_id = cs_.m.trajectory_id;
  e.trajectory_done = cs_.m.trajectory_done;
  e.trajectory_failed = cs_.m.trajectory_failed;
  e.failure = cs_.m.failure;
  e.hold_reason = cs_.hold_reason;
  e.outside_limits = cs_.outside_limits;
  e.ramping = cs_.m.ramping;
  e.stopping = cs_.m.stopping;
  e.vacuum_sensor = cs_.vacuum_sensor;
  e.actual = cs_.actual;
  e.commanded = cs_.m.commanded;
  e.start = cs_.start;
  e.axis_mode = rsi_.axisMode();
  e.joints_actual = cs_.joints_actual;
  e.joints_commanded = cs_.m.joints_commanded;
  e.joints_start = cs_.joints_start;
  e.last_rx_ns = last_rx_ns_;
  state_.store(e);
}

int64_t nextPacketDue(int64_t now_ns, int64_t last_rx_ns, int64_t period_ns, int64_t window_ns) noexcept {
  int64_t due = last_rx_ns + period_ns;
  if (period_ns > 0 && now_ns >= due + window_ns) due += ((now_ns - due - window_ns) / period_ns + 1) * period_ns;
  return due;
}

PacketWait waitForPacket(int fd, int64_t last_rx_ns, int64_t period_ns, int64_t window_ns, int poll_ms,
                         int64_t wake_ns) noexcept {
  pollfd pfd{fd, POLLIN, 0};
  const Clock& steady = steadyClock();
  int64_t now = steady.nowNs();
  int64_t max_sleep = static_cast<int64_t>(poll_ms) * 1'000'000;
  if (wake_ns > 0) max_sleep = std::max<int64_t>(0, std::min(max_sleep, wake_ns - now));
  if (window_ns > 0 && last_rx_ns != 0) {
    // Past the expected packet's window (it came late, or another thread took it), the robot's
    // next is due whole periods on. Sleeping in poll() instead would not wake for packets that
    // another thread drains first, and would miss the windows until its timeout.
    const int64_t due = nextPacketDue(now, last_rx_ns, period_ns, window_ns);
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

int RsiEndpoint::drainNewest(RxBuffers& b, std::size_t& len, Drained& d) noexcept {
  // At most kMaxDrain datagrams a turn: a flood cannot keep this thread here. Once the
  // session's first valid packet has set the robot's port, only that address and port count.
  const uint16_t port = robot_port_.load(std::memory_order_relaxed);
  int newest = -1;
  int k = 0;
  for (int i = 0; i < kMaxDrain; ++i) {
    socklen_t sl = sizeof(sockaddr_in);
    const ssize_t n = ::recvfrom(fd_, b.rx[k], kMaxPacket + 1, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&b.src[k]), &sl);
    if (n < 0) return newest;
    if (b.src[k].sin_addr.s_addr != robot_addr_ || (port != 0 && b.src[k].sin_port != port)) {
      ++d.foreign;
      continue;
    }
    ++d.robot;
    newest = k;
    len = static_cast<std::size_t>(n);
    k ^= 1;
  }
  d.bounded = true;
  return newest;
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

void RsiEndpoint::loseLink() noexcept {
  // The robot went silent: it stops on its own (RSI's timeout). A returning robot starts a new
  // RSI session, from any port of its address.
  link_up_ = false;
  cs_.have_start = false;
  cs_.m.active = nullptr;
  mailbox_.settle(nullptr);
  robot_port_.store(0, std::memory_order_relaxed);
  ++h_.link_losses;
  wait_hint_ns_.store(0, std::memory_order_relaxed);
  anchor_ns_ = 0;
  publishState();
  health_.store(h_);
}

void RsiEndpoint::serve(bool readable, bool busy_polled, bool standby, RxBuffers& b) noexcept {
  const int64_t link_timeout_ns = static_cast<int64_t>(cfg_.link_timeout_ms) * 1'000'000;
  const int64_t now_steady = steadyClock().nowNs();
  if (!readable) {
    // Silence is measured on the cell clock: in real time the same as the steady clock; in
    // lockstep, virtual time, so a simulated robot that was only not scheduled (a busy
    // machine) is not a lost link, while one that is silent in simulated time is.
    if (link_up_ && clock_.nowNs() - last_rx_cell_ns_ > link_timeout_ns) loseLink();
    return;
  }
  std::size_t newest_len = 0;
  Drained d;
  const int newest = drainNewest(b, newest_len, d);
  h_.packets += d.robot;
  h_.dropped_foreign += d.foreign;
  if (d.bounded) ++h_.drain_bounded;
  if (d.robot > 1) h_.stale_skipped += d.robot - 1;
  if (newest < 0) {
    health_.store(h_);  // foreign datagrams only, or the other thread drained it first
    return;
  }
  if (cover_ns_ > 0) {
    // Packets the other thread covered while this one was away were never seen here.
    const uint64_t c = covered_ipoc_.exchange(0, std::memory_order_acq_rel);
    if (c > cs_.last_ipoc) {
      cs_.last_ipoc = c;
      cs_.tx_len = 0;
    }
  }
  if (busy_polled) ++h_.busy_polled;
  if (standby) ++h_.standby_answered;
  serving_standby_ = standby;
  serving_busy_polled_ = busy_polled;
  cycle(b.rx[newest], newest_len, &b.src[newest], sizeof(sockaddr_in), now_steady);
  wait_hint_ns_.store(link_up_ ? scheduleAnchor(now_steady, busy_polled) : 0, std::memory_order_relaxed);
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
  const ParseResult pr = parseRob(data, len, rsi_.robSchema(), f);
  const int64_t now = clock_.nowNs();
  // A packet after a silence longer than the link timeout (on the cell clock) begins a new
  // session even when no wait timed out in between (a thread that was not scheduled, or
  // lockstep, where a silence in simulated time can pass between two real-time wake-ups).
  if (link_up_ && now - last_rx_cell_ns_ > static_cast<int64_t>(cfg_.link_timeout_ms) * 1'000'000) loseLink();
  if (last_rx_ns_ != 0) h_.max_gap_ns = std::max(h_.max_gap_ns, rx_ns - last_rx_ns_);
  last_rx_ns_ = rx_ns;
  last_rx_cell_ns_ = now;
  if (!link_up_) {
    link_up_ = true;
    ++session_;
    RsiCycle::newSession(cs_);
  }
  const auto* from = static_cast<const sockaddr_in*>(src);
  if (pr == ParseResult::Ok && robot_port_.load(std::memory_order_relaxed) == 0)
    robot_port_.store(from->sin_port, std::memory_order_relaxed);
  if (f.ipoc_len == 0) {  // no IPOC: nothing can be answered; counted
    rsi_.step(cs_, pr, f, CycleRequests{});
    static_cast<CycleCounters&>(h_) = cs_.n;
    publishState();
    health_.store(h_);
    return;
  }
  const uint64_t fresh = fresh_.load(std::memory_order_relaxed) + 1;  // one writer: no read-modify-write
  fresh_.store(fresh, std::memory_order_relaxed);
  uint64_t turn = 0;  // this cycle's turn_ (0: no cover)
  if (cover_ns_ > 0) {
    turn = fresh << 2;
    PendingCycle p;
    p.seq = fresh;
    p.session = session_;
    p.addr = from->sin_addr.s_addr;
    p.port = from->sin_port;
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
  // A trajectory stays on offer until a fresh cycle decides on it (takes or refuses it): a
  // repeated packet (a keep-alive, a duplicate) answers again and decides nothing.
  bool newly = false;
  const Trajectory* on_offer = mailbox_.offer(newly);
  CycleRequests req;
  req.offered = on_offer;
  req.hold = hold_request_.load(std::memory_order_acquire);
  req.stop = stop_request_.load(std::memory_order_acquire);
  req.vacuum = vacuum_.load(std::memory_order_acquire);
  const MotionState before = cs_.m;  // what the robot holds if this cycle is covered
  const CycleResult r = rsi_.step(cs_, pr, f, req);
  if (r.fresh && req.hold) hold_request_.store(false, std::memory_order_release);
  if (r.fresh) mailbox_.settle(cs_.m.active);
  if (r.pose_valid && !poses_.push(PoseSample{now, cs_.actual})) poses_dropped_.fetch_add(1, std::memory_order_relaxed);
  static_cast<CycleCounters&>(h_) = cs_.n;
  if (turn != 0) {
    uint64_t expect = turn | kPending;
    if (!turn_.compare_exchange_strong(expect, turn | kSent, std::memory_order_acq_rel, std::memory_order_acquire)) {
      // Covered while this thread was away: the robot got the last answer again, so the step
      // is taken back and the next cycle's clamp starts from what the robot holds. The
      // decisions of the cycle (a hold, a refusal, the trajectory taken) stand.
      MotionState& m = cs_.m;
      m.corr = before.corr;
      m.vel = before.vel;
      m.acc = before.acc;
      m.commanded = before.commanded;
      m.joints_commanded = before.joints_commanded;
      if (m.active && m.traj_cycles > 0) --m.traj_cycles;
      m.trajectory_done = before.trajectory_done && before.trajectory_id == m.trajectory_id;
      cs_.tx_len = 0;
      publishState();
      cycles_.push(CycleSample{rx_ns, steadyClock().nowNs() - rx_ns, serving_standby_, serving_busy_polled_, true});
      health_.store(h_);
      return;
    }
  }
  publishState();  // before the answer leaves: what observers read matches what the robot gets
  const std::size_t n = r.len;
  reply(src, src_len, rx_ns, n);
  constexpr std::size_t kSuffix = sizeof("</IPOC></Sen>") - 1;
  if (turn != 0 && n > f.ipoc_len + kSuffix && n - f.ipoc_len - kSuffix <= sizeof(HoldAnswer::prefix)) {
    HoldAnswer a;
    a.session = session_;
    a.prefix_len = static_cast<uint32_t>(n - f.ipoc_len - kSuffix);
    std::memcpy(a.prefix, cs_.tx, a.prefix_len);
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
  Drained d;
  const int newest = drainNewest(b, newest_len, d);
  covered_rx_.fetch_add(d.robot, std::memory_order_relaxed);
  covered_foreign_.fetch_add(d.foreign, std::memory_order_relaxed);
  if (newest < 0) return;
  RobFrame f;
  parseRob(b.rx[newest], newest_len, rsi_.robSchema(), f);
  if (f.ipoc_len > 0) sendCover(a, f.ipoc.data(), f.ipoc_len, b.src[newest].sin_addr.s_addr, b.src[newest].sin_port, b.cover);
}

void RsiEndpoint::reply(const void* src, unsigned src_len, int64_t rx_ns, std::size_t n) noexcept {
  const ssize_t sent = n ? ::sendto(fd_, cs_.tx, n, 0, static_cast<const sockaddr*>(src), src_len) : -1;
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

#pragma once
// The real-time RSI endpoint: its own thread answers every <Rob> packet of the configured
// robot with one <Sen> that echoes its IPOC.
//
// Real-time path (the RSI thread, after start()): receives, parses, runs the pure cycle
// function (kuka_rsi/rsi_cycle.h: checks, trajectory, ramps, limits, the <Sen> text) and sends. It allocates nothing, takes no lock, logs nothing and
// throws nothing; it blocks only in poll() on its socket. Hand-offs are lock-free: the
// trajectory mailbox, atomics for commands and counters, a seqlock for the published state
// and an SPSC ring of pose samples.
//
// With rsi.standby_cpu a second thread on another CPU waits for the same packets. The two take
// turns through one atomic claim: the thread that gets it drains the socket and runs the cycle;
// the other does not touch the cycle's state and never blocks on the claim (it naps 20 us and
// looks at the socket again). One of them at a time is "the RT thread" of every hand-off above.
// A thread that has held the claim rsi.cover_after_us (it was stopped mid-cycle) is covered by
// the other: the cycle it has not answered yet, and the packets that come meanwhile, get the
// last answer again with their own IPOC (the robot holds). One compare-exchange decides which of
// the two sends a cycle's answer; the covering thread reads the cycle's state only through
// seqlocks and never waits on them. The thread that comes back to a covered cycle takes back its
// motion step, so what the robot got is what the next cycle's step clamp starts from.
//
// Non-real-time side (any other thread): start/stop, sendTrajectory, hold, requestStop,
// setVacuum, state(), health(), popPose(). start() throws std::runtime_error on setup errors
// (bind, bad address); nothing throws afterwards.
#include <atomic>
#include <cstdint>
#include <string>
#include <thread>

#include "common/clock.h"
#include "common/geometry.h"
#include "kuka_rsi/config.h"
#include "kuka_rsi/kinematics.h"
#include "kuka_rsi/lockfree.h"
#include "kuka_rsi/rsi_cycle.h"
#include "kuka_rsi/rsi_message.h"
#include "kuka_rsi/trajectory.h"

namespace cell::rsi {

/// A stamped flange pose as reported by the robot (RIst), KUKA units.
struct PoseSample {
  int64_t stamp_ns = 0;
  std::array<double, 6> xyzabc{};
};

/// Timing of one answered cycle, for diagnostics (rsi-probe, rsi-bench).
struct CycleSample {
  int64_t rx_ns = 0;     ///< steady clock at reception
  int64_t reply_ns = 0;  ///< reception to send
  bool standby = false;  ///< answered by the standby thread
  bool busy_polled = false;  ///< seen while busy polling
  bool covered = false;  ///< not sent by this thread: the other covered the cycle (reply_ns: until the thread was back)
};

/// Published by the RT thread every cycle.
struct EndpointState {
  bool link_up = false;
  uint64_t session = 0;             ///< counts link-ups: a change means the robot went silent in between
  bool have_start = false;          ///< the RSI start pose has been latched
  bool trajectory_active = false;
  uint64_t trajectory_id = 0;       ///< the active (or last finished) trajectory
  bool trajectory_done = false;
  bool trajectory_failed = false;   ///< refused or ended short of its target: `failure` says why
  HoldReason failure = HoldReason::None;
  HoldReason hold_reason = HoldReason::None;  ///< why the session holds (start outside, bad values, a stop)
  bool outside_limits = false;      ///< the session started outside the workspace box or the joint limits
  bool ramping = false;             ///< decelerating to rest (hold, stop, a refused motion)
  bool stopping = false;            ///< Stop=1 is being sent
  bool vacuum_sensor = false;
  std::array<double, 6> actual{};   ///< last RIst, mm / deg
  std::array<double, 6> commanded{};  ///< start + last sent correction, mm / deg
  std::array<double, 6> start{};    ///< pose latched at RSI start
  bool axis_mode = false;
  std::array<double, 6> joints_actual{};     ///< axis mode: AIPos, deg
  std::array<double, 6> joints_commanded{};  ///< axis mode: start + last sent AK
  std::array<double, 6> joints_start{};      ///< axis mode: ASPos (else AIPos) at RSI start
  int64_t last_rx_ns = 0;
};

/// The cycle function's counters (parse errors, bad values, duplicates, clamps ...) and those
/// of the socket and the threads.
struct EndpointHealth : CycleCounters {
  uint64_t packets = 0;           ///< datagrams from the robot
  uint64_t answered = 0;
  /// Datagrams from another address, or (once a session's first valid packet has set it) from
  /// the robot's address but another port: never answered.
  uint64_t dropped_foreign = 0;
  uint64_t stale_skipped = 0;     ///< older queued packets skipped for the newest
  uint64_t drain_bounded = 0;     ///< drains that stopped at the per-turn bound (kMaxDrain) with more queued
  uint64_t busy_polled = 0;       ///< packets seen while busy polling (rsi.busy_poll_us): the window caught them
  uint64_t standby_answered = 0;  ///< cycles the standby thread (rsi.standby_cpu) answered
  uint64_t covered = 0;           ///< answers the other thread sent for a held-up cycle (rsi.cover_after_us): the last answer again
  uint64_t link_losses = 0;
  uint64_t send_errors = 0;
  int64_t max_gap_ns = 0;         ///< longest time between two packets
  int64_t max_reply_ns = 0;       ///< receive to send
  std::array<uint64_t, 16> reply_hist{};  ///< reply latency, bin i: [2^i, 2^(i+1)) us
};

/// How a wait for the robot's next packet ended.
enum class PacketWait { Timeout, Readable, ReadableInWindow };

/// Wait until the socket fd is readable, at most poll_ms. With window_ns > 0 and a previous
/// arrival (last_rx_ns != 0, steady clock), it sleeps only until window_ns before the next packet
/// is due (last_rx_ns + period_ns) and then polls without blocking until window_ns after it
/// (ReadableInWindow when the packet landed there), so the packet is seen the moment it lands;
/// once that window has passed, the window of the packet due a whole period later (Timeout when
/// a window passes empty).
/// No allocation, no lock: the RSI thread's wait, and the floor answerer's in rsi-bench.
/// wake_ns > 0 (steady clock): a sleep ends there at the latest (Timeout).
PacketWait waitForPacket(int fd, int64_t last_rx_ns, int64_t period_ns, int64_t window_ns, int poll_ms,
                         int64_t wake_ns = 0) noexcept;

/// The time the wait above expects the robot's next packet (steady clock), at `now_ns`: one
/// period after the last arrival, or, once that packet's window (+-window_ns) has passed, whole
/// periods later: the first slot whose window has not closed yet.
int64_t nextPacketDue(int64_t now_ns, int64_t last_rx_ns, int64_t period_ns, int64_t window_ns) noexcept;

/// The robot's schedule, for the wait's window: the slot on it (steady clock) in which the packet
/// seen at rx_ns was due, given the previous slot anchor_ns (0: none yet). A packet seen while
/// busy polling is its own time, and so is an early one; one seen after a wake-up but inside the
/// window, or a late one (past the window), keeps the schedule, because the robot's next comes on
/// time again, unless three in a row are late (late_run counts them: the robot's phase moved).
int64_t nextScheduleAnchor(int64_t anchor_ns, int64_t rx_ns, bool busy_polled, int64_t period_ns, int64_t window_ns,
                           int& late_run) noexcept;

/// Datagrams one turn reads at most: a flood cannot keep the RSI thread in its drain.
constexpr int kMaxDrain = 64;

class RsiEndpoint {
 public:
  RsiEndpoint(const RsiConfig& cfg, const Clock& clock);
  ~RsiEndpoint();
  RsiEndpoint(const RsiEndpoint&) = delete;
  RsiEndpoint& operator=(const RsiEndpoint&) = delete;

  /// Bind and start the RSI thread. Throws std::runtime_error naming what failed.
  void start();
  void stop();
  /// The UDP port actually bound (useful with listen_port 0).
  int port() const { return port_; }
  /// How the RT thread's scheduling turned out ("SCHED_FIFO 80", or the reason it is not).
  const std::string& schedulingReport() const { return sched_report_; }

  /// Queue a trajectory from the current commanded pose through `targets`. Returns its id,
  /// 0 when refused (no start pose yet, link down, stopping or still decelerating, too many
  /// waypoints, a target that is not finite or outside the workspace box, or in axis mode a
  /// pose on the path without a continuous IK solution); lastRefusal() says which. Nothing is
  /// clamped silently. The peak speeds are lowered so that no cycle's step reaches the step
  /// limit; `max_velocity_mps` > 0 lowers the peak speed further for this trajectory.
  /// `options` (n of them, may be null): per-segment speed caps and via waypoints.
  uint64_t sendTrajectory(const Pose* targets, int n, double max_velocity_mps = 0, const SegmentOptions* options = nullptr);
  /// Stop following the trajectory and decelerate to rest within the acceleration and jerk
  /// limits (the trajectory ends as failed, HoldReason::Requested).
  void hold() { hold_request_.store(true, std::memory_order_release); }
  /// Hold (decelerating), then, at rest, send Stop=1 (if configured) while answering until the
  /// robot stops.
  void requestStop() { stop_request_.store(true, std::memory_order_release); }
  void setVacuum(bool on) { vacuum_.store(on, std::memory_order_release); }

  EndpointState state() const { return state_.load(); }
  EndpointHealth health() const;
  bool popPose(PoseSample& s) { return poses_.pop(s); }
  /// Per-cycle timings (dropped when nobody reads them).
  bool popCycle(CycleSample& s) { return cycles_.pop(s); }
  uint64_t posesDropped() const { return poses_dropped_.load(std::memory_order_relaxed); }
  const RsiConfig& config() const { return cfg_; }
  const Kinematics& kinematics() const { return kin_; }
  /// Why the last sendTrajectory() returned 0 (caller's thread only).
  const std::string& lastRefusal() const { return refusal_; }
  /// Fault injection for tests: the thread serving the n-th fresh cycle from now (1: the next)
  /// stops for stall_us in the middle of it, as a core taken away would.
  void injectStall(uint64_t nth_cycle, int stall_us) noexcept {
    stall_us_.store(stall_us, std::memory_order_relaxed);
    stall_at_.store(fresh_.load(std::memory_order_relaxed) + nth_cycle, std::memory_order_release);
  }

 private:
  void run(bool standby) noexcept;
  /// Take the cycle's state (false: the other thread has it).
  bool claim() noexcept {
    if (claimed_.exchange(true, std::memory_order_acquire)) return false;
    claim_ns_.store(steadyClock().nowNs(), std::memory_order_relaxed);
    return true;
  }
  void release() noexcept {
    claim_ns_.store(kNotClaimed, std::memory_order_relaxed);
    claimed_.store(false, std::memory_order_release);
  }
  /// One turn of a thread that holds the claim: the link watch, draining the socket, the cycle.
  struct RxBuffers;  // one per thread, on its stack
  void serve(bool readable, bool busy_polled, bool standby, RxBuffers& b) noexcept;
  void loseLink() noexcept;
  struct Drained {
    uint64_t robot = 0, foreign = 0;
    bool bounded = false;  ///< stopped at kMaxDrain: more may be queued
  };
  /// Read the queued datagrams, at most kMaxDrain; the index in b of the newest from the robot
  /// (-1: none) and its length; counts the robot's and the foreign ones.
  int drainNewest(RxBuffers& b, std::size_t& len, Drained& d) noexcept;
  /// The thread without the claim: cover the holder's cycle when it is held up (see above).
  void tryCover(RxBuffers& b) noexcept;
  /// When the thread without the claim must look again for a held-up cycle (0: no need).
  int64_t coverWake(int64_t now, int64_t period_ns, int64_t handled_claim_ns) const noexcept;
  struct HoldAnswer;
  /// Send the last answer `a` again with this IPOC to addr:port; true when sent.
  bool sendCover(const HoldAnswer& a, const char* ipoc, std::size_t ipoc_len, uint32_t addr, uint16_t port, char* buf) noexcept;
  void cycle(const char* data, std::size_t len, const void* src, unsigned src_len, int64_t rx_ns) noexcept;
  /// Send the n bytes of tx_ to src and count the answer.
  void reply(const void* src, unsigned src_len, int64_t rx_ns, std::size_t n) noexcept;
  std::string configureThread(std::thread& t, int cpu, const char* what);
  /// nextScheduleAnchor() on this endpoint's state.
  int64_t scheduleAnchor(int64_t rx_ns, bool busy_polled) noexcept;

  bool targetsInside(const Pose* targets, int n);
  void publishState() noexcept;

  RsiConfig cfg_;
  const Clock& clock_;
  Kinematics kin_;
  RsiCycle rsi_;
  std::string refusal_;
  int fd_ = -1;
  int port_ = 0;
  uint32_t robot_addr_ = 0;
  /// The robot's port, network order, set by the session's first valid packet (0: not yet);
  /// datagrams from another port are foreign from then on. Written by the claim's holder.
  std::atomic<uint16_t> robot_port_{0};
  std::string sched_report_;
  std::thread thread_;
  std::thread standby_;
  std::atomic<bool> running_{false};
  std::atomic<bool> claimed_{false};
  static constexpr int64_t kNotClaimed = INT64_MAX;
  std::atomic<int64_t> claim_ns_{kNotClaimed};  ///< when the claim was taken (steady clock): how long its holder has been at it
  std::atomic<int64_t> wait_hint_ns_{0};  ///< the last packet's slot on the robot's schedule while the link is up (else 0), for the wait
  std::atomic<bool> hold_request_{false};
  std::atomic<bool> stop_request_{false};
  std::atomic<bool> vacuum_{false};
  std::atomic<uint64_t> next_id_{1};
  std::atomic<uint64_t> poses_dropped_{0};
  Mailbox<Trajectory, 4> mailbox_;
  SeqLock<EndpointState> state_;
  SeqLock<EndpointHealth> health_;
  SpscRing<PoseSample, 8192> poses_;
  SpscRing<CycleSample, 4096> cycles_;
  // RT-thread-only state (the thread holding the claim).
  CycleState cs_;
  bool link_up_ = false;
  uint64_t session_ = 0;
  EndpointHealth h_;
  int64_t last_rx_ns_ = 0;       ///< steady clock: the last packet (the wait's schedule)
  int64_t last_rx_cell_ns_ = 0;  ///< cell clock: the last packet (the link watch)
  int64_t anchor_ns_ = 0;  ///< see scheduleAnchor()
  int late_run_ = 0;
  bool serving_standby_ = false;      ///< the cycle being served: by the standby thread,
  bool serving_busy_polled_ = false;  ///< and seen while busy polling (for its CycleSample)

  // Cover (rsi.cover_after_us). turn_ is (fresh cycle count << 2) | TurnState of the last fresh
  // cycle: the holder publishes Pending, then one compare-exchange makes it Sent (the holder
  // sends) or Covered (the other thread does).
  enum TurnState : uint64_t { kPending = 0, kSent = 1, kCovered = 2 };
  struct PendingCycle {
    uint64_t seq = 0;
    uint64_t session = 0;
    uint32_t addr = 0;  ///< the packet's source, network order
    uint16_t port = 0;
    uint8_t ipoc_len = 0;
    char ipoc[24] = {};
  };
  struct HoldAnswer {  // the last answer sent, up to its IPOC
    uint64_t session = 0;
    uint32_t prefix_len = 0;  ///< 0: none yet this session
    char prefix[1000] = {};
  };
  int64_t cover_ns_ = 0;  ///< 0: no cover
  /// The count of fresh cycles: written by the claim's holder only, read by injectStall().
  std::atomic<uint64_t> fresh_{0};
  std::atomic<uint64_t> turn_{kSent};
  SeqLock<PendingCycle> pending_;
  SeqLock<HoldAnswer> hold_answer_;
  std::atomic<uint64_t> covered_{0};       ///< cover answers sent
  std::atomic<uint64_t> covered_rx_{0};    ///< packets the covering thread received itself
  std::atomic<uint64_t> covered_ipoc_{0};  ///< the last IPOC covered, for the holder's IPOC check
  std::atomic<uint64_t> covered_foreign_{0};  ///< foreign datagrams the covering thread dropped
  std::atomic<uint64_t> stall_at_{0};
  std::atomic<int> stall_us_{0};
};

}  // namespace cell::rsi

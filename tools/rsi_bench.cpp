// rsi-bench: reply latency of the RSI endpoint against a minimal answerer measured in the same
// run and harness. A robot harness (SCHED_FIFO when permitted) sends one <Rob> per period from
// absolute deadlines over loopback UDP and times each answer; --stress loads both cores with
// busy threads of lower priority (busy --stress-duty percent of each 10 ms); --flood-pps N sends
// N datagrams/s of well-formed <Rob> from the robot's address on another port to the endpoint
// during its window (a foreign sender, dropped by the port filter). Allocations in the
// endpoint's window are counted by hooks.
#include <arpa/inet.h>
#include <fcntl.h>
#include <linux/errqueue.h>
#include <linux/net_tstamp.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "bench/alloc_counter.h"
#include "controller/config_loader.h"
#include "common/cli.h"
#include "io/output_path.h"
#include "kuka_rsi/rsi_endpoint.h"

using namespace cell;

namespace {

int64_t nowNs(clockid_t id = CLOCK_MONOTONIC) {
  timespec t;
  clock_gettime(id, &t);
  return static_cast<int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
}

// Pin the calling thread to one CPU (cpu < 0: leave it).
void pinTo(int cpu) {
  if (cpu < 0) return;
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(static_cast<unsigned>(cpu), &set);
  pthread_setaffinity_np(pthread_self(), sizeof set, &set);
}

bool setFifo(int prio) {
  sched_param sp{};
  sp.sched_priority = prio;
  return pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) == 0;
}

int udpSocket(int* port_out) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t sl = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &sl);
  if (port_out) *port_out = ntohs(a.sin_port);
  return fd;
}

// The floor: receive, copy the IPOC into a fixed reply, send. Nothing else. It waits for its
// packets with the endpoint's own wait and configuration (sleeping in poll, or busy polling
// around the time the next packet is due), so that the ratio compares the work, not the wait.
void floorAnswerer(int fd, std::atomic<bool>& run, int prio, int cpu, int64_t period_ns, int64_t window_ns) {
  pinTo(cpu);
  if (prio > 0) setFifo(prio);
  char rx[4096];
  char tx[256];
  const char head[] = "<Sen Type=\"ImFree\"><RKorr X=\"0.000000\" Y=\"0.000000\" Z=\"0.000000\" A=\"0.000000\" B=\"0.000000\" C=\"0.000000\"/><IPOC>";
  const char tail[] = "</IPOC></Sen>";
  std::memcpy(tx, head, sizeof head - 1);
  int64_t last_rx = 0;
  while (run.load(std::memory_order_relaxed)) {
    if (rsi::waitForPacket(fd, last_rx, period_ns, window_ns, 20) == rsi::PacketWait::Timeout) continue;
    last_rx = nowNs();
    sockaddr_in src{};
    socklen_t sl = sizeof src;
    const ssize_t n = ::recvfrom(fd, rx, sizeof rx - 1, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&src), &sl);
    if (n <= 0) continue;
    rx[n] = 0;
    const char* a = std::strstr(rx, "<IPOC>");
    const char* b = a ? std::strstr(a, "</IPOC>") : nullptr;
    if (!a || !b) continue;
    const std::size_t len = static_cast<std::size_t>(b - a - 6);
    std::size_t k = sizeof head - 1;
    std::memcpy(tx + k, a + 6, len);
    k += len;
    std::memcpy(tx + k, tail, sizeof tail - 1);
    k += sizeof tail - 1;
    ::sendto(fd, tx, k, 0, reinterpret_cast<sockaddr*>(&src), sl);
  }
}

// One datagram without blocking, with the kernel's receive stamp (CLOCK_REALTIME, SO_TIMESTAMPNS).
ssize_t recvStamped(int fd, char* buf, std::size_t cap, int64_t& stamp_rt) {
  iovec iov{buf, cap};
  alignas(cmsghdr) char ctl[CMSG_SPACE(sizeof(timespec))];
  msghdr m{};
  m.msg_iov = &iov;
  m.msg_iovlen = 1;
  m.msg_control = ctl;
  m.msg_controllen = sizeof ctl;
  const ssize_t n = ::recvmsg(fd, &m, MSG_DONTWAIT);
  stamp_rt = -1;
  if (n <= 0) return n;
  for (cmsghdr* c = CMSG_FIRSTHDR(&m); c; c = CMSG_NXTHDR(&m, c)) {
    if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMPNS) {
      timespec t;
      std::memcpy(&t, CMSG_DATA(c), sizeof t);
      stamp_rt = static_cast<int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
    }
  }
  return n;
}

// The kernel's transmit stamp of the datagram just sent (CLOCK_REALTIME, SO_TIMESTAMPING), read
// from the socket's error queue; -1 when the kernel gave none.
int64_t txStamp(int fd) {
  char data[64];
  iovec iov{data, sizeof data};
  alignas(cmsghdr) char ctl[256];
  msghdr m{};
  m.msg_iov = &iov;
  m.msg_iovlen = 1;
  m.msg_control = ctl;
  m.msg_controllen = sizeof ctl;
  int64_t stamp = -1;
  // On loopback the stamp is queued inside send(); drain everything queued, keep the newest.
  while (::recvmsg(fd, &m, MSG_ERRQUEUE | MSG_DONTWAIT) >= 0) {
    for (cmsghdr* c = CMSG_FIRSTHDR(&m); c; c = CMSG_NXTHDR(&m, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMPING) {
        scm_timestamping t;
        std::memcpy(&t, CMSG_DATA(c), sizeof t);
        stamp = static_cast<int64_t>(t.ts[0].tv_sec) * 1'000'000'000 + t.ts[0].tv_nsec;
      }
    }
    m.msg_controllen = sizeof ctl;
  }
  return stamp;
}

struct HarnessResult {
  std::vector<int64_t> latency_ns;  // -1 = missed; kernel stamps: the packet's transmit to the answer's arrival
  std::vector<int64_t> observed_ns;  // -1 = missed; when the harness itself read the answer
  std::vector<int64_t> send_late_ns;  // how late the harness itself sent each packet
  std::vector<int64_t> sent_ns;       // when it sent each packet (steady clock)
  std::vector<int64_t> send_call_ns;  // how long its own send() took: its CPU taken away inside it holds the packet back
  uint64_t missed = 0;
  uint64_t late = 0;  // answers that arrived for an earlier cycle
  uint64_t tx_stamped = 0;  // cycles timed from the kernel's transmit stamp (else from before send())
  int64_t max_send_gap_ns = 0;  // longest time from the harness's clock read to the transmit stamp
};

// The robot: one packet per period from absolute deadlines, the answer awaited until the
// next deadline. Packets are formatted into a fixed buffer (no allocation in the loop).
void robot(int target_port, uint64_t cycles, int64_t period_ns, int prio, int cpu, HarnessResult& r) {
  // r.latency_ns and r.send_late_ns are allocated by the caller, outside any counted window.
  std::fill(r.latency_ns.begin(), r.latency_ns.end(), -1);
  std::fill(r.observed_ns.begin(), r.observed_ns.end(), -1);
  std::fill(r.send_late_ns.begin(), r.send_late_ns.end(), 0);
  std::fill(r.send_call_ns.begin(), r.send_call_ns.end(), 0);
  r.missed = r.late = r.tx_stamped = 0;
  r.max_send_gap_ns = 0;
  pinTo(cpu);
  if (prio > 0) setFifo(prio);
  const int fd = udpSocket(nullptr);
  // The answer's time is when it reached the robot's socket (the kernel's stamp), not when the
  // harness got round to reading it: a real robot is a machine of its own, and on a virtual
  // machine the harness's CPU is sometimes taken away for milliseconds.
  // The packet's time likewise is when it left through the kernel (its transmit stamp): a harness
  // taken off its CPU between reading the clock and sending must not count against the answerer.
  // Both stamps are taken where loopback hands a datagram on, so the latency is wire to wire.
  const int on = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof on);
  const int tx_flags = SOF_TIMESTAMPING_TX_SOFTWARE | SOF_TIMESTAMPING_SOFTWARE | SOF_TIMESTAMPING_OPT_TSONLY;
  ::setsockopt(fd, SOL_SOCKET, SO_TIMESTAMPING, &tx_flags, sizeof tx_flags);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(target_port));
  inet_pton(AF_INET, "127.0.0.1", &to.sin_addr);
  ::connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to);
  const char head[] =
      "<Rob Type=\"KUKA\"><RIst X=\"612.500000\" Y=\"-40.250000\" Z=\"455.000000\" A=\"179.500000\" B=\"0.250000\" "
      "C=\"-179.750000\"/><RSol X=\"612.500000\" Y=\"-40.250000\" Z=\"455.000000\" A=\"179.500000\" B=\"0.250000\" "
      "C=\"-179.750000\"/><Delay D=\"0\"/><DiL>0</DiL><IPOC>";
  const char tail[] = "</IPOC></Rob>";
  char tx[1024];
  std::memcpy(tx, head, sizeof head - 1);
  char rx[2048];
  uint64_t ipoc = 4815162342ull;
  int64_t deadline = nowNs() + 50'000'000;
  for (uint64_t c = 0; c < cycles; ++c) {
    timespec ts{static_cast<time_t>(deadline / 1'000'000'000), static_cast<long>(deadline % 1'000'000'000)};
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
    char digits[24];
    int nd = 0;
    for (uint64_t v = ipoc; v > 0; v /= 10) digits[nd++] = static_cast<char>('0' + v % 10);
    std::size_t k = sizeof head - 1;
    while (nd > 0) tx[k++] = digits[--nd];
    std::memcpy(tx + k, tail, sizeof tail - 1);
    k += sizeof tail - 1;
    const int64_t sent = nowNs();
    int64_t sent_rt = nowNs(CLOCK_REALTIME);  // the kernel stamps packets on this clock
    ::send(fd, tx, k, 0);
    // On loopback the datagram is handed to the receiving socket inside send(), on this CPU: a
    // send() that took milliseconds held the packet back that long in the harness's own kernel.
    r.send_call_ns[c] = nowNs() - sent;
    const int64_t tx_rt = txStamp(fd);
    int64_t send_gap = 0;
    if (tx_rt >= 0) {
      send_gap = std::max<int64_t>(0, tx_rt - sent_rt);
      r.max_send_gap_ns = std::max(r.max_send_gap_ns, send_gap);
      sent_rt = tx_rt;
      ++r.tx_stamped;
    }
    r.send_late_ns[c] = sent - deadline;
    r.sent_ns[c] = sent;
    deadline += period_ns;
    // The answer belongs to this cycle for one period after the packet left (a harness that woke
    // late must not shorten the endpoint's window).
    const int64_t answer_by = sent + send_gap + period_ns;
    // The answer is awaited sleeping in poll(): its time is the kernel's stamp, so the harness's
    // own wake-up does not count, and its CPU stays free for what else runs there (a standby
    // answer thread). One last read after the period catches an answer that arrived in time
    // while the harness was off its CPU.
    for (bool last = false; !last;) {
      const int64_t now = nowNs();
      last = now >= answer_by;
      if (!last) {
        pollfd pfd{fd, POLLIN, 0};
        const int64_t left = answer_by - now;
        const timespec wait{static_cast<time_t>(left / 1'000'000'000), static_cast<long>(left % 1'000'000'000)};
        if (::ppoll(&pfd, 1, &wait, nullptr) <= 0) continue;
      }
      int64_t stamp = -1;
      const ssize_t n = recvStamped(fd, rx, sizeof rx - 1, stamp);
      if (n <= 0) continue;
      rx[n] = 0;
      const char* a = std::strstr(rx, "<IPOC>");
      if (!a) continue;
      const uint64_t got = std::strtoull(a + 6, nullptr, 10);
      if (got != ipoc) {
        ++r.late;
        last = false;  // an answer to an earlier cycle; this cycle's may still come
        continue;
      }
      const int64_t lat = stamp >= 0 ? stamp - sent_rt : nowNs() - sent;
      if (lat <= period_ns) {
        r.latency_ns[c] = std::max<int64_t>(0, lat);
        r.observed_ns[c] = nowNs() - sent;
      } else {
        ++r.late;  // read in the last look, but it reached the socket after the period
      }
      break;
    }
    if (r.latency_ns[c] < 0) ++r.missed;
    ipoc += 4;
  }
  ::close(fd);
}

// Time the hypervisor took from each CPU (the steal column of /proc/stat), in ms.
std::vector<double> stealMs() {
  std::vector<double> out;
  std::ifstream f("/proc/stat");
  std::string name;
  while (f >> name) {
    if (name.rfind("cpu", 0) == 0 && name.size() > 3) {
      double v[8] = {};
      for (double& x : v) f >> x;
      out.push_back(v[7] * 1000.0 / static_cast<double>(sysconf(_SC_CLK_TCK)));
    }
    f.ignore(1 << 20, '\n');
  }
  return out;
}

nlohmann::json stealSince(const std::vector<double>& before) {
  const std::vector<double> now = stealMs();
  nlohmann::json j = nlohmann::json::array();
  for (std::size_t i = 0; i < now.size() && i < before.size(); ++i) j.push_back(now[i] - before[i]);
  return j;
}

// The --stress load: one busy thread per core, pinned, at normal priority (below every real-time
// thread), busy `duty` percent of each 10 ms. Each thread also watches its own clock between
// bursts of work: a gap that the guest's scheduler did not give to another thread (the thread's
// run delay in /proc/thread-self/schedstat did not grow by it) is time its whole CPU was stopped,
// by the hypervisor or in an interrupt. Such stops of 1 ms and more are counted per CPU; gaps
// while the thread was preempted are not seen, so the counts are a lower bound.
class StressLoad {
 public:
  StressLoad(unsigned n, int duty_pct, int64_t period_ns) : cpus_(n) {
    for (unsigned i = 0; i < n; ++i) threads_.emplace_back([this, i, duty_pct, period_ns] { run(i, duty_pct, period_ns); });
  }
  ~StressLoad() { stop(); }
  void stop() {
    run_.store(false);
    for (auto& t : threads_)
      if (t.joinable()) t.join();
  }
  // The stops per CPU since the last call (null without a load), and a fresh count from here.
  nlohmann::json take() {
    if (cpus_.empty()) return nullptr;
    nlohmann::json over1 = nlohmann::json::array(), overp = nlohmann::json::array(), total = nlohmann::json::array(),
                   mx = nlohmann::json::array();
    for (Cpu& c : cpus_) {
      over1.push_back(c.over_1ms.exchange(0));
      overp.push_back(c.over_period.exchange(0));
      total.push_back(static_cast<double>(c.total_ns.exchange(0)) * 1e-6);
      mx.push_back(static_cast<double>(c.max_ns.exchange(0)) * 1e-3);
    }
    return {{"over_1ms", over1}, {"over_period", overp}, {"total_ms", total}, {"max_us", mx}};
  }

 private:
  struct Cpu {
    std::atomic<uint64_t> over_1ms{0}, over_period{0};
    std::atomic<int64_t> total_ns{0}, max_ns{0};
  };
  static int64_t runDelayNs(int fd) {
    char b[96];
    const ssize_t n = ::pread(fd, b, sizeof b - 1, 0);
    if (n <= 0) return -1;
    b[n] = 0;
    unsigned long long exec = 0, delay = 0;
    return std::sscanf(b, "%llu %llu", &exec, &delay) == 2 ? static_cast<int64_t>(delay) : -1;
  }
  void run(unsigned i, int duty_pct, int64_t period_ns) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(i, &set);
    pthread_setaffinity_np(pthread_self(), sizeof set, &set);
    const int fd = ::open("/proc/thread-self/schedstat", O_RDONLY | O_CLOEXEC);
    constexpr int64_t kSlot = 10'000'000, kSeen = 50'000, kStop = 1'000'000;
    const int64_t busy = kSlot * duty_pct / 100;
    Cpu& c = cpus_[i];
    volatile double x = 1.0;
    int64_t delay = fd >= 0 ? runDelayNs(fd) : -1;
    int64_t slot = nowNs(), prev = slot;
    while (run_.load(std::memory_order_relaxed)) {
      for (int k = 0; k < 64; ++k) x = std::sqrt(x + 1.0);
      int64_t t = nowNs();
      if (t - prev > kSeen && delay >= 0) {
        const int64_t d = runDelayNs(fd);
        const int64_t stopped = (t - prev) - (d - delay);  // not given to another thread
        delay = d;
        if (stopped >= kStop) {
          c.over_1ms.fetch_add(1, std::memory_order_relaxed);
          if (stopped >= period_ns) c.over_period.fetch_add(1, std::memory_order_relaxed);
          c.total_ns.fetch_add(stopped, std::memory_order_relaxed);
          if (stopped > c.max_ns.load(std::memory_order_relaxed)) c.max_ns.store(stopped, std::memory_order_relaxed);
        }
        t = nowNs();
      }
      if (busy < kSlot && t - slot >= busy) {
        const int64_t wake = slot + kSlot;
        const timespec ts{static_cast<time_t>(wake / 1'000'000'000), static_cast<long>(wake % 1'000'000'000)};
        ::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
        t = nowNs();
        slot = t > wake + kSlot ? t : wake;  // far behind (after a stop): the next slot starts now
        if (delay >= 0) delay = runDelayNs(fd);
      }
      prev = t;
    }
    if (fd >= 0) ::close(fd);
  }
  std::atomic<bool> run_{true};
  std::vector<Cpu> cpus_;
  std::vector<std::thread> threads_;
};

// A send() of the harness's that took longer than this held its packet back in the harness's own
// kernel for a part of the cycle that no answerer can make up.
int64_t sendStallNs(int64_t period_ns) { return period_ns / 4; }

// Missed cycles around which the harness itself could not run: its send of the cycle or of the
// next was more than a period late, or its own send() of the cycle stalled (sendStallNs), so its
// CPU was taken away then as well.
// --flood-pps: a foreign sender on the robot's address (127.0.0.1) but its own port, sending
// ordinary <Rob> packets at `pps` from absolute 1 ms deadlines, from 200 ms into the window, SCHED_FIFO 1 when permitted
// (above the stress load, below the robot and the endpoint). Loopback only; it stops by itself
// when the window ends.
class ForeignFlood {
 public:
  ForeignFlood(int target_port, int pps, int cpu) {
    if (pps <= 0) return;
    thread_ = std::thread([this, target_port, pps, cpu] { run(target_port, pps, cpu); });
  }
  ~ForeignFlood() { stop(); }
  // Datagrams sent per second over the flood's life (0 without one).
  double stop() {
    run_.store(false);
    if (thread_.joinable()) thread_.join();
    return t1_ > t0_ ? static_cast<double>(sent_) * 1e9 / static_cast<double>(t1_ - t0_) : 0.0;
  }
  uint64_t sent() const { return sent_; }

 private:
  void run(int target_port, int pps, int cpu) {
    pinTo(cpu);
    setFifo(1);
    // It starts once the robot's session is up: the session's first valid packet sets the port
    // that is answered, and a sender that came first would be taken for the robot.
    for (int i = 0; i < 50 && run_.load(std::memory_order_relaxed); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(4));
    const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(static_cast<uint16_t>(target_port));
    inet_pton(AF_INET, "127.0.0.1", &to.sin_addr);
    char b[256];
    t0_ = nowNs();
    int64_t next = t0_;
    uint64_t owed = 0;
    while (run_.load(std::memory_order_relaxed)) {
      next += 1'000'000;
      const timespec ts{static_cast<time_t>(next / 1'000'000'000), static_cast<long>(next % 1'000'000'000)};
      clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
      // What the rate owes by now (catches up after a stop of this thread).
      const auto due = static_cast<uint64_t>(static_cast<double>(nowNs() - t0_) * 1e-9 * pps);
      for (owed = due > sent_ ? due - sent_ : 0; owed > 0 && run_.load(std::memory_order_relaxed); --owed) {
        const int n = std::snprintf(b, sizeof b, "<Rob Type=\"KUKA\"><RIst X=\"900.0\" Y=\"0.0\" Z=\"500.0\" A=\"0.0\" B=\"0.0\" C=\"180.0\"/><IPOC>%llu</IPOC></Rob>",
                                    static_cast<unsigned long long>(sent_ + 1));
        ::sendto(fd, b, static_cast<std::size_t>(n), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
        ++sent_;
      }
    }
    t1_ = nowNs();
    ::close(fd);
  }
  std::thread thread_;
  std::atomic<bool> run_{true};
  uint64_t sent_ = 0;
  int64_t t0_ = 0, t1_ = 0;
};

uint64_t missedWhileHarnessFrozen(const HarnessResult& r, int64_t period_ns) {
  uint64_t n = 0;
  for (std::size_t c = 0; c < r.latency_ns.size(); ++c) {
    if (r.latency_ns[c] >= 0) continue;
    const bool late_here = r.send_late_ns[c] > period_ns;
    const bool late_next = c + 1 < r.send_late_ns.size() && r.send_late_ns[c + 1] > period_ns;
    const bool stalled_send = r.send_call_ns[c] > sendStallNs(period_ns);
    if (late_here || late_next || stalled_send) ++n;
  }
  return n;
}

uint64_t sendStalls(const HarnessResult& r, int64_t period_ns) {
  return static_cast<uint64_t>(std::count_if(r.send_call_ns.begin(), r.send_call_ns.end(),
                                             [&](int64_t d) { return d > sendStallNs(period_ns); }));
}

nlohmann::json percentiles(const std::vector<int64_t>& v) {
  std::vector<double> us;
  for (int64_t x : v)
    if (x >= 0) us.push_back(static_cast<double>(x) * 1e-3);
  if (us.empty()) return {{"p50", 0}, {"p99", 0}, {"p999", 0}, {"max", 0}};
  std::sort(us.begin(), us.end());
  auto q = [&](double p) { return us[std::min(us.size() - 1, static_cast<std::size_t>(p * static_cast<double>(us.size())))]; };
  return {{"p50", q(0.5)}, {"p99", q(0.99)}, {"p999", q(0.999)}, {"max", us.back()}};
}

}  // namespace

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("rsi-bench", "The RSI endpoint against a simulated robot at the real cycle, idle and under load: reply latency, late and missed cycles, allocations, as JSON.");
  cmd.withConfig();
  std::uint64_t cycles = 100000;
  long long period_us = 4000;
  bool stress = false;
  // Busy 90 % of the time by default: on a VM, a guest that keeps every vCPU busy all the time runs
  // into the host's CPU quota, which stops a whole vCPU for milliseconds whatever the priority of
  // the thread on it (cpu_stops in the JSON counts them); --stress-duty 100 measures that too.
  int stress_duty = 90;
  // Placement: the harness stands in for the robot, a separate machine whose packets arrive from
  // the network, so by default it gets a CPU of its own and the endpoint (and the floor) another.
  const int ncpu = static_cast<int>(std::thread::hardware_concurrency());
  int cpu_arg = -2, robot_cpu_arg = -2, standby_cpu_arg = -2, robot_prio_arg = -2;
  std::string json_out, trace_out;
  // Fault injection: every N cycles the endpoint's thread stops U us in the middle of a cycle
  // (what a core taken away does), to see what the cover (rsi.cover_after_us) makes of it.
  long long stall_every = 0, flood_pps = 0;
  int stall_us = 6000;
  cmd.option("--cycles", cycles, "cycles per run", {1, 1e9});
  cmd.option("--period-us", period_us, "the robot's cycle [us]", {500, 100000});
  cmd.flag("--stress", stress, "a second run with every other CPU loaded");
  cmd.option("--stress-duty", stress_duty, "percent of each 10 ms the load is busy", {1, 100});
  cmd.option("--cpu", cpu_arg, "CPU of the endpoint (-1: none)", {-1, 1023});
  cmd.option("--robot-cpu", robot_cpu_arg, "CPU of the simulated robot (-1: none)", {-1, 1023});
  cmd.option("--standby-cpu", standby_cpu_arg, "CPU of the standby thread (-1: none)", {-1, 1023});
  cmd.option("--robot-prio", robot_prio_arg, "SCHED_FIFO priority of the simulated robot (-1: none)", {-1, 99});
  cmd.path("--json", json_out, "write the figures here", cell::cli::PathKind::Output, cell::cli::Need::Required);
  cmd.path("--trace", trace_out, "per-cycle CSV of both runs", cell::cli::PathKind::Output);
  cmd.option("--stall-every", stall_every, "stall the endpoint every N cycles (0: never)", {0, 1e9});
  cmd.option("--stall-us", stall_us, "length of each stall [us]", {1, 1e6});
  cmd.option("--flood-pps", flood_pps, "foreign datagrams per second at the endpoint", {0, 200000});
  cmd.parse(argc, argv);
  auto common = cmd.common();
  if (common.log_level.empty()) common.overrides.push_back("logging.level=warn");
  CellConfig cfg = loadConfigOrExit(common, "rsi-bench");
  cfg.rsi.listen_address = "127.0.0.1";
  cfg.rsi.robot_address = "127.0.0.1";
  cfg.rsi.listen_port = 0;
  const int cpu = cpu_arg != -2 ? cpu_arg : cfg.rsi.cpu >= 0 ? cfg.rsi.cpu : ncpu >= 2 ? ncpu - 1 : -1;
  const int robot_cpu = robot_cpu_arg != -2 ? robot_cpu_arg : ncpu >= 2 ? (cpu == 0 ? 1 : 0) : -1;
  cfg.rsi.cpu = cpu;
  // The endpoint's standby thread (rsi.standby_cpu), placed like a commissioned cell PC: when the
  // config sets none and there is another CPU, on the robot's; --standby-cpu -1 runs without.
  // The floor has no standby: it is the one-thread answerer the endpoint is compared with.
  if (standby_cpu_arg != -2) cfg.rsi.standby_cpu = standby_cpu_arg;
  else if (cfg.rsi.standby_cpu < 0 && robot_cpu >= 0 && robot_cpu != cpu) cfg.rsi.standby_cpu = robot_cpu;
  try {
    cfg.rsi.validate();  // the config's own checks on the placement chosen here (standby != cpu)
  } catch (const std::exception& e) {
    cmd.fail(e.what());
  }
  cfg.rsi.cycle_ms = static_cast<double>(period_us) / 1000.0;  // when the next packet is due
  const int64_t period_ns = period_us * 1000;
  const int prio = cfg.rsi.rt_priority;

  StressLoad load(stress ? std::max(1u, std::thread::hardware_concurrency()) : 0u, stress_duty, period_ns);
  // Floor first.
  int floor_port = 0;
  const int floor_fd = udpSocket(&floor_port);
  std::atomic<bool> floor_run{true};
  std::thread floor_thread([&] { floorAnswerer(floor_fd, floor_run, prio, cpu, period_ns,
                                                       static_cast<int64_t>(cfg.rsi.busy_poll_us) * 1000); });
  // The harness is a separate machine in a real cell: on the CPU it shares with the standby it runs
  // below the endpoint's threads (SCHED_FIFO, above the stress load), so that its own work after a
  // send (reading its transmit stamp, setting up its wait) never holds back the standby's answer.
  // Its being preempted costs nothing: each cycle is timed from kernel stamps.
  const int robot_prio = robot_prio_arg != -2 ? robot_prio_arg : prio > 5 ? prio - 5 : prio > 1 ? prio - 1 : 0;
  HarnessResult floor, ours, warm;
  floor.latency_ns.resize(cycles);
  ours.latency_ns.resize(cycles);
  warm.latency_ns.resize(200);
  for (HarnessResult* h : {&floor, &ours, &warm}) {
    h->send_late_ns.resize(h->latency_ns.size());
    h->observed_ns.resize(h->latency_ns.size());
    h->sent_ns.resize(h->latency_ns.size());
    h->send_call_ns.resize(h->latency_ns.size());
  }
  const auto steal0 = stealMs();
  load.take();  // from here: the floor's
  robot(floor_port, cycles, period_ns, robot_prio, robot_cpu, floor);
  const nlohmann::json floor_steal = stealSince(steal0);
  const nlohmann::json floor_stops = load.take();
  floor_run.store(false);
  floor_thread.join();
  ::close(floor_fd);
  // Ours: warm up (start pose latched), then count allocations over the measured window.
  rsi::RsiEndpoint ep(cfg.rsi, steadyClock());
  ep.start();
  robot(ep.port(), 200, period_ns, robot_prio, robot_cpu, warm);
  // Each harness run sends from a socket (a port) of its own, like a robot whose RSI was
  // restarted: the endpoint answers a new port only after the link was lost (the port latch), so
  // the warm-up's session is let time out first.
  std::this_thread::sleep_for(std::chrono::milliseconds(cfg.rsi.link_timeout_ms + 50));
  // With --trace, the endpoint's own account of each cycle (which thread, busy polled, its
  // reception-to-send time) is drained from its ring into room reserved beforehand.
  std::vector<rsi::CycleSample> ep_cycles;
  std::atomic<bool> draining{!trace_out.empty()};
  if (draining) ep_cycles.reserve(cycles + 10'000);
  rsi::CycleSample cs;
  while (ep.popCycle(cs)) {}  // the warm-up's
  std::thread drain([&] {
    while (draining.load()) {
      while (ep.popCycle(cs) && ep_cycles.size() < ep_cycles.capacity()) ep_cycles.push_back(cs);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  std::atomic<bool> stalling{stall_every > 0};
  int64_t stalls = 0;
  std::thread staller([&] {
    const auto every = std::chrono::nanoseconds(period_ns * std::max<int64_t>(1, stall_every));
    auto next = std::chrono::steady_clock::now() + every;
    while (stalling.load()) {
      std::this_thread::sleep_until(next);
      next += every;
      if (!stalling.load()) break;
      ep.injectStall(1, stall_us);
      ++stalls;
    }
  });
  const auto steal1 = stealMs();
  load.take();  // from here: ours (the warm-up's are dropped)
  ForeignFlood flood(ep.port(), static_cast<int>(flood_pps), robot_cpu);  // allocates its thread before counting starts
  bench::startCounting();
  robot(ep.port(), cycles, period_ns, robot_prio, robot_cpu, ours);
  bench::stopCounting();
  const double flood_rate = flood.stop();
  stalling.store(false);
  staller.join();
  draining.store(false);
  drain.join();
  const nlohmann::json ours_steal = stealSince(steal1);
  const nlohmann::json ours_stops = load.take();
  const uint64_t allocs = bench::allocations();
  const uint64_t locks = bench::mutexLocks();
  const auto h = ep.health();
  const std::string sched = ep.schedulingReport();
  ep.stop();
  load.stop();

  const nlohmann::json ro = percentiles(ours.latency_ns);
  const nlohmann::json rf = percentiles(floor.latency_ns);
  const double ratio = rf["p99"].get<double>() > 0 ? ro["p99"].get<double>() / rf["p99"].get<double>() : 0.0;
  const nlohmann::json j = {{"cycles", cycles},
                            {"period_us", period_us},
                            {"stress", stress},
                            {"reply_latency_us", ro},
                            {"floor_latency_us", rf},
                            {"ratio_p99", ratio},
                            {"missed", ours.missed},
                            {"late_answers", ours.late},
                            {"floor_missed", floor.missed},
                            {"missed_while_harness_frozen", missedWhileHarnessFrozen(ours, period_ns)},
                            {"floor_missed_while_harness_frozen", missedWhileHarnessFrozen(floor, period_ns)},
                            // null in a sanitizer build: the sanitizer owns malloc, so there are no counting hooks
                            {"allocations_after_start", bench::hooked() ? nlohmann::json(allocs) : nlohmann::json(nullptr)},
                            {"mutex_locks_after_start", bench::hooked() ? nlohmann::json(locks) : nlohmann::json(nullptr)},
                            {"endpoint_answered", h.answered},
                            {"endpoint_busy_polled", h.busy_polled},
                            {"endpoint_standby_answered", h.standby_answered},
                            {"endpoint_covered", h.covered},
                            {"injected_stalls", stalls},
                            {"foreign_flood_pps", flood_pps > 0 ? nlohmann::json(std::round(flood_rate)) : nlohmann::json(nullptr)},
                            {"foreign_flood_sent", flood.sent()},
                            {"endpoint_dropped_foreign", h.dropped_foreign},
                            {"endpoint_drain_bounded", h.drain_bounded},
                            {"endpoint_bad_values", h.bad_values},
                            {"endpoint_max_reply_us", static_cast<double>(h.max_reply_ns) * 1e-3},
                            {"harness_send_late_us", percentiles(ours.send_late_ns)},
                            {"harness_observed_latency_us", percentiles(ours.observed_ns)},
                            {"harness_tx_stamped_cycles", ours.tx_stamped},
                            {"harness_max_send_gap_us", static_cast<double>(ours.max_send_gap_ns) * 1e-3},
                            {"harness_send_call_us", percentiles(ours.send_call_ns)},
                            {"harness_send_stalls", sendStalls(ours, period_ns)},
                            {"floor_harness_send_stalls", sendStalls(floor, period_ns)},
                            {"floor_harness_max_send_gap_us", static_cast<double>(floor.max_send_gap_ns) * 1e-3},
                            {"steal_ms_per_cpu", ours_steal},
                            {"floor_steal_ms_per_cpu", floor_steal},
                            {"cpu_stops", ours_stops},
                            {"floor_cpu_stops", floor_stops},
                            {"stress_duty_pct", stress ? nlohmann::json(stress_duty) : nlohmann::json(nullptr)},
                            {"placement", {{"endpoint_cpu", cpu}, {"robot_cpu", robot_cpu}, {"robot_priority", robot_prio}, {"standby_cpu", cfg.rsi.standby_cpu}, {"busy_poll_us", cfg.rsi.busy_poll_us}}},
                            {"scheduling", sched}};
  cell::io::writeText(json_out, j.dump(1) + "\n");
  if (!trace_out.empty()) {
    // Each endpoint sample belongs to the last packet sent before its reception.
    std::vector<const rsi::CycleSample*> by_cycle(cycles, nullptr);
    for (const auto& e : ep_cycles) {
      const auto it = std::upper_bound(ours.sent_ns.begin(), ours.sent_ns.end(), e.rx_ns);
      if (it != ours.sent_ns.begin()) by_cycle[static_cast<std::size_t>(it - ours.sent_ns.begin() - 1)] = &e;
    }
    std::ofstream t(trace_out);
    t << "run,cycle,send_late_us,send_call_us,latency_us,observed_us,endpoint_wake_us,endpoint_reply_us,standby,busy_polled,covered\n";
    for (const auto& [name, hr] : {std::pair<const char*, const HarnessResult*>{"floor", &floor}, {"ours", &ours}})
      for (std::size_t c = 0; c < hr->latency_ns.size(); ++c) {
        t << name << ',' << c << ',' << static_cast<double>(hr->send_late_ns[c]) * 1e-3 << ','
          << static_cast<double>(hr->send_call_ns[c]) * 1e-3 << ',' << static_cast<double>(hr->latency_ns[c]) * 1e-3 << ',' << static_cast<double>(hr->observed_ns[c]) * 1e-3;
        const rsi::CycleSample* e = hr == &ours ? by_cycle[c] : nullptr;
        if (e)
          t << ',' << static_cast<double>(e->rx_ns - hr->sent_ns[c]) * 1e-3 << ',' << static_cast<double>(e->reply_ns) * 1e-3
            << ',' << e->standby << ',' << e->busy_polled << ',' << e->covered << '\n';
        else
          t << ",,,,,\n";
      }
  }
  std::cout << j.dump(1) << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("rsi-bench", [&] { return toolMain(argc, argv); });
}

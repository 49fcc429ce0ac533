// Proof that the RSI real-time path allocates nothing and takes no lock after start: malloc,
// calloc, realloc and pthread_mutex_lock are counted by hooks in this test binary while a
// scripted robot drives the endpoint through motion, IO and stop commands.
#include <catch2/catch.hpp>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <mutex>
#include <thread>
#include <vector>

#include "bench/alloc_counter.h"
#include "kuka_rsi/rsi_endpoint.h"
#include "rsi_peer.h"

TEST_CASE("The counting hooks see an allocation and a lock in their window, and nothing outside it") {
  // The zeros below mean something only if the hooks count at all.
  static_assert(cell::bench::hooked(), "this test is built only where the hooks are");
  // Called through a volatile pointer: the compiler may not elide these allocations.
  void* (*volatile allocate)(std::size_t) = std::malloc;
  std::mutex m;
  cell::bench::startCounting();
  void* a = allocate(64);
  void* b = allocate(4096);
  { std::lock_guard<std::mutex> g(m); }
  cell::bench::stopCounting();
  std::free(a);
  std::free(b);
  CHECK(cell::bench::allocations() == 2);
  CHECK(cell::bench::mutexLocks() == 1);
  void* c = allocate(64);
  { std::lock_guard<std::mutex> g(m); }
  std::free(c);
  CHECK(cell::bench::allocations() == 2);
  CHECK(cell::bench::mutexLocks() == 1);
}

TEST_CASE("The RSI thread allocates nothing and takes no lock after start - sleeping and busy polling, with and without a standby thread (covering held-up cycles)") {
  const int busy_poll_us = GENERATE(0, 400);
  const int standby_cpu = GENERATE(-1, 0);
  CAPTURE(busy_poll_us, standby_cpu);
  cell::RsiConfig c;
  c.listen_port = 0;
  c.lock_memory = false;
  c.rt_priority = 0;
  c.busy_poll_us = busy_poll_us;
  c.standby_cpu = standby_cpu;  // both threads unpinned but this one: they race for every packet
  c.cycle_ms = 1;  // the peer below paces its packets at about 1 ms when busy polling
  cell::rsi::RsiEndpoint ep(c, cell::steadyClock());
  ep.start();
  cell::test::RsiPeer peer(ep.port());
  // Every packet is prepared before counting; the peer then only sends and receives.
  std::vector<std::string> packets;
  for (unsigned long long i = 0; i < 2000; ++i) packets.push_back(cell::test::RsiPeer::rob(1000 + 4 * i, 500.0 + 0.01 * static_cast<double>(i % 100), static_cast<int>(i % 3)));
  packets.push_back("<Rob><IPOC>1</IPOC><Broken");  // a malformed packet on the way
  // Bad values on the way (two, below rsi.bad_packets_to_stop): held and counted, no allocation.
  packets[300] = "<Rob><RIst X=\"inf\" Y=\"0\" Z=\"700\" A=\"0\" B=\"0\" C=\"180\"/><IPOC>2200</IPOC></Rob>";
  packets[301] = "<Rob><RIst X=\"500\" Y=\"1e300\" Z=\"700\" A=\"0\" B=\"0\" C=\"180\"/><IPOC>2204</IPOC></Rob>";
  cell::test::RsiPeer foreign(ep.port());  // the robot's address, another port: dropped
  char buf[2048];
  for (int i = 0; i < 50; ++i) {  // warm-up: first packets, start pose latched
    peer.send(packets[static_cast<std::size_t>(i)]);
    peer.recv(buf, sizeof buf, 100);
  }
  const cell::Pose targets[2] = {cell::poseFromKuka({520, 10, 690, 5, 0, 178}), cell::poseFromKuka({500, 0, 700, 0, 0, 180})};
  const uint64_t id = ep.sendTrajectory(targets, 2);  // built before counting (non-RT side)
  REQUIRE(id != 0);
  ep.setVacuum(true);
  std::size_t answered = 0;
  cell::bench::startCounting();
  for (std::size_t i = 50; i < packets.size(); ++i) {
    // With a standby, two cycles stop mid-way for 3 ms (a core taken away): the other thread
    // covers them and what comes meanwhile, also without allocating or locking.
    if (standby_cpu >= 0 && (i == 600 || i == 1200)) ep.injectStall(1, 3000);
    if (i == 80) ep.hold();  // while moving: the hold ramp
    if (i == 1800) ep.requestStop();  // the stop: Stop=1 once at rest
    if (i % 100 == 0) foreign.send(packets[i]);
    if (busy_poll_us > 0) std::this_thread::sleep_for(std::chrono::microseconds(900));
    peer.send(packets[i]);
    answered += peer.recv(buf, sizeof buf, 100) > 0 ? 1 : 0;
  }
  cell::bench::stopCounting();
  const uint64_t allocs = cell::bench::allocations();
  const uint64_t locks = cell::bench::mutexLocks();
  CHECK(allocs == 0);
  CHECK(locks == 0);
  // The malformed packet is answered too: its IPOC was read before the break.
  CHECK(answered == packets.size() - 50);
  for (int i = 0; i < 100 && ep.health().parse_errors == 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  CHECK(ep.health().parse_errors == 1);
  // Every packet was served by exactly one of the threads: one answer each, none twice.
  CHECK(ep.health().answered == packets.size());
  CHECK(ep.health().packets == packets.size());
  if (standby_cpu < 0) CHECK(ep.health().standby_answered == 0);
  if (standby_cpu < 0) CHECK(ep.health().covered == 0);
  else CHECK(ep.health().covered >= 2);
  CHECK(ep.state().stopping);
  CHECK(ep.health().bad_values == 2);
  CHECK(ep.health().dropped_foreign == 20);
  CHECK(ep.state().trajectory_failed);  // the hold ended it
  // Sleeping never counts a packet as busy polled (how many the window caught depends on the
  // scheduler: rsi-bench reports it, no test asserts it).
  if (busy_poll_us == 0) CHECK(ep.health().busy_polled == 0);
}

TEST_CASE("Axis mode: IK on the RSI thread allocates nothing and takes no lock") {
  cell::RsiConfig c;
  c.listen_port = 0;
  c.lock_memory = false;
  c.rt_priority = 0;
  c.mode = cell::RsiMode::Axis;
  cell::ManualClock clock(0);  // one cycle per packet, so that the arm moves through the plan
  cell::rsi::RsiEndpoint ep(c, clock);
  ep.start();
  cell::test::RsiPeer peer(ep.port());
  std::vector<std::string> packets;
  for (unsigned long long i = 0; i < 1500; ++i)
    packets.push_back("<Rob Type=\"KUKA\"><AIPos A1=\"0\" A2=\"-90\" A3=\"90\" A4=\"0\" A5=\"60\" A6=\"0\"/>"
                      "<ASPos A1=\"0\" A2=\"-90\" A3=\"90\" A4=\"0\" A5=\"60\" A6=\"0\"/><IPOC>" +
                      std::to_string(5000 + 4 * i) + "</IPOC></Rob>");
  char buf[2048];
  for (int i = 0; i < 50; ++i) {
    peer.send(packets[static_cast<std::size_t>(i)]);
    peer.recv(buf, sizeof buf, 100);
  }
  const cell::Pose start = ep.kinematics().forward({0, -90, 90, 0, 60, 0});
  cell::Pose targets[2] = {start, start};
  targets[0].translation() += Eigen::Vector3d(0.05, 0.08, -0.1);
  const uint64_t id = ep.sendTrajectory(targets, 2);
  REQUIRE(id != 0);
  std::size_t answered = 0;
  cell::bench::startCounting();
  for (std::size_t i = 50; i < packets.size(); ++i) {
    clock.advanceNs(4'000'000);
    peer.send(packets[i]);
    answered += peer.recv(buf, sizeof buf, 100) > 0 ? 1 : 0;
  }
  cell::bench::stopCounting();
  CHECK(cell::bench::allocations() == 0);
  CHECK(cell::bench::mutexLocks() == 0);
  CHECK(answered == packets.size() - 50);
  const auto s = ep.state();
  CHECK(s.trajectory_id == id);
  CHECK(s.trajectory_done);
  CHECK(ep.health().ik_failures == 0);
}

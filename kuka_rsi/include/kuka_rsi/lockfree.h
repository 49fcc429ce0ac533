#pragma once
// Lock-free hand-offs between the RSI real-time thread and the rest of the daemon.
// Every RT-side operation here is wait-free or lock-free, allocation-free and noexcept.
#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <type_traits>

namespace cell::rsi {

/// Single-producer single-consumer ring of trivially copyable items. push() drops the item
/// (returns false) when full: the producer never waits.
template <class T, std::size_t N>
class SpscRing {
  static_assert(std::is_trivially_copyable_v<T>);
  static_assert((N & (N - 1)) == 0, "N must be a power of two");

 public:
  bool push(const T& v) noexcept {
    const std::size_t h = head_.load(std::memory_order_relaxed);
    if (h - tail_.load(std::memory_order_acquire) >= N) return false;
    buf_[h & (N - 1)] = v;
    head_.store(h + 1, std::memory_order_release);
    return true;
  }
  bool pop(T& v) noexcept {
    const std::size_t t = tail_.load(std::memory_order_relaxed);
    if (t == head_.load(std::memory_order_acquire)) return false;
    v = buf_[t & (N - 1)];
    tail_.store(t + 1, std::memory_order_release);
    return true;
  }

 private:
  std::array<T, N> buf_{};
  alignas(64) std::atomic<std::size_t> head_{0};
  alignas(64) std::atomic<std::size_t> tail_{0};
};

/// One writer (the RT thread), any number of readers that retry; the writer never waits.
template <class T>
class SeqLock {
  static_assert(std::is_trivially_copyable_v<T>);

 public:
  void store(const T& v) noexcept {
    const uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_release);
    copyIn(v);
    std::atomic_thread_fence(std::memory_order_release);
    seq_.store(s + 2, std::memory_order_release);
  }
  T load() const noexcept {
    T out;
    while (true) {
      const uint64_t s0 = seq_.load(std::memory_order_acquire);
      if (s0 & 1) continue;
      copyOut(out);
      std::atomic_thread_fence(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s0) return out;
    }
  }

  /// One attempt, never waits: false when the writer was in the middle of a store (for a reader
  /// that must not spin on a writer that may be stopped there).
  bool tryLoad(T& out) const noexcept {
    const uint64_t s0 = seq_.load(std::memory_order_acquire);
    if (s0 & 1) return false;
    copyOut(out);
    std::atomic_thread_fence(std::memory_order_acquire);
    return seq_.load(std::memory_order_relaxed) == s0;
  }

 private:
  // Word-wise atomic copies keep the data race formally defined.
  static constexpr std::size_t kWords = (sizeof(T) + 7) / 8;
  void copyIn(const T& v) noexcept {
    uint64_t w[kWords] = {};
    __builtin_memcpy(w, &v, sizeof(T));
    for (std::size_t i = 0; i < kWords; ++i) data_[i].store(w[i], std::memory_order_relaxed);
  }
  void copyOut(T& v) const noexcept {
    uint64_t w[kWords];
    for (std::size_t i = 0; i < kWords; ++i) w[i] = data_[i].load(std::memory_order_relaxed);
    __builtin_memcpy(&v, w, sizeof(T));
  }
  std::atomic<uint64_t> seq_{0};
  std::array<std::atomic<uint64_t>, kWords> data_{};
};

/// Hand-off of pre-allocated immutable objects: the writer fills a free slot and publishes
/// its index (pending); the RT reader moves the pending index to "offered", and after the
/// cycle that decided on the offer, settles on the object it now follows ("active") or none.
/// An offer survives cycles that decide nothing (a repeated packet): it is never lost between
/// the hand-over and the decision. Slot state lives in one atomic word (offered << 16 |
/// pending << 8 | active), so a slot is never written while the reader may use it.
template <class T, int N>
class Mailbox {
  static_assert(N >= 4 && N < 255);

 public:
  static constexpr uint32_t kNone = 0xFF;
  /// Writer side: a slot that is neither active, pending nor offered, to fill. Not for the
  /// RT thread.
  T* beginWrite(int& slot) noexcept {
    const uint32_t s = state_.load(std::memory_order_acquire);
    for (int i = 0; i < N; ++i) {
      const auto u = static_cast<uint32_t>(i);
      if (u != active(s) && u != pending(s) && u != offered(s)) {
        slot = i;
        return &slots_[static_cast<std::size_t>(i)];
      }
    }
    slot = -1;
    return nullptr;
  }
  /// Writer side: publish the filled slot (replaces a pending one not yet taken).
  void publish(int slot) noexcept {
    uint32_t s = state_.load(std::memory_order_acquire);
    while (!state_.compare_exchange_weak(s, (s & 0xFF00FFu) | (static_cast<uint32_t>(slot) << 8), std::memory_order_acq_rel)) {
    }
  }
  /// RT side: the object on offer: the pending one, newly taken (`fresh`), else the one
  /// offered before and not yet decided on, else null.
  const T* offer(bool& fresh) noexcept {
    uint32_t s = state_.load(std::memory_order_acquire);
    fresh = false;
    while (pending(s) != kNone) {
      const uint32_t next = (pending(s) << 16) | (kNone << 8) | active(s);
      if (state_.compare_exchange_weak(s, next, std::memory_order_acq_rel)) {
        s = next;
        fresh = true;
        break;
      }
    }
    return offered(s) == kNone ? nullptr : &slots_[offered(s)];
  }
  /// RT side: the offer is decided on; `now_active` is what the reader follows from here
  /// (one of the slots, or null).
  void settle(const T* now_active) noexcept {
    const uint32_t a = now_active ? static_cast<uint32_t>(now_active - slots_.data()) : kNone;
    uint32_t s = state_.load(std::memory_order_acquire);
    while (!state_.compare_exchange_weak(s, (kNone << 16) | (s & 0xFF00u) | a, std::memory_order_acq_rel)) {
    }
  }

 private:
  static uint32_t active(uint32_t s) noexcept { return s & 0xFF; }
  static uint32_t pending(uint32_t s) noexcept { return (s >> 8) & 0xFF; }
  static uint32_t offered(uint32_t s) noexcept { return (s >> 16) & 0xFF; }
  std::array<T, N> slots_{};
  std::atomic<uint32_t> state_{(kNone << 16) | (kNone << 8) | kNone};
};

}  // namespace cell::rsi

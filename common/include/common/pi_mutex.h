#pragma once
// A mutex with priority inheritance, for data shared between a real-time thread of the
// simulator (the simulated robot runs SCHED_FIFO, as a robot is its own machine) and ordinary
// threads: an ordinary thread holding it runs at the waiter's priority until it lets go, so a
// busy machine cannot hold the robot up behind it.

#include <pthread.h>

namespace cell {

class PiMutex {
 public:
  PiMutex() {
    pthread_mutexattr_t a;
    pthread_mutexattr_init(&a);
    pthread_mutexattr_setprotocol(&a, PTHREAD_PRIO_INHERIT);  // unsupported: an ordinary mutex
    pthread_mutex_init(&m_, &a);
    pthread_mutexattr_destroy(&a);
  }
  ~PiMutex() { pthread_mutex_destroy(&m_); }
  PiMutex(const PiMutex&) = delete;
  PiMutex& operator=(const PiMutex&) = delete;
  void lock() { pthread_mutex_lock(&m_); }
  void unlock() { pthread_mutex_unlock(&m_); }
  bool try_lock() { return pthread_mutex_trylock(&m_) == 0; }

 private:
  pthread_mutex_t m_;
};

}  // namespace cell

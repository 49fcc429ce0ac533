#pragma once
// Seeded random numbers: every random choice in bincell is reproducible from a seed.
#include <cstdint>
#include <random>

namespace cell {

class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}
  double uniform(double lo = 0.0, double hi = 1.0);
  double normal(double mean = 0.0, double sigma = 1.0);
  /// Uniform integer in [lo, hi].
  int64_t integer(int64_t lo, int64_t hi);
  bool bernoulli(double p) { return uniform() < p; }
  std::mt19937_64& engine() { return engine_; }

 private:
  std::mt19937_64 engine_;
};

}  // namespace cell

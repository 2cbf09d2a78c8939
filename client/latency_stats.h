// Latency samples and their percentiles, for the stream load generator.
#pragma once

#include <vector>

namespace retarget {

// Percentiles use the nearest-rank method: the p-th percentile of n sorted
// samples is the sample at 1-based rank ceil(p / 100 * n) (rank 1 for p = 0),
// so it is always an observed value; p50 of {1, 2, 3, 4} is 2, p99 of 100
// samples is the 99th smallest. Every statistic of an empty set is 0.
class LatencyStats {
 public:
  void Add(double value) {
    samples_.push_back(value);
    sorted_ = false;
  }
  void Merge(const LatencyStats& other);
  int count() const { return static_cast<int>(samples_.size()); }
  // p in [0, 100] (clamped).
  double Percentile(double p) const;
  double Mean() const;
  double Max() const;

 private:
  mutable std::vector<double> samples_;
  mutable bool sorted_ = true;
};

}  // namespace retarget

#include "client/latency_stats.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace retarget {

void LatencyStats::Merge(const LatencyStats& other) {
  samples_.insert(samples_.end(), other.samples_.begin(), other.samples_.end());
  sorted_ = false;
}

double LatencyStats::Percentile(double p) const {
  if (samples_.empty()) return 0.0;
  if (!sorted_) {
    std::sort(samples_.begin(), samples_.end());
    sorted_ = true;
  }
  p = std::clamp(p, 0.0, 100.0);
  const double n = static_cast<double>(samples_.size());
  // A tiny tolerance so that e.g. 95 / 100 * 20 = 19 does not round up to 20.
  long rank = static_cast<long>(std::ceil(p / 100.0 * n - 1e-9));
  rank = std::clamp(rank, 1L, static_cast<long>(samples_.size()));
  return samples_[rank - 1];
}

double LatencyStats::Mean() const {
  if (samples_.empty()) return 0.0;
  return std::accumulate(samples_.begin(), samples_.end(), 0.0) / samples_.size();
}

double LatencyStats::Max() const {
  if (samples_.empty()) return 0.0;
  return *std::max_element(samples_.begin(), samples_.end());
}

}  // namespace retarget

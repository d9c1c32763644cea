#pragma once
// Private: a minimal fork-join loop on std::thread (no OpenMP dependency).

#include <algorithm>
#include <cstdint>
#include <thread>
#include <vector>

namespace gwsim::segmentation::detail {

/// Calls fn(begin, end) on contiguous chunks of [0, n) on up to hardware_concurrency threads.
/// Chunks below `min_chunk` items run on fewer threads (thread start-up is not free).
template <class Fn>
void parallel_for(std::int64_t n, Fn&& fn, std::int64_t min_chunk = 1) {
  if (n <= 0) return;
  const std::int64_t hw = std::max<std::int64_t>(1, std::thread::hardware_concurrency());
  const std::int64_t threads = std::clamp<std::int64_t>(n / std::max<std::int64_t>(min_chunk, 1), 1, hw);
  if (threads <= 1) {
    fn(std::int64_t{0}, n);
    return;
  }
  std::vector<std::thread> pool;
  const std::int64_t chunk = (n + threads - 1) / threads;
  for (std::int64_t t = 0; t < threads; ++t) {
    const std::int64_t b = t * chunk, e = std::min(n, b + chunk);
    if (b >= e) break;
    pool.emplace_back([&fn, b, e] { fn(b, e); });
  }
  for (auto& th : pool) th.join();
}

}  // namespace gwsim::segmentation::detail

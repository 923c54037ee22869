#include "vbif/continuation/thread_team.h"

#include <chrono>
#include <stdexcept>

namespace vbif {
namespace {

inline void CpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#else
  std::this_thread::yield();
#endif
}

// Waits while `a` holds `old` and returns the new value: spinning for up to
// kSpin, then asleep on a futex (std::atomic::wait). A futex wake-up costs
// tens of microseconds, which on the car's branch, with a loop every ~50 us,
// cost most of the gain (bench_orbits_car threads=2, runs alternating with
// threads=1 on a noisy machine: 0.90-0.98 s wall with a 0.2 ms spin against
// 0.94-1.04 s on one thread, 0.75-0.84 s with 2 ms against 0.97-1.04 s;
// yielding the CPU between polls after 50 us gave no clear gain).
template <typename T>
T AwaitChange(const std::atomic<T>& a, T old) {
  constexpr auto kSpin = std::chrono::microseconds(2000);
  const auto start = std::chrono::steady_clock::now();
  for (int i = 1;; ++i) {
    const T v = a.load(std::memory_order_acquire);
    if (v != old) return v;
    CpuRelax();
    if (i % 64 == 0 && std::chrono::steady_clock::now() - start > kSpin) break;
  }
  for (;;) {
    a.wait(old, std::memory_order_acquire);
    const T v = a.load(std::memory_order_acquire);
    if (v != old) return v;
  }
}

}  // namespace

ThreadTeam::ThreadTeam(int threads) {
  if (threads < 1) throw std::invalid_argument("ThreadTeam: threads must be >= 1");
  errors_.resize(static_cast<size_t>(threads));
  workers_.reserve(static_cast<size_t>(threads - 1));
  for (int s = 1; s < threads; ++s) workers_.emplace_back([this, s] { Work(s); });
}

ThreadTeam::~ThreadTeam() {
  stop_.store(true, std::memory_order_relaxed);
  generation_.fetch_add(1, std::memory_order_release);
  generation_.notify_all();
  for (std::thread& t : workers_) t.join();
}

void ThreadTeam::RunChunk(int slot) {
  const long c = count_, p = size();
  const int begin = static_cast<int>(c * slot / p), end = static_cast<int>(c * (slot + 1) / p);
  if (begin >= end) return;
  try {
    (*task_)(begin, end, slot);
  } catch (...) {
    errors_[static_cast<size_t>(slot)] = std::current_exception();
  }
}

void ThreadTeam::Work(int slot) {
  unsigned seen = 0;
  for (;;) {
    seen = AwaitChange(generation_, seen);
    if (stop_.load(std::memory_order_relaxed)) return;
    RunChunk(slot);
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) pending_.notify_one();
  }
}

void ThreadTeam::For(int count, const std::function<void(int, int, int)>& fn) {
  if (count <= 0) return;
  if (workers_.empty() || count == 1) {
    fn(0, count, 0);
    return;
  }
  task_ = &fn;
  count_ = count;
  for (std::exception_ptr& e : errors_) e = nullptr;
  pending_.store(static_cast<int>(workers_.size()), std::memory_order_relaxed);
  generation_.fetch_add(1, std::memory_order_release);
  generation_.notify_all();
  RunChunk(0);
  for (int left = pending_.load(std::memory_order_acquire); left != 0;)
    left = AwaitChange(pending_, left);
  task_ = nullptr;
  for (const std::exception_ptr& e : errors_)
    if (e) std::rethrow_exception(e);
}

}  // namespace vbif

// ThreadTeam: a fixed team of threads for fork-join loops over independent
// items (the collocation intervals of CollocationSystem). For(count, fn)
// splits [0, count) into size() contiguous chunks, one per thread (the
// calling thread takes the first), and returns when all are done. The
// chunks depend only on count and size(), and every item is computed by the
// same operations whichever thread runs it, so a loop whose items are
// independent gives the same bits on any number of threads.
//
// Between loops a worker spins for a short while (the next loop of a
// Newton iteration usually follows within microseconds) and then sleeps on
// a futex (std::atomic::wait). One loop at a time: a team is not shared
// between threads that run loops concurrently.
#pragma once

#include <atomic>
#include <exception>
#include <functional>
#include <thread>
#include <vector>

namespace vbif {

class ThreadTeam {
 public:
  // threads >= 1 (1: no worker threads, For runs the loop in place).
  // Throws std::invalid_argument otherwise.
  explicit ThreadTeam(int threads);
  ~ThreadTeam();
  ThreadTeam(const ThreadTeam&) = delete;
  ThreadTeam& operator=(const ThreadTeam&) = delete;

  int size() const { return static_cast<int>(workers_.size()) + 1; }

  // fn(begin, end, slot) on the chunks of [0, count); slot in [0, size())
  // names the thread (for per-thread workspaces). An exception thrown by
  // any chunk is rethrown here (the first one), after all chunks ended.
  void For(int count, const std::function<void(int, int, int)>& fn);

 private:
  void Work(int slot);
  void RunChunk(int slot);

  std::vector<std::thread> workers_;
  const std::function<void(int, int, int)>* task_ = nullptr;
  int count_ = 0;
  std::atomic<unsigned> generation_{0};
  std::atomic<int> pending_{0};
  std::atomic<bool> stop_{false};
  std::vector<std::exception_ptr> errors_;
};

}  // namespace vbif

// A fixed set of worker threads running parallel_for over index ranges (the muscles of a frame,
// the meshes to deform, the skin's pieces).
#pragma once

#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace musclerig {

// A fixed set of worker threads running parallel_for over index ranges.
class ThreadPool {
 public:
  explicit ThreadPool(int threads = 0);  // 0: hardware concurrency
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;
  int size() const { return static_cast<int>(workers_.size()) + 1; }  // the caller works too
  // Calls fn(i) for i in [0, n), spread over the threads; returns when all are done.
  void parallel_for(int n, const std::function<void(int)>& fn);

 private:
  void work(int id);
  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable start_, done_;
  const std::function<void(int)>* job_ = nullptr;
  int n_ = 0;
  int next_ = 0;
  int running_ = 0;
  long long generation_ = 0;
  bool stop_ = false;
};

}  // namespace musclerig

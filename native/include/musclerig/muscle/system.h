// Many muscles stepped together, in parallel across muscles. Each muscle's step reads and writes
// only its own state, so results are bit-identical whatever the thread count or schedule.
#pragma once

#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/muscle.h"

namespace musclerig::muscle {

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

// One mesh to deform: a binding, its grid's node positions [grid_nodes*3] (mm), the output
// [vertex_count*3] float32, and an optional 3x4 row-major affine applied to each vertex.
struct DeformJob {
  const SurfaceBinding* binding = nullptr;
  const double* nodes = nullptr;
  float* out = nullptr;
  const double* affine = nullptr;
};

class MuscleSystem {
 public:
  explicit MuscleSystem(int threads = 0);
  int add(std::shared_ptr<Muscle> m);  // returns its index
  int size() const { return static_cast<int>(muscles_.size()); }
  Muscle& muscle(int i) { return *muscles_.at(i); }
  const Muscle& muscle(int i) const { return *muscles_.at(i); }
  void set_threads(int threads);
  int threads() const { return pool_->size(); }
  void step(double dt);
  // Steps only the muscles with these indices (in parallel); the others are left untouched.
  // Returns one message per entry of `which`: "" where the muscle stepped, else why it could not
  // (one muscle's failure never stops the others).
  std::vector<std::string> step_some(double dt, const std::vector<int>& which);
  int total_particles() const;
  // Deforms every job's mesh, in parallel across jobs (each writes only its own output).
  void deform(const std::vector<DeformJob>& jobs);

 private:
  std::vector<std::shared_ptr<Muscle>> muscles_;
  std::unique_ptr<ThreadPool> pool_;
};

}  // namespace musclerig::muscle

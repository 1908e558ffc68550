#include "musclerig/muscle/system.h"

#include <algorithm>
#include <exception>
#include <string>

#include "musclerig/errors.h"

namespace musclerig::muscle {

ThreadPool::ThreadPool(int threads) {
  if (threads <= 0) threads = std::max(1u, std::thread::hardware_concurrency());
  for (int i = 1; i < threads; ++i) workers_.emplace_back([this, i] { work(i); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  start_.notify_all();
  for (std::thread& t : workers_) t.join();
}

void ThreadPool::work(int) {
  long long seen = 0;
  for (;;) {
    const std::function<void(int)>* job;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      start_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      job = job_;
    }
    for (;;) {
      int i;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (next_ >= n_) break;
        i = next_++;
      }
      (*job)(i);
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (--running_ == 0) done_.notify_all();
    }
  }
}

void ThreadPool::parallel_for(int n, const std::function<void(int)>& fn) {
  if (n <= 0) return;
  if (workers_.empty() || n == 1) {
    for (int i = 0; i < n; ++i) fn(i);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    job_ = &fn;
    n_ = n;
    next_ = 0;
    running_ = static_cast<int>(workers_.size());
    ++generation_;
  }
  start_.notify_all();
  for (;;) {
    int i;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (next_ >= n_) break;
      i = next_++;
    }
    fn(i);
  }
  std::unique_lock<std::mutex> lock(mutex_);
  done_.wait(lock, [&] { return running_ == 0; });
  job_ = nullptr;
}

MuscleSystem::MuscleSystem(int threads) : pool_(std::make_unique<ThreadPool>(threads)) {}

int MuscleSystem::add(std::shared_ptr<Muscle> m) {
  if (!m) throw ValidationError("muscle system: cannot add an empty muscle");
  muscles_.push_back(std::move(m));
  return size() - 1;
}

void MuscleSystem::set_threads(int threads) { pool_ = std::make_unique<ThreadPool>(threads); }

void MuscleSystem::step(double dt) {
  // A muscle that throws (it should not: inputs are validated up front) must not take the
  // others down or leave a worker stuck: the first error is rethrown after all have run.
  std::exception_ptr error;
  std::mutex error_mutex;
  const std::function<void(int)> fn = [&](int i) {
    try {
      muscles_[i]->step(dt);
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
    }
  };
  pool_->parallel_for(size(), fn);
  if (error) std::rethrow_exception(error);
}

std::vector<std::string> MuscleSystem::step_some(double dt, const std::vector<int>& which) {
  for (int i : which)
    if (i < 0 || i >= size()) throw ValidationError("muscle system: no muscle " + std::to_string(i));
  std::vector<std::string> errors(which.size());
  const std::function<void(int)> fn = [&](int k) {
    try {
      muscles_[which[k]]->step(dt);
    } catch (const std::exception& e) {
      errors[k] = e.what();
    } catch (...) {
      errors[k] = "muscle '" + muscles_[which[k]]->name() + "': unknown error while stepping";
    }
  };
  pool_->parallel_for(static_cast<int>(which.size()), fn);
  return errors;
}

void MuscleSystem::deform(const std::vector<DeformJob>& jobs) {
  for (size_t k = 0; k < jobs.size(); ++k)
    if (!jobs[k].binding || !jobs[k].nodes || !jobs[k].out)
      throw ValidationError("muscle system: deform job " + std::to_string(k) + " is incomplete");
  const std::function<void(int)> fn = [&](int k) {
    const DeformJob& j = jobs[k];
    deform_surface(*j.binding, j.nodes, j.out, j.affine);
  };
  pool_->parallel_for(static_cast<int>(jobs.size()), fn);
}

int MuscleSystem::total_particles() const {
  int n = 0;
  for (const auto& m : muscles_) n += m->node_count();
  return n;
}

}  // namespace musclerig::muscle

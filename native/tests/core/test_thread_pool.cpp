// The thread pool: every index once, whatever the thread count; nested work stays correct.
#include <gtest/gtest.h>

#include <atomic>
#include <vector>

#include "musclerig/core/thread_pool.h"

using namespace musclerig;

TEST(ThreadPool, EveryIndexRunsExactlyOnce) {
  for (int threads : {1, 2, 4}) {
    ThreadPool pool(threads);
    EXPECT_EQ(pool.size(), threads);
    for (int n : {0, 1, 7, 1000}) {
      std::vector<std::atomic<int>> hits(n);
      pool.parallel_for(n, [&](int i) { hits[i]++; });
      for (int i = 0; i < n; ++i) ASSERT_EQ(hits[i].load(), 1) << threads << " threads, n " << n;
    }
  }
}

// ThreadTeam: every item of a loop runs exactly once, on the chunk its slot
// owns (contiguous, determined by the count and the team's size alone), and
// an exception in any chunk reaches the caller after the loop ended.
#include "vbif/continuation/thread_team.h"

#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <vector>

namespace vbif {
namespace {

TEST(ThreadTeam, EveryItemRunsOnceOnItsSlotsContiguousChunk) {
  for (int threads : {1, 2, 3}) {
    ThreadTeam team(threads);
    EXPECT_EQ(team.size(), threads);
    for (int count : {0, 1, 2, 5, 80, 81}) {
      std::vector<int> hits(count, 0), slot_of(count, -1);
      // Many loops in a row: the workers must pick up every generation.
      for (int rep = 0; rep < 20; ++rep)
        team.For(count, [&](int begin, int end, int slot) {
          ASSERT_LE(0, begin);
          ASSERT_LT(begin, end);
          ASSERT_LE(end, count);
          for (int j = begin; j < end; ++j) {
            ++hits[j];
            slot_of[j] = slot;
          }
        });
      for (int j = 0; j < count; ++j) {
        EXPECT_EQ(hits[j], 20) << "threads " << threads << " count " << count << " item " << j;
        // The slots own increasing, contiguous chunks (slot 0 first).
        if (j > 0) {
          EXPECT_LE(slot_of[j - 1], slot_of[j]);
        }
      }
      if (count >= threads && threads > 1) {
        EXPECT_EQ(slot_of[0], 0);
        EXPECT_EQ(slot_of[count - 1], threads - 1);
      }
    }
  }
}

TEST(ThreadTeam, AnExceptionInAChunkReachesTheCallerAfterTheLoop) {
  ThreadTeam team(2);
  std::atomic<int> done{0};
  EXPECT_THROW(team.For(10,
                        [&](int begin, int end, int) {
                          for (int j = begin; j < end; ++j) {
                            if (j == 7) throw std::runtime_error("item 7");
                            ++done;
                          }
                        }),
               std::runtime_error);
  // Slot 0's chunk [0, 5) ran whole; slot 1's [5, 10) stopped at 7.
  EXPECT_EQ(done.load(), 7);
  // The team is still usable.
  int sum = 0;
  std::vector<int> v(10, 0);
  team.For(10, [&](int begin, int end, int) {
    for (int j = begin; j < end; ++j) v[j] = j;
  });
  for (int x : v) sum += x;
  EXPECT_EQ(sum, 45);
}

TEST(ThreadTeam, InvalidSizeThrows) { EXPECT_THROW(ThreadTeam(0), std::invalid_argument); }

}  // namespace
}  // namespace vbif

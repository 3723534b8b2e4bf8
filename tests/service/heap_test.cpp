// The heap figures of the service's STATUS and its daily `memory:` line (service/heap.hpp): what glibc's
// allocator reports follows what the program allocates and frees.
#include "service/heap.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <memory>
#include <regex>

namespace moura {
namespace {

TEST(Heap, InUseFollowsAnAllocationAndHeldCoversIt) {
#ifdef MOURA_SANITIZED
  GTEST_SKIP() << "under the sanitizers the allocator is ASan's, not glibc's";
#endif
  const HeapFigures before = heap_figures();
  ASSERT_TRUE(before.known);
  constexpr std::size_t kBytes = std::size_t{64} << 20;
  auto block = std::make_unique<char[]>(kBytes);
  std::memset(block.get(), 1, kBytes);
  const HeapFigures during = heap_figures();
  EXPECT_GE(during.in_use, before.in_use + kBytes);
  EXPECT_GE(during.held, during.in_use);
  EXPECT_GE(during.mmapped, kBytes);  // a block this large is mmapped on its own
  EXPECT_EQ(block[kBytes - 1], 1);
  block.reset();
  const HeapFigures after = heap_figures();
  EXPECT_LE(after.in_use + kBytes / 2, during.in_use);
  EXPECT_TRUE(std::regex_match(heap_text(after), std::regex(R"(heap \d+\.\d MiB in use, \d+\.\d MiB held)")))
      << heap_text(after);
}

// glibc's dynamic threshold: once a block of 8 MiB was mmapped and freed, one of 4 MiB comes from an
// arena (and stays held there when freed); with heap_return_large_blocks(256 KiB), as `moura serve` sets
// it, a large block the arena cannot give from what it holds free is mmapped again, and given back when
// freed (what an arena holds free it still gives first: the threshold is only asked when it must grow).
TEST(Heap, LargeBlocksAreMmappedAgainOnceReturnLargeBlocksIsSet) {
#ifdef MOURA_SANITIZED
  GTEST_SKIP() << "under the sanitizers the allocator is ASan's, not glibc's";
#endif
  const auto allocate = [](std::size_t bytes) {
    auto p = std::make_unique<char[]>(bytes);
    std::memset(p.get(), 2, bytes);
    return p;
  };
  allocate(std::size_t{8} << 20).reset();  // raises the dynamic threshold to 8 MiB
  const std::size_t before = heap_figures().mmapped;
  auto from_arena = allocate(std::size_t{4} << 20);
  EXPECT_LT(heap_figures().mmapped, before + (std::size_t{4} << 20));
  from_arena.reset();
  ASSERT_TRUE(heap_return_large_blocks(256 * 1024));
  const std::size_t set = heap_figures().mmapped;
  // 6 MiB: more than the arena's free 4 MiB, under the 8 MiB the threshold had risen to.
  auto mapped = allocate(std::size_t{6} << 20);
  EXPECT_GE(heap_figures().mmapped, set + (std::size_t{6} << 20));
  mapped.reset();
  EXPECT_LT(heap_figures().mmapped, set + (std::size_t{6} << 20));
}

TEST(Heap, UnknownFiguresSayNothing) {
  EXPECT_EQ(heap_text(HeapFigures{}), "");
}

}  // namespace
}  // namespace moura

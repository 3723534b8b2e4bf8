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

TEST(Heap, UnknownFiguresSayNothing) {
  EXPECT_EQ(heap_text(HeapFigures{}), "");
}

}  // namespace
}  // namespace moura

#include "service/heap.hpp"

#include <cstdlib>
#include <cstring>

#include <fmt/format.h>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

// Under AddressSanitizer the allocator is ASan's, and glibc's figures say nothing of it.
#if defined(__SANITIZE_ADDRESS__)
#define MOURA_HEAP_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define MOURA_HEAP_ASAN 1
#endif
#endif

namespace moura {

HeapFigures heap_figures() {
  HeapFigures h;
#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 33)) && \
    !defined(MOURA_HEAP_ASAN)
  const struct mallinfo2 m = ::mallinfo2();
  h.known = true;
  h.in_use = m.uordblks + m.hblkhd;
  h.held = m.arena + m.hblkhd;
  h.mmapped = m.hblkhd;
#endif
  return h;
}

bool heap_return_large_blocks(std::size_t bytes) {
#if defined(__GLIBC__) && !defined(MOURA_HEAP_ASAN)
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  if (std::getenv("MALLOC_MMAP_THRESHOLD_") != nullptr ||
      (tunables != nullptr && std::strstr(tunables, "malloc.mmap_threshold") != nullptr))
    return false;
  return ::mallopt(M_MMAP_THRESHOLD, static_cast<int>(bytes)) == 1;
#else
  (void)bytes;
  return false;
#endif
}

std::string heap_text(const HeapFigures& h) {
  if (!h.known) return {};
  constexpr double kMiB = 1 << 20;
  return fmt::format("heap {:.1f} MiB in use, {:.1f} MiB held", static_cast<double>(h.in_use) / kMiB,
                     static_cast<double>(h.held) / kMiB);
}

}  // namespace moura

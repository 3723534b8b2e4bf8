// The process's heap as glibc's allocator sees it (mallinfo2(); docs/operations.md, "Memory"): what the
// program has allocated and not freed ("in use") against what the allocator holds from the system
// ("held": its arenas and mmapped blocks). A leak or a container that keeps growing shows in "in use"; a
// heap that is in use flat while "held" (and VmRSS) grows is fragmentation. For `systemctl status` (the
// service's STATUS) and one log line a day of data.
#pragma once

#include <cstddef>
#include <string>

namespace moura {

struct HeapFigures {
  bool known = false;       // false where the allocator is not glibc's (another libc, AddressSanitizer)
  std::size_t in_use = 0;   // bytes allocated and not freed (uordblks + hblkhd)
  std::size_t held = 0;     // bytes the allocator holds from the system (arena + hblkhd)
  std::size_t mmapped = 0;  // of both: in blocks of their own (hblkhd)
};

// mallinfo2(): every arena locked and walked in turn (tens of microseconds; not for a per-frame path).
HeapFigures heap_figures();

// Blocks of `bytes` or more are mmapped each on its own and given back to the system when freed
// (mallopt(M_MMAP_THRESHOLD), which also ends glibc's dynamic threshold: by default the threshold rises to
// the largest block freed, up to 32 MiB, and from then on the checkpoints' states and the joint fit's
// matrices, MBs each and made again every few minutes, come from the arenas, which keep the memory once
// freed). `moura serve` sets 256 KiB at start (docs/benchmarks.md, "Soak"). Not set when the environment
// sets glibc's own (GLIBC_TUNABLES with malloc.mmap_threshold, or MALLOC_MMAP_THRESHOLD_): the operator's
// choice. True when set.
bool heap_return_large_blocks(std::size_t bytes);

// "heap 61.2 MiB in use, 88.0 MiB held" ("" when unknown).
std::string heap_text(const HeapFigures& h);

}  // namespace moura

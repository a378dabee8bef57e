// Allocation of the large lattice arrays: 2 MiB aligned and, on Linux, marked
// for transparent huge pages (madvise), because the particle links and the
// halo access the 19 population arrays (tens of MB each) at scattered cells,
// and with 4 KiB pages nearly every such access misses the TLB (Debian's
// default THP mode is "madvise": without the hint the arrays get 4 KiB pages).
#pragma once

#include <cstddef>
#include <cstdlib>
#include <new>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace lbm {

template <class T>
struct HugePageAllocator {
  using value_type = T;
  static constexpr std::size_t kHugePage = std::size_t(2) << 20;

  HugePageAllocator() noexcept = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U> &) noexcept {}

  T *allocate(std::size_t n) {
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kHugePage) {  // small arrays: ordinary allocation
      void *p = std::malloc(bytes > 0 ? bytes : 1);
      if (!p) throw std::bad_alloc();
      return static_cast<T *>(p);
    }
    const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
    void *p = std::aligned_alloc(kHugePage, rounded);
    if (!p) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    madvise(p, rounded, MADV_HUGEPAGE);  // a hint: failure only costs speed
#endif
    return static_cast<T *>(p);
  }
  void deallocate(T *p, std::size_t) noexcept { std::free(p); }

  template <class U>
  bool operator==(const HugePageAllocator<U> &) const noexcept {
    return true;
  }
  template <class U>
  bool operator!=(const HugePageAllocator<U> &) const noexcept {
    return false;
  }
};

}  // namespace lbm

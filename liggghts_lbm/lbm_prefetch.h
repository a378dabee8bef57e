// Software prefetch that the compiler keeps. GCC 12 deletes most
// __builtin_prefetch calls of the coupling's loops at -O2/-O3 (measured: 4 of
// 15 left in coupling_core.o), so on x86-64 the instructions are emitted as
// volatile inline assembly; elsewhere the builtin is the best there is.
#pragma once

namespace lbm {

inline void prefetch_read(const void *p) {
#if defined(__x86_64__) && defined(__GNUC__)
  asm volatile("prefetcht0 %0" : : "m"(*static_cast<const char *>(p)));
#else
  __builtin_prefetch(p);
#endif
}

// For a line about to be written (prefetchw where the CPU has it, i.e. AMD64
// and Intel since Broadwell; a plain prefetch otherwise).
inline void prefetch_write(const void *p) {
#if defined(__x86_64__) && defined(__GNUC__) && defined(__PRFCHW__)
  asm volatile("prefetchw %0" : : "m"(*static_cast<const char *>(p)));
#else
  prefetch_read(p);
#endif
}

}  // namespace lbm

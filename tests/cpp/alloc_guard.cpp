// Counts heap allocations by interposing the C allocator: the test binary defines malloc and
// friends, which every shared library (ours, Eigen's inline code, libstdc++'s operator new)
// resolves to, and forwards them to glibc's __libc_* implementations. Eigen allocates with
// std::malloc, not operator new, so counting operator new alone would miss it.
// Under AddressSanitizer or ThreadSanitizer, which own malloc themselves, nothing is interposed (that would take the
// heap away from the sanitizer) and the guard reports `counting() == false`: the allocation
// tests are then skipped in that build, and run in the normal one (the CI runs both).
#include "alloc_guard.hpp"

#include <cerrno>
#include <cstddef>

namespace {
thread_local bool g_armed = false;
thread_local std::size_t g_count = 0;
[[maybe_unused]] inline void note() {
  if (g_armed) ++g_count;
}
}  // namespace

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)  // g++
#define SAFEREFLEX_SANITIZER_HEAP 1
#elif defined(__has_feature)  // clang says it so
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define SAFEREFLEX_SANITIZER_HEAP 1
#endif
#endif

#if !defined(SAFEREFLEX_SANITIZER_HEAP)
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);
}

extern "C" {
void* malloc(std::size_t size) {
  note();
  return __libc_malloc(size);
}
void* calloc(std::size_t n, std::size_t size) {
  note();
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t size) {
  note();
  return __libc_realloc(p, size);
}
void* memalign(std::size_t align, std::size_t size) {
  note();
  return __libc_memalign(align, size);
}
void* aligned_alloc(std::size_t align, std::size_t size) {
  note();
  return __libc_memalign(align, size);
}
int posix_memalign(void** out, std::size_t align, std::size_t size) {
  note();
  void* p = __libc_memalign(align, size);
  if (!p) return ENOMEM;
  *out = p;
  return 0;
}
void free(void* p) { __libc_free(p); }
}
#endif

namespace safereflex::testing {
AllocationGuard::AllocationGuard() {
  g_count = 0;
  g_armed = true;
}
AllocationGuard::~AllocationGuard() { g_armed = false; }
std::size_t AllocationGuard::count() const { return g_count; }
#if defined(SAFEREFLEX_SANITIZER_HEAP)
bool AllocationGuard::counting() { return false; }
#else
bool AllocationGuard::counting() { return true; }
#endif
}  // namespace safereflex::testing

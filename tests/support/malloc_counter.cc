#include "support/malloc_counter.h"

#include <atomic>
#include <cstddef>

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_mallocs{0};
}  // namespace

extern "C" void* __real_malloc(size_t size);
extern "C" void* __wrap_malloc(size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_mallocs.fetch_add(1, std::memory_order_relaxed);
  return __real_malloc(size);
}

namespace equidiff::testing {

long MallocsDuring(const std::function<void()>& fn) {
  g_mallocs = 0;
  g_counting = true;
  fn();
  g_counting = false;
  return g_mallocs.load();
}

}  // namespace equidiff::testing

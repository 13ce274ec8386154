// Counts heap allocations, for the tests that the diffusion loop allocates nothing. Only for test
// binaries linked with equidiff_malloc_counter and -Wl,--wrap=malloc (tests/CMakeLists.txt):
// every malloc call then goes through the counter.
#pragma once

#include <functional>

namespace equidiff::testing {

// How many malloc calls, on any thread, happened while `fn` ran.
long MallocsDuring(const std::function<void()>& fn);

}  // namespace equidiff::testing

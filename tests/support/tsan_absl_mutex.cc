// ThreadSanitizer builds only (-DEQUIDIFF_TSAN=ON): tells TSan about every absl::Mutex lock and
// unlock and every CondVar wait in the process, gRPC's and abseil's own included. Debian builds
// abseil and gRPC without TSan, so the lock itself (in libabsl_synchronization.so) is invisible to
// it, and every hand-off under a Mutex would be reported as a race.
//
// How: this file defines the Mutex and CondVar functions under their own (mangled) names in the
// test executable, which the dynamic linker searches before any shared library, so every call,
// from the project, from libgrpc or from inside abseil, lands here (ELF symbol interposition; the
// executable exports them: CMakeLists.txt). Each adds the annotation TSan's own instrumented
// mutexes make (sanitizer/tsan_interface.h) and calls the real function, found with
// dlsym(RTLD_NEXT). What stays invisible is gRPC's lock-free code (atomics compiled without TSan):
// docs/testing.md#threadsanitizer.
#include <dlfcn.h>
#include <sanitizer/tsan_interface.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>

namespace {

// Opaque stand-ins with the same calling convention as abseil's types: a Mutex or CondVar is only
// passed by pointer, and absl::Duration and absl::Time (a Duration inside) are trivially
// copyable 16-byte values {int64 seconds, uint32 quarter-nanoseconds}, passed in two registers.
struct Mutex;
struct CondVar;
struct Duration {
  int64_t hi;
  uint32_t lo;
};

// The real function of that mangled name in the next object after this executable (abseil).
template <typename Fn>
Fn Real(const char* symbol) {
  void* f = dlsym(RTLD_NEXT, symbol);
  if (!f) {
    std::fprintf(stderr, "tsan_absl_mutex: %s not found: %s\n", symbol, dlerror());
    std::abort();
  }
  return reinterpret_cast<Fn>(f);
}

// Abseil calls some of these itself (WaitWithTimeout calls WaitWithDeadline, through the same
// interposed name): only the outermost call on a thread is annotated.
thread_local int t_depth = 0;
struct Outermost {
  const bool outermost = t_depth++ == 0;
  ~Outermost() { --t_depth; }
};

void AnnotateUnlock(Mutex* mu) {
  __tsan_mutex_pre_unlock(mu, 0);
  __tsan_mutex_post_unlock(mu, 0);
}
void AnnotateLock(Mutex* mu) {
  __tsan_mutex_pre_lock(mu, 0);
  __tsan_mutex_post_lock(mu, 0, 0);
}

// A wait releases the mutex and takes it again before it returns: told to TSan around the real
// wait (the relock once it has returned, by the guard's destructor).
template <typename Result, typename... Args>
Result AroundWait(Result (*real)(CondVar*, Mutex*, Args...), CondVar* cv, Mutex* mu, Args... args) {
  struct Relock {
    bool outermost;
    Mutex* mu;
    ~Relock() {
      if (outermost) AnnotateLock(mu);
    }
  };
  const Outermost call;
  if (call.outermost) AnnotateUnlock(mu);
  const Relock relock{call.outermost, mu};
  return real(cv, mu, args...);
}

}  // namespace

// The names Debian 12's abseil exports (absl::debian3::...), as nm -D shows them.
#define LOCK "_ZN4absl7debian35Mutex4LockEv"
#define UNLOCK "_ZN4absl7debian35Mutex6UnlockEv"
#define TRY_LOCK "_ZN4absl7debian35Mutex7TryLockEv"
#define DESTROY "_ZN4absl7debian35MutexD1Ev"
#define WAIT "_ZN4absl7debian37CondVar4WaitEPNS0_5MutexE"
#define WAIT_TIMEOUT "_ZN4absl7debian37CondVar15WaitWithTimeoutEPNS0_5MutexENS0_8DurationE"
#define WAIT_DEADLINE "_ZN4absl7debian37CondVar16WaitWithDeadlineEPNS0_5MutexENS0_4TimeE"

extern "C" {

void TsanMutexLock(Mutex* mu) __asm__(LOCK);
void TsanMutexLock(Mutex* mu) {
  static const auto real = Real<void (*)(Mutex*)>(LOCK);
  const Outermost call;
  if (call.outermost) __tsan_mutex_pre_lock(mu, 0);
  real(mu);
  if (call.outermost) __tsan_mutex_post_lock(mu, 0, 0);
}

void TsanMutexUnlock(Mutex* mu) __asm__(UNLOCK);
void TsanMutexUnlock(Mutex* mu) {
  static const auto real = Real<void (*)(Mutex*)>(UNLOCK);
  const Outermost call;
  if (call.outermost) __tsan_mutex_pre_unlock(mu, 0);
  real(mu);
  if (call.outermost) __tsan_mutex_post_unlock(mu, 0);
}

bool TsanMutexTryLock(Mutex* mu) __asm__(TRY_LOCK);
bool TsanMutexTryLock(Mutex* mu) {
  static const auto real = Real<bool (*)(Mutex*)>(TRY_LOCK);
  const Outermost call;
  if (call.outermost) __tsan_mutex_pre_lock(mu, __tsan_mutex_try_lock);
  const bool locked = real(mu);
  if (call.outermost)
    __tsan_mutex_post_lock(mu, locked ? __tsan_mutex_try_lock : __tsan_mutex_try_lock | __tsan_mutex_try_lock_failed, 0);
  return locked;
}

void TsanMutexDestroy(Mutex* mu) __asm__(DESTROY);
void TsanMutexDestroy(Mutex* mu) {
  static const auto real = Real<void (*)(Mutex*)>(DESTROY);
  const Outermost call;
  if (call.outermost) __tsan_mutex_destroy(mu, 0);
  real(mu);
}

void TsanCondVarWait(CondVar* cv, Mutex* mu) __asm__(WAIT);
void TsanCondVarWait(CondVar* cv, Mutex* mu) {
  static const auto real = Real<void (*)(CondVar*, Mutex*)>(WAIT);
  AroundWait(real, cv, mu);
}

bool TsanCondVarWaitWithTimeout(CondVar* cv, Mutex* mu, Duration timeout) __asm__(WAIT_TIMEOUT);
bool TsanCondVarWaitWithTimeout(CondVar* cv, Mutex* mu, Duration timeout) {
  static const auto real = Real<bool (*)(CondVar*, Mutex*, Duration)>(WAIT_TIMEOUT);
  return AroundWait(real, cv, mu, timeout);
}

bool TsanCondVarWaitWithDeadline(CondVar* cv, Mutex* mu, Duration deadline) __asm__(WAIT_DEADLINE);
bool TsanCondVarWaitWithDeadline(CondVar* cv, Mutex* mu, Duration deadline) {
  static const auto real = Real<bool (*)(CondVar*, Mutex*, Duration)>(WAIT_DEADLINE);
  return AroundWait(real, cv, mu, deadline);
}

}  // extern "C"

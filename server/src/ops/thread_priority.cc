#include "ops/thread_priority.h"

#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

namespace equidiff::server {
namespace {

// setpriority(PRIO_PROCESS, tid) addresses one thread on Linux (a thread id is a process id
// there); the process id would address only the main thread.
id_t ThisThreadId() { return static_cast<id_t>(syscall(SYS_gettid)); }

// The kernel's struct sched_attr (linux/sched/types.h, which clashes with <sched.h>'s
// sched_param); glibc 2.36 has no sched_getattr/sched_setattr wrappers either.
struct SchedAttr {
  uint32_t size;
  uint32_t sched_policy;
  uint64_t sched_flags;
  int32_t sched_nice;
  uint32_t sched_priority;
  uint64_t sched_runtime;  // fair class: the requested slice, in nanoseconds
  uint64_t sched_deadline;
  uint64_t sched_period;
};

absl::StatusOr<SchedAttr> ThisThreadSchedAttr() {
  SchedAttr a{};
  if (syscall(SYS_sched_getattr, 0, &a, sizeof a, 0) != 0)
    return absl::InternalError(absl::StrCat("sched_getattr: ", std::strerror(errno)));
  return a;
}

}  // namespace

int ThisThreadNice() {
  errno = 0;
  return getpriority(PRIO_PROCESS, ThisThreadId());  // -1 is a valid nice value: errno tells
}

absl::Status LowerThisThreadPriority(int increment) {
  if (increment < 0 || increment > 19)
    return absl::InvalidArgumentError(absl::StrCat("priority increment ", increment, ": expected 0 to 19"));
  if (increment == 0) return absl::OkStatus();
  errno = 0;
  const int now = getpriority(PRIO_PROCESS, ThisThreadId());
  if (now == -1 && errno != 0) return absl::InternalError(absl::StrCat("getpriority: ", std::strerror(errno)));
  const int target = now + increment > 19 ? 19 : now + increment;
  if (setpriority(PRIO_PROCESS, ThisThreadId(), target) != 0)
    return absl::InternalError(absl::StrCat("setpriority(", target, "): ", std::strerror(errno)));
  return absl::OkStatus();
}

absl::Status MoveThisThreadToIdlePolicy() {
  sched_param param{};
  param.sched_priority = 0;  // the only priority SCHED_IDLE has
  if (const int err = pthread_setschedparam(pthread_self(), SCHED_IDLE, &param); err != 0)
    return absl::InternalError(absl::StrCat("pthread_setschedparam(SCHED_IDLE): ", std::strerror(err)));
  return absl::OkStatus();
}

absl::Status RequestThisThreadSlice(int micros) {
  if (micros != 0 && (micros < 100 || micros > 100'000))
    return absl::InvalidArgumentError(absl::StrCat("time slice ", micros, " us: expected 0 or 100 to 100000"));
  auto attr = ThisThreadSchedAttr();
  if (!attr.ok()) return attr.status();
  // Read, change the slice, write back: policy and nice stay as they are.
  attr->size = sizeof(SchedAttr);
  attr->sched_flags = 0;
  attr->sched_runtime = static_cast<uint64_t>(micros) * 1000;
  if (syscall(SYS_sched_setattr, 0, &*attr, 0) != 0)
    return absl::InternalError(absl::StrCat("sched_setattr(slice ", micros, " us): ", std::strerror(errno)));
  return absl::OkStatus();
}

int ThisThreadSliceMicros() {
  auto attr = ThisThreadSchedAttr();
  return attr.ok() ? static_cast<int>(attr->sched_runtime / 1000) : 0;
}

bool ThisThreadHasIdlePolicy() {
  int policy = 0;
  sched_param param{};
  return pthread_getschedparam(pthread_self(), &policy, &param) == 0 && policy == SCHED_IDLE;
}

}  // namespace equidiff::server

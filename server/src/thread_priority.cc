#include "thread_priority.h"

#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "absl/strings/str_cat.h"

namespace equidiff::server {
namespace {

// setpriority(PRIO_PROCESS, tid) addresses one thread on Linux (a thread id is a process id
// there); the process id would address only the main thread.
id_t ThisThreadId() { return static_cast<id_t>(syscall(SYS_gettid)); }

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

bool ThisThreadHasIdlePolicy() {
  int policy = 0;
  sched_param param{};
  return pthread_getschedparam(pthread_self(), &policy, &param) == 0 && policy == SCHED_IDLE;
}

}  // namespace equidiff::server

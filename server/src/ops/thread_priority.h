// Scheduling priority of the calling thread. The compute threads run at a lower priority than
// the gRPC threads so that, on a machine whose cores are all busy stepping batches, a call that
// admission refuses (or a health check) is answered at once instead of after a compute thread's
// time slice. Linux keeps a nice value per thread, and threads inherit it: the step threads a
// compute thread starts run at its priority too.
#pragma once

#include "absl/status/status.h"

namespace equidiff::server {

// Adds `increment` (0-19) to the calling thread's nice value. Raising nice needs no privilege.
absl::Status LowerThisThreadPriority(int increment);

// Moves the calling thread to SCHED_IDLE, which needs no privilege either. Nice alone lowers a
// thread's share of the CPU but not how soon a waking thread may take the core from it: the
// kernel still lets the running thread finish its slice, so a refusal could wait a few slices
// behind the compute threads. A thread of the normal class that wakes preempts a SCHED_IDLE one
// at once. Within a cgroup of its own (a container) such a thread yields only to the threads of
// that cgroup; without one it yields to every normal thread of the machine.
absl::Status MoveThisThreadToIdlePolicy();

// Asks the kernel to give the calling thread time slices of `micros` microseconds (100 to
// 100,000), or the kernel's default slice with 0; threads it starts later inherit the request.
// Linux's EEVDF scheduler (6.12 on) gives a thread with a shorter slice an earlier deadline, so
// one that wakes (a gRPC thread: a call has arrived) preempts a running thread with the default
// slice (a compute thread) at once instead of after that thread's slice. Unlike SCHED_IDLE, it
// changes nothing about the CPU share. Needs no privilege; older kernels accept and ignore it.
absl::Status RequestThisThreadSlice(int micros);

// The calling thread's time slice in microseconds as sched_getattr reports it (0: none).
int ThisThreadSliceMicros();

// Whether the calling thread runs under SCHED_IDLE.
bool ThisThreadHasIdlePolicy();

// The calling thread's nice value.
int ThisThreadNice();

}  // namespace equidiff::server

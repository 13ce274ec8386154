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

// The calling thread's nice value.
int ThisThreadNice();

}  // namespace equidiff::server

// A request's encoding (each target's scene context and noise frame), done exactly once by
// whoever gets there first: the scheduler's prefetch thread while the request waits in the
// queue, so the batch keeps stepping meanwhile, or else the compute thread that starts it.
// Either way the contexts are the same bits (encoding depends only on the request).
#pragma once

#include "absl/status/status.h"
#include "scheduling/clock.h"
#include "equidiff/engine.h"
#include "scheduling/work.h"

namespace equidiff::server {

// Encodes `work` unless it already is (blocking while another thread is encoding it) and
// returns the encoding's status. Sets work.contexts, noise_frames and context_ms.
absl::Status EnsureEncoded(const Engine& engine, const TimeSource& clock, Work& work);

}  // namespace equidiff::server

// The weights the server is serving now, swappable while calls run (ops/model_manager.h swaps
// them on a reload). A call takes one snapshot when it is prepared and keeps it to its end
// (Work::engine), so it runs on the weights it was admitted with; the old engine is freed when
// the last call and batch holding it let go.
#pragma once

#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "equidiff/engine.h"

namespace equidiff::server {

// One loaded weights file and how replies, GetModelInfo and the metrics name it.
struct ServedModel {
  std::shared_ptr<const Engine> engine;
  std::string model_version;   // "<variant>-<first 12 hex digits of the sha>"
  std::string weights_sha256;  // of the file's bytes as loaded
  std::string path;            // the file it was loaded from
};

// Thread-safe: Get from any thread (a mutex held for a pointer copy), Set from the manager.
class ModelSlot {
 public:
  std::shared_ptr<const ServedModel> Get() const {
    absl::MutexLock l(&mu_);
    return current_;
  }
  void Set(std::shared_ptr<const ServedModel> model) {
    absl::MutexLock l(&mu_);
    current_.swap(model);
  }  // `model` (the previous one, if nobody else holds it) is freed after the lock is released

 private:
  mutable absl::Mutex mu_;
  std::shared_ptr<const ServedModel> current_ ABSL_GUARDED_BY(mu_);
};

}  // namespace equidiff::server

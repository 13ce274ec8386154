// The weights the server serves, and reloading them without a restart (the admin RPC,
// ops/admin_service.h, and SIGHUP in main.cc). It owns the ModelSlot that the Predictor reads
// at each call (scheduling/model_slot.h).
//
// A reload is availability-preserving: the new file is read and validated completely while the
// old weights keep serving (for a while both are in memory: twice the weights), and only a file
// that passes every check replaces them, in one pointer swap. Calls admitted before the swap
// keep the engine they pinned (Work::engine) and finish on it; calls prepared after it use the
// new one; no batch mixes the two (scheduling/batch_runner.h). The old engine is freed when
// the last call and batch holding it are gone. A file that fails leaves the old weights
// serving, and the error names the file and the fault.
//
// States (state()):
//
//   Create() ok                 Reload()               validated: swap
//   ──────────► SERVING ──────────────────► LOADING ─────────────────────► SERVING (new weights)
//                  ▲                           │
//                  └───────────────────────────┘
//                  any check failed: the old weights, untouched
//
// Reloads are serialised: a second Reload waits for the first to end.
#pragma once

#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "equidiff/engine.h"
#include "ops/metrics.h"
#include "scheduling/model_slot.h"

namespace equidiff::server {

class ModelManager {
 public:
  enum class State { kServing, kLoading };

  // Loads and validates `path` (as Reload does); the server does not start on a bad file.
  static absl::StatusOr<std::unique_ptr<ModelManager>> Create(std::string path, EngineOptions options,
                                                              Metrics* metrics);

  // What the Predictor reads; GetModelInfo, replies and equidiff_model_info follow it.
  const ModelSlot* slot() const { return &slot_; }
  std::shared_ptr<const ServedModel> current() const { return slot_.Get(); }
  State state() const;
  const std::string& startup_path() const { return startup_path_; }

  struct Reloaded {
    std::shared_ptr<const ServedModel> now, previous;
  };
  // Loads `path` (empty: the file the server was started with), validates it and switches to
  // it. FAILED_PRECONDITION naming the file and the fault when it cannot be read, is not a
  // valid weights file for this server (format, config, shapes), holds a value that is not
  // finite, or its SHA-256 differs from `expected_sha256` (when given) or from the "sha256" of
  // a sidecar <stem>.json next to it (when there is one); INVALID_ARGUMENT for an
  // expected_sha256 that is not 64 hex digits. On any error the old weights keep serving.
  absl::StatusOr<Reloaded> Reload(const std::string& path, const std::string& expected_sha256 = {});

  // The checks and the load alone, switching nothing (Create and Reload use it).
  static absl::StatusOr<std::shared_ptr<const ServedModel>> LoadAndValidate(const std::string& path,
                                                                            const EngineOptions& options,
                                                                            const std::string& expected_sha256 = {});

 private:
  ModelManager(std::string path, EngineOptions options, Metrics* metrics)
      : startup_path_(std::move(path)), options_(options), metrics_(metrics) {}
  void SetState(State s);

  const std::string startup_path_;
  const EngineOptions options_;
  Metrics* metrics_;
  ModelSlot slot_;
  absl::Mutex reload_mu_;  // held for a whole Reload
  mutable absl::Mutex state_mu_;
  State state_ ABSL_GUARDED_BY(state_mu_) = State::kServing;
};

const char* StateName(ModelManager::State s);

}  // namespace equidiff::server

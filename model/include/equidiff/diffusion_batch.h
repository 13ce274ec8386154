// Iteration-level batching of the reverse diffusion: a fixed-capacity set of sample rows,
// each with its own scene, schedule, noise stream and iteration counter. Step() advances every
// row by one iteration of its own schedule with one batched denoiser call, so rows can join
// and leave between steps (what the server's scheduler needs) without changing any row's
// result. All buffers are allocated in the constructor.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "Eigen/Core"
#include "equidiff/denoiser.h"
#include "equidiff/schedule.h"
#include "equidiff/worker_pool.h"

namespace equidiff {

struct RowSpec {
  const SceneContext* ctx = nullptr;
  const Schedule* schedule = nullptr;
  uint64_t seed = 0;
  uint64_t sample_index = 0;
  // Optional rotation applied to every noise draw (z -> z R): lets the equivariance test feed
  // a rotated scene the rotated noise. nullptr for normal use.
  const Eigen::Matrix2f* noise_rotation = nullptr;
  uint64_t tag = 0;  // caller's id for the row, returned with the result
};

class DiffusionBatch {
 public:
  // `threads` > 1 splits each step's rows across that many threads (results are unchanged).
  // `bf16`: the denoiser's products in bf16 (Engine::bf16_weights(); nullptr: fp32).
  DiffusionBatch(const ModelParams& params, int max_rows, int threads = 1, const Bf16DenoiserWeights* bf16 = nullptr);

  int capacity() const { return static_cast<int>(slots_.size()); }
  int active() const { return static_cast<int>(active_.size()); }
  bool full() const { return free_.empty(); }

  // Starts a row at its schedule's first iteration (x = its iteration-0 noise). Returns the
  // slot, or -1 when the batch is full.
  int Add(const RowSpec& spec);
  // Drops a row (cancelled or expired) without finishing it.
  void Remove(int slot);
  // One iteration for every active row.
  void Step();
  // Slots whose schedule has finished; the caller reads them with Result() then Remove()s them.
  const std::vector<int>& finished() const { return finished_; }
  const RowSpec& spec(int slot) const { return slots_[slot].spec; }
  int iteration(int slot) const { return slots_[slot].iteration; }
  // Current normalised state x (future_len x 2, row-major) of a slot.
  const float* state(int slot) const { return x_.col(slot).data(); }
  // World positions of a slot's current state read as x_0 (future_len points, x then y).
  void Positions(int slot, double* out) const;
  // The same positions as a trajectory (resized to future_len points).
  void Trajectory(int slot, std::vector<Point>& out) const;
  // Hands every finished row to take(spec, trajectory) and removes it: the one place where
  // results leave a batch (the offline Engine::Run and the server's scheduler both use it).
  void HarvestFinished(const std::function<void(const RowSpec&, std::vector<Point>&&)>& take);

 private:
  struct Slot {
    RowSpec spec;
    int iteration = 0;
    bool used = false;
  };
  void DrawNoise(const Slot& s, int iteration, float* out);

  void Advance(int slot);
  static void RunPart(void* self, int part);

  const ModelParams& p_;
  std::vector<Denoiser> denoisers_;  // one per thread, each with its own workspace
  WorkerPool pool_;
  int step_rows_ = 0;                // rows gathered for the current step
  int step_parts_ = 1;               // threads the current step's rows are split across
  std::vector<Slot> slots_;
  std::vector<int> free_, active_, finished_;
  Matrix x_, eps_, z_;  // (2 T_f) x capacity
  std::vector<DenoiseRow> rows_;
  std::vector<int> row_slots_;  // the slot of each of the step's rows_
};

}  // namespace equidiff

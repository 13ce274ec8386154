// The frame the network computes in: origin at a target's position now, x along its heading
// (as noise_frame.h: its last 1 s, else its last 0.2 s; then its whole history; for a target
// that has not moved kStillMetres in 3 s, the direction its nearest moving neighbour travelled,
// else the direction to its nearest neighbour; the caller's x axis only for a lone target that
// never moved), y to its left. Scenes enter the encoder in this frame and samples
// leave the denoiser in it, then go back to the caller's frame in double. So the numbers the
// network sees do not depend on how the caller's map is rotated or where its origin is (UTM,
// state plane: 1e6 m), and neither do the samples, in any precision: bf16's rounding of
// rotated inputs used to move them by up to 0.19 m. docs/model.md#the-compute-frame.
#pragma once

#include <vector>

#include "equidiff/scene.h"

namespace equidiff {

struct SceneFrame {
  Point origin;            // world position of the frame's origin
  double cos = 1, sin = 0;  // the frame's x axis in the world

  // The frame of the scene's target (its history oldest first, ending now).
  static SceneFrame Of(const Scene& scene);
  Point ToLocal(Point world) const;
  Point ToWorld(Point local) const;
  std::vector<Point> ToLocal(const std::vector<Point>& world) const;
  Scene ToLocal(const Scene& world) const;
};

}  // namespace equidiff

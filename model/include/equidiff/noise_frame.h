// The frame a sample's noise is drawn in. Drawn in the world frame, the noise makes the answer
// depend on how the caller's map is rotated (the model is rotation-equivariant, its noise was
// not); drawn in a frame fixed to the target, the same traffic in any rotated or translated
// world frame gives the same samples, to float rounding.
#pragma once

#include <vector>

#include "Eigen/Core"
#include "equidiff/scene.h"
#include "equidiff/track_heading.h"

namespace equidiff {

enum class NoiseFrame {
  kTargetHeading,  // x along the target's heading, y to its left (the default)
  kWorld,          // the caller's axes (the PyTorch twin's convention; used by the parity test)
};

// The rotation R (noise row vector z -> z R) from the target frame to the world: its rows are
// the heading and its left normal. The heading is RecentHeading (track_heading.h): the target's
// displacement over the last 1 s, else its last displacement (0.2 s); for a target standing
// still over both, R is the identity (the world frame).
Eigen::Matrix2f TargetNoiseFrame(const std::vector<Point>& history);

}  // namespace equidiff

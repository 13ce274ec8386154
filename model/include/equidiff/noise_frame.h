// The frame a sample's noise is drawn in. Drawn in the world frame, the noise makes the answer
// depend on how the caller's map is rotated (the model is rotation-equivariant, its noise was
// not); drawn in a frame fixed to the target, the same traffic in any rotated or translated
// world frame gives the same samples, to float rounding.
#pragma once

#include <vector>

#include "Eigen/Core"
#include "equidiff/scene.h"

namespace equidiff {

enum class NoiseFrame {
  kTargetHeading,  // x along the target's heading, y to its left (the default)
  kWorld,          // the caller's axes (the PyTorch twin's convention; used by the parity test)
};

// Below this displacement a target counts as standing still for the heading.
inline constexpr double kStillMetres = 0.05;

// The rotation R (noise row vector z -> z R) from the target frame to the world: its rows are
// the heading and its left normal. The heading is the target's displacement over the last
// 1 s (5 points at 5 Hz); when that is under kStillMetres, its last displacement (0.2 s); when
// that is too, the target stands still and R is the identity (the world frame).
Eigen::Matrix2f TargetNoiseFrame(const std::vector<Point>& history);

}  // namespace equidiff

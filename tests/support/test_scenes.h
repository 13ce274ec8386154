// Shared helpers for the model tests: the parity fixture, random scenes and rotations.
#pragma once

#include <memory>
#include <random>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "equidiff/engine.h"
#include "nlohmann/json.hpp"

namespace equidiff::testing {

// Directory of the parity fixture: $EQUIDIFF_FIXTURE_DIR if set, else the committed one.
std::string FixtureDir();
nlohmann::json LoadFixture();
// options.world_frame: the PyTorch twin's frame, for the parity tests.
std::unique_ptr<Engine> LoadFixtureEngine(const EngineOptions& options = {});
std::vector<Scene> FixtureScenes(const nlohmann::json& fixture);

// A plausible highway scene around `origin` with `neighbours` tracks of random lengths.
Scene RandomScene(std::mt19937& gen, int neighbours, Point origin = {0, 0});

// R acting on row vectors (v -> v R), as in the twin: R = [[cos, sin], [-sin, cos]].
Eigen::Matrix2f Rotation(double angle);
Point Rotate(Point p, double angle);
Scene RotateScene(const Scene& s, double angle);

double RelativeError(const std::vector<double>& got, const std::vector<double>& want);

}  // namespace equidiff::testing

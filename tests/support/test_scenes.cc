#include "support/test_scenes.h"

#include <cmath>
#include <cstdlib>
#include <fstream>

#include "gtest/gtest.h"

namespace equidiff::testing {

std::string FixtureDir() {
  const char* env = std::getenv("EQUIDIFF_FIXTURE_DIR");
  return env && *env ? env : EQUIDIFF_FIXTURE_DIR;
}

nlohmann::json LoadFixture() {
  std::ifstream in(FixtureDir() + "/parity_fixture.json");
  EXPECT_TRUE(in.good()) << "cannot open " << FixtureDir() << "/parity_fixture.json";
  return nlohmann::json::parse(in);
}

std::unique_ptr<Engine> LoadFixtureEngine(const EngineOptions& options) {
  auto engine = Engine::Load(FixtureDir() + "/parity_weights.safetensors", options);
  EXPECT_TRUE(engine.ok()) << engine.status();
  return engine.ok() ? std::move(*engine) : nullptr;
}

static std::vector<Point> Points(const nlohmann::json& j) {
  std::vector<Point> out;
  for (const auto& p : j) out.push_back({p[0].get<double>(), p[1].get<double>()});
  return out;
}

std::vector<Scene> FixtureScenes(const nlohmann::json& fixture) {
  std::vector<Scene> scenes;
  for (const auto& s : fixture["scenes"]) {
    Scene scene;
    scene.target = Points(s["target"]);
    for (const auto& n : s["neighbours"]) scene.neighbours.push_back(Points(n));
    scenes.push_back(std::move(scene));
  }
  return scenes;
}

static std::vector<Point> Track(std::mt19937& gen, Point end, double vx, double vy, int n) {
  std::normal_distribution<double> wob(0.0, 0.05);
  std::vector<Point> t(n);
  t[n - 1] = end;
  for (int i = n - 2; i >= 0; --i) t[i] = {t[i + 1].x - vx * 0.2 + wob(gen), t[i + 1].y - vy * 0.2 + wob(gen)};
  return t;
}

Scene RandomScene(std::mt19937& gen, int neighbours, Point origin) {
  std::uniform_real_distribution<double> u(-1, 1);
  std::uniform_int_distribution<int> len(2, 15);
  const double vx = 1.5 * u(gen), vy = 12 + 6 * u(gen);
  Scene s;
  s.target = Track(gen, origin, vx, vy, 15);
  for (int j = 0; j < neighbours; ++j)
    s.neighbours.push_back(Track(gen, {origin.x + 10 * u(gen), origin.y + 40 * u(gen)}, vx + u(gen),
                                 vy + 3 * u(gen), j % 3 == 0 ? 15 : len(gen)));
  return s;
}

Eigen::Matrix2f Rotation(double a) {
  Eigen::Matrix2f r;
  r << std::cos(a), std::sin(a), -std::sin(a), std::cos(a);
  return r;
}

Point Rotate(Point p, double a) {
  return {p.x * std::cos(a) - p.y * std::sin(a), p.x * std::sin(a) + p.y * std::cos(a)};
}

Scene RotateScene(const Scene& s, double a) {
  Scene r;
  for (Point p : s.target) r.target.push_back(Rotate(p, a));
  for (const auto& n : s.neighbours) {
    r.neighbours.emplace_back();
    for (Point p : n) r.neighbours.back().push_back(Rotate(p, a));
  }
  return r;
}

double RelativeError(const std::vector<double>& got, const std::vector<double>& want) {
  double num = 0, den = 0;
  for (size_t i = 0; i < want.size(); ++i) {
    num += (got[i] - want[i]) * (got[i] - want[i]);
    den += want[i] * want[i];
  }
  return std::sqrt(num / std::max(den, 1e-30));
}

}  // namespace equidiff::testing

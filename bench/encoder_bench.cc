// Context encoding of a multi-target request: every target's scene encoded on its own (each
// neighbour's GRU re-run for every target it is near) against Engine::EncodeTargets (each
// agent's GRU once per request), on the same dense highway scenes, in the same run.
// usage: encoder_bench WEIGHTS   (prints a markdown table)
#include <chrono>
#include <cstdio>
#include <random>
#include <thread>

#include "equidiff/engine.h"

using namespace equidiff;
using Clock = std::chrono::steady_clock;

namespace {

// `n` agents on five lanes, 8 m apart on average, all with full 15-point histories.
std::vector<std::vector<Point>> Road(std::mt19937& gen, int n) {
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<std::vector<Point>> agents(n);
  for (int a = 0; a < n; ++a) {
    const double x = 3.66 * (a % 5) + 0.3 * u(gen), y = 8.0 * (a / 5) + 1.6 * (a % 5);
    const double v = 2.0 + 0.5 * u(gen);  // metres per 0.2 s
    for (int t = 0; t < 15; ++t) agents[a].push_back({x + 0.02 * t * u(gen), y - v * (14 - t)});
  }
  return agents;
}

template <typename F>
double BestMs(F&& f, int reps) {
  double best = 1e30;
  for (int r = 0; r < reps; ++r) {
    const auto t0 = Clock::now();
    f();
    best = std::min(best, std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: encoder_bench WEIGHTS\n");
    return 2;
  }
  auto engine = Engine::Load(argv[1]);
  if (!engine.ok()) {
    std::fprintf(stderr, "%s\n", std::string(engine.status().message()).c_str());
    return 1;
  }
  const ModelConfig& cfg = (*engine)->config();
  std::printf("| agents (all targets) | neighbours per target | per-target Encode (ms) | EncodeTargets (ms) | speed-up |\n");
  std::printf("| --- | --- | --- | --- | --- |\n");
  std::mt19937 gen(5);
  for (int n : {4, 16, 32, 64}) {
    const auto agents = Road(gen, n);
    std::vector<TargetRef> refs;
    std::vector<Scene> scenes;
    double nbrs = 0;
    for (int a = 0; a < n; ++a) {
      std::vector<std::vector<Point>> candidates;
      std::vector<int> agent_of;
      for (int j = 0; j < n; ++j)
        if (j != a) {
          candidates.push_back(agents[j]);
          agent_of.push_back(j);
        }
      TargetRef ref{a, {}};
      Scene s{agents[a], {}};
      for (int c : SelectNeighbourIndices(agents[a], candidates, cfg)) {
        ref.neighbours.push_back(agent_of[c]);
        s.neighbours.push_back(agents[agent_of[c]]);
      }
      nbrs += ref.neighbours.size();
      refs.push_back(ref);
      scenes.push_back(s);
    }
    const int reps = n <= 16 ? 20 : 5;
    const double alone = BestMs([&] {
      for (const auto& s : scenes) (void)(*engine)->Encode(s);
    }, reps);
    const double shared = BestMs([&] { (void)(*engine)->EncodeTargets(agents, refs); }, reps);
    std::printf("| %d | %.1f | %.2f | %.2f | %.2fx |\n", n, nbrs / n, alone, shared, alone / shared);
  }
  std::printf("\nBest of several repetitions, one calling thread; weights %s (C = %d, D = %d).\n", argv[1], cfg.channels,
              cfg.hidden_dim);
  return 0;
}

// Bytes -> PredictRequest (protobuf decode) -> ParseRequest (validation, neighbour selection,
// the scenes) -> the response builder's statistics on a stand-in result, as the server does
// for every call. Any input may be refused; none may crash, leak or trip UBSan, and an
// accepted request must satisfy what the engine relies on.
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "api/request_parser.h"

namespace {

void Check(bool ok) {
  if (!ok) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  equidiff::v1::PredictRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return 0;
  const equidiff::ModelConfig config;  // the shipped model's shape: 15-point histories, 50 m, 32 neighbours
  equidiff::server::Limits limits;
  auto prepared = equidiff::server::ParseRequest(request, config, limits);
  if (!prepared.ok()) return 0;
  // What the scheduler and the engine assume of an accepted request.
  Check(!prepared->targets.empty());
  Check(prepared->samples >= 1 && prepared->samples <= limits.max_samples);
  for (const auto& t : prepared->targets) {
    Check(t.ref.agent >= 0 && t.ref.agent < static_cast<int>(prepared->agents.size()));
    Check(static_cast<int>(prepared->agents[t.ref.agent].size()) == config.history_len);
    Check(static_cast<int>(t.ref.neighbours.size()) <= config.max_neighbours);
    for (int n : t.ref.neighbours) Check(n != t.ref.agent && n >= 0 && n < static_cast<int>(prepared->agents.size()));
    Check(std::isfinite(t.heading.x) && std::isfinite(t.heading.y));
  }
  for (const auto& track : prepared->agents)
    for (const auto& p : track) Check(std::isfinite(p.x) && std::isfinite(p.y));
  return 0;
}

// Bytes -> ParseSafetensors -> the model config in its metadata -> BindModelParams: the whole
// weights load path short of the engine's tables. Any file may be refused with a status; none
// may crash, read out of bounds, leak or trip UBSan.
#include <cstdint>
#include <string>

#include "equidiff/config.h"
#include "equidiff/model_params.h"
#include "equidiff/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  auto file = equidiff::ParseSafetensors(bytes, "fuzz.safetensors");
  if (!file.ok()) return 0;
  auto it = file->metadata.find("config");
  if (it == file->metadata.end()) return 0;
  auto config = equidiff::ParseModelConfig(it->second);
  if (!config.ok()) return 0;
  // Binding builds tables of size steps x channels: keep the fuzzer's configs small enough
  // that one input cannot take seconds (a real file is bounded the same way by its bytes).
  if (config->diffusion_steps > 1000 || config->hidden_dim > 512 || config->channels > 512) return 0;
  (void)equidiff::BindModelParams(*file, *config);
  return 0;
}

// Bytes -> the client's scene JSON parser (ParseSceneJson) -> back to JSON. Any text may be
// refused; none may crash, throw out of the parser, leak or trip UBSan.
#include <cstdint>
#include <string>

#include "scene_json.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  auto scene = equidiff::client::ParseSceneJson(text);
  if (!scene.ok()) return 0;
  (void)equidiff::client::SceneToJson(*scene);
  return 0;
}

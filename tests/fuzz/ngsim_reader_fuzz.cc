// Bytes as an NGSIM file (raw text or CSV layout) -> NgsimReader, row by row, strict and
// with skip_malformed. The reader takes a path, so the bytes go to an in-memory file.
#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <string>

#include "equidiff/data/ngsim_reader.h"

namespace {

void ReadAll(const std::string& path, bool skip_malformed) {
  equidiff::data::ReaderOptions options;
  options.skip_malformed = skip_malformed;
  auto reader = equidiff::data::NgsimReader::Open(path, options);
  if (!reader.ok()) return;
  equidiff::data::NgsimRow row;
  for (;;) {
    auto more = reader->Next(&row);
    if (!more.ok() || !*more) return;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const int fd = memfd_create("ngsim-fuzz", 0);
  if (fd < 0 || ftruncate(fd, 0) != 0 || pwrite(fd, data, size, 0) != static_cast<ssize_t>(size)) return 0;
  const std::string path = "/proc/self/fd/" + std::to_string(fd);
  ReadAll(path, false);
  ReadAll(path, true);
  return 0;
}

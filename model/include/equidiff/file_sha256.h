// SHA-256 of a file as lowercase hex (OpenSSL), for weights checksums and dataset manifests.
#pragma once

#include <string>

#include "absl/status/statusor.h"

namespace equidiff {

absl::StatusOr<std::string> FileSha256(const std::string& path);

}  // namespace equidiff

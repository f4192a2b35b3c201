// The SHA-256 that names a scan's content whatever its file names, so that a copy under another name is found.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace unveil::session {

// One file: its own SHA-256 (what `sha256sum` prints). Several (a folder of slices): the SHA-256 of their digests,
// sorted, one per line, so that neither the files' names nor their order count. Lowercase hex; throws
// std::runtime_error when a file cannot be read.
std::string scanContentSha256(const std::vector<std::filesystem::path>& files);

}  // namespace unveil::session

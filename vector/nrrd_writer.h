// Writes a volume as a single-file NRRD (raw or gzip), with the grid origin and free-form key/value metadata.
#pragma once

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "render/volume/volume.h"

namespace unveil::vector {

struct NrrdWriteOptions {
  bool gzip = false;
  double originMm[3] = {0, 0, 0};  // world position of the first voxel's corner
  std::vector<std::pair<std::string, std::string>> keyValues;  // written as "key:=value"
};

// Throws std::runtime_error naming the file when it cannot be written.
void writeNrrd(const std::filesystem::path& path, const Volume& volume, const NrrdWriteOptions& options = {});

}  // namespace unveil::vector

// Resolving a --volume argument: "demo", "demo:SIZE", or a file or folder path.
#pragma once

#include <string>

#include "render/io/volume_loader.h"
#include "render/volume/volume.h"

namespace unveil {

constexpr int kDefaultDemoBagSize = 256;

// Throws VolumeError with a clear message.
Volume openVolumeSource(const std::string& source, const LoadOptions& options = {});

}  // namespace unveil

// --volume resolution shared by every subcommand.
#include "app/volume_source.h"

#include <charconv>

#include "render/demo/demo_bag.h"

namespace unveil {

Volume openVolumeSource(const std::string& source, const LoadOptions& options) {
  if (source == "demo") return makeDemoBag(kDefaultDemoBagSize);
  if (source.rfind("demo:", 0) == 0) {
    const std::string sizeText = source.substr(5);
    int size = 0;
    const auto [end, ec] = std::from_chars(sizeText.data(), sizeText.data() + sizeText.size(), size);
    if (ec != std::errc() || end != sizeText.data() + sizeText.size()) {
      throw VolumeError("--volume demo:SIZE needs an integer size, got '" + sizeText + "'");
    }
    return makeDemoBag(size);
  }
  return loadVolume(source, options);
}

}  // namespace unveil

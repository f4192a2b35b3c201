// Run-time loading of nvJPEG with dlopen: present on GPU machines with the CUDA toolkit, absent on build machines.
#include <dlfcn.h>

#include <cstdlib>
#include <mutex>
#include <string>

#include "render/cuda/nvjpeg_api.h"

namespace unveil::nvjpeg {

namespace {
struct Loaded {
  Api api{};
  bool ok = false;
  std::string why;
};

template <typename Fn>
bool resolve(void* lib, const char* name, Fn& fn, std::string& why) {
  fn = reinterpret_cast<Fn>(dlsym(lib, name));
  if (!fn) why = std::string("nvJPEG lacks ") + name;
  return fn != nullptr;
}

Loaded load() {
  Loaded l;
  const char* override = std::getenv("UNVEIL_NVJPEG_LIBRARY");
  if (override && std::string(override) == "none") {
    l.why = "nvJPEG disabled by UNVEIL_NVJPEG_LIBRARY=none";
    return l;
  }
  void* lib = nullptr;
  if (override) {
    lib = dlopen(override, RTLD_NOW | RTLD_LOCAL);
  } else {
    // The loader's search path first, then the toolkit's usual home, which is not always on it.
    for (const char* name : {"libnvjpeg.so.13", "libnvjpeg.so.12", "libnvjpeg.so", "/usr/local/cuda/lib64/libnvjpeg.so.13",
                             "/usr/local/cuda/lib64/libnvjpeg.so.12"}) {
      if ((lib = dlopen(name, RTLD_NOW | RTLD_LOCAL)) != nullptr) break;
    }
  }
  if (!lib) {
    const char* err = dlerror();
    l.why = std::string("nvJPEG not found: ") + (err ? err : "dlopen failed");
    return l;
  }
  Api& a = l.api;
  l.ok = resolve(lib, "nvjpegCreateSimple", a.createSimple, l.why) && resolve(lib, "nvjpegDestroy", a.destroy, l.why) &&
         resolve(lib, "nvjpegEncoderStateCreate", a.encoderStateCreate, l.why) &&
         resolve(lib, "nvjpegEncoderStateDestroy", a.encoderStateDestroy, l.why) &&
         resolve(lib, "nvjpegEncoderParamsCreate", a.encoderParamsCreate, l.why) &&
         resolve(lib, "nvjpegEncoderParamsDestroy", a.encoderParamsDestroy, l.why) &&
         resolve(lib, "nvjpegEncoderParamsSetQuality", a.encoderParamsSetQuality, l.why) &&
         resolve(lib, "nvjpegEncoderParamsSetSamplingFactors", a.encoderParamsSetSamplingFactors, l.why) &&
         resolve(lib, "nvjpegEncodeImage", a.encodeImage, l.why) &&
         resolve(lib, "nvjpegEncodeRetrieveBitstream", a.encodeRetrieveBitstream, l.why);
  return l;
}
}  // namespace

const Api* loadApi(const char** why) {
  static const Loaded loaded = load();
  if (why) *why = loaded.ok ? "" : loaded.why.c_str();
  return loaded.ok ? &loaded.api : nullptr;
}

}  // namespace unveil::nvjpeg

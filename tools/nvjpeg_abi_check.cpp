// Built on the GPU machine against the real nvjpeg.h: every value and layout that render/cuda/nvjpeg_api.h
// declares by hand must match, or this file does not compile.
//   g++ -std=c++20 -I/usr/local/cuda/include -I. tools/nvjpeg_abi_check.cpp -o /tmp/nvjpeg_abi_check
#include <nvjpeg.h>

#include <cstddef>
#include <cstdio>
#include <type_traits>

#include "render/cuda/nvjpeg_api.h"

namespace n = unveil::nvjpeg;

static_assert(NVJPEG_STATUS_SUCCESS == n::kStatusSuccess);
static_assert(NVJPEG_CSS_444 == n::kCss444);
static_assert(NVJPEG_CSS_422 == n::kCss422);
static_assert(NVJPEG_CSS_420 == n::kCss420);
static_assert(NVJPEG_INPUT_RGBI == n::kInputRgbi);
static_assert(NVJPEG_MAX_COMPONENT == n::kMaxComponent);
static_assert(sizeof(nvjpegStatus_t) == sizeof(n::Status));
static_assert(sizeof(nvjpegChromaSubsampling_t) == sizeof(n::ChromaSubsampling));
static_assert(sizeof(nvjpegInputFormat_t) == sizeof(n::InputFormat));
static_assert(sizeof(nvjpegImage_t) == sizeof(n::Image));
static_assert(offsetof(nvjpegImage_t, channel) == offsetof(n::Image, channel));
static_assert(offsetof(nvjpegImage_t, pitch) == offsetof(n::Image, pitch));
static_assert(std::is_same_v<decltype(nvjpegImage_t::pitch[0]), decltype(n::Image::pitch[0])>);
static_assert(sizeof(nvjpegHandle_t) == sizeof(n::Handle));
static_assert(sizeof(cudaStream_t) == sizeof(n::Stream));

// The entry points' signatures as the loader calls them (the opaque handle types stand for the real ones).
using RealEncode = nvjpegStatus_t (*)(nvjpegHandle_t, nvjpegEncoderState_t, const nvjpegEncoderParams_t,
                                      const nvjpegImage_t*, nvjpegInputFormat_t, int, int, cudaStream_t);
static_assert(std::is_same_v<RealEncode, decltype(&nvjpegEncodeImage)>);
using RealRetrieve = nvjpegStatus_t (*)(nvjpegHandle_t, nvjpegEncoderState_t, unsigned char*, size_t*, cudaStream_t);
static_assert(std::is_same_v<RealRetrieve, decltype(&nvjpegEncodeRetrieveBitstream)>);
using RealQuality = nvjpegStatus_t (*)(nvjpegEncoderParams_t, const int, cudaStream_t);
static_assert(std::is_same_v<RealQuality, decltype(&nvjpegEncoderParamsSetQuality)>);
using RealSampling = nvjpegStatus_t (*)(nvjpegEncoderParams_t, const nvjpegChromaSubsampling_t, cudaStream_t);
static_assert(std::is_same_v<RealSampling, decltype(&nvjpegEncoderParamsSetSamplingFactors)>);
using RealStateCreate = nvjpegStatus_t (*)(nvjpegHandle_t, nvjpegEncoderState_t*, cudaStream_t);
static_assert(std::is_same_v<RealStateCreate, decltype(&nvjpegEncoderStateCreate)>);
using RealParamsCreate = nvjpegStatus_t (*)(nvjpegHandle_t, nvjpegEncoderParams_t*, cudaStream_t);
static_assert(std::is_same_v<RealParamsCreate, decltype(&nvjpegEncoderParamsCreate)>);
static_assert(std::is_same_v<nvjpegStatus_t (*)(nvjpegHandle_t*), decltype(&nvjpegCreateSimple)>);

int main() {
  std::puts("nvjpeg_abi_check: every declared value and layout matches nvjpeg.h");
  return 0;
}

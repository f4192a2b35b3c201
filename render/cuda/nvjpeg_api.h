// The part of NVIDIA's nvJPEG C API that the GPU encoder uses, declared from its public documentation so that
// nothing here needs nvjpeg.h at build time; tools/nvjpeg_abi_check.cpp verifies every value and layout
// against the real header on the GPU machine.
#pragma once

#include <cstddef>

namespace unveil::nvjpeg {

struct HandleOpaque;
struct EncoderStateOpaque;
struct EncoderParamsOpaque;
struct StreamOpaque;  // CUstream_st
using Handle = HandleOpaque*;               // nvjpegHandle_t
using EncoderState = EncoderStateOpaque*;   // nvjpegEncoderState_t
using EncoderParams = EncoderParamsOpaque*; // nvjpegEncoderParams_t
using Stream = StreamOpaque*;               // cudaStream_t

using Status = int;  // nvjpegStatus_t
constexpr Status kStatusSuccess = 0;                      // NVJPEG_STATUS_SUCCESS

using ChromaSubsampling = int;  // nvjpegChromaSubsampling_t
constexpr ChromaSubsampling kCss444 = 0;  // NVJPEG_CSS_444
constexpr ChromaSubsampling kCss422 = 1;  // NVJPEG_CSS_422
constexpr ChromaSubsampling kCss420 = 2;  // NVJPEG_CSS_420

using InputFormat = int;  // nvjpegInputFormat_t
constexpr InputFormat kInputRgbi = 5;  // NVJPEG_INPUT_RGBI: interleaved R, G, B bytes in channel[0]

constexpr int kMaxComponent = 4;  // NVJPEG_MAX_COMPONENT
struct Image {                    // nvjpegImage_t
  unsigned char* channel[kMaxComponent];
  std::size_t pitch[kMaxComponent];
};

// Entry points, in the order they are resolved by the loader.
struct Api {
  Status (*createSimple)(Handle*);
  Status (*destroy)(Handle);
  Status (*encoderStateCreate)(Handle, EncoderState*, Stream);
  Status (*encoderStateDestroy)(EncoderState);
  Status (*encoderParamsCreate)(Handle, EncoderParams*, Stream);
  Status (*encoderParamsDestroy)(EncoderParams);
  Status (*encoderParamsSetQuality)(EncoderParams, int, Stream);
  Status (*encoderParamsSetSamplingFactors)(EncoderParams, ChromaSubsampling, Stream);
  Status (*encodeImage)(Handle, EncoderState, EncoderParams, const Image*, InputFormat, int, int, Stream);
  Status (*encodeRetrieveBitstream)(Handle, EncoderState, unsigned char*, std::size_t*, Stream);
};

// Loads libnvjpeg once (UNVEIL_NVJPEG_LIBRARY overrides the name; "none" forces it absent). Returns null when
// unavailable and sets `why` to the reason.
const Api* loadApi(const char** why);

}  // namespace unveil::nvjpeg

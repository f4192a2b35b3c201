// JPEG through TurboJPEG: an encoder that keeps its handle and output buffer between frames, and a decoder.
#include <turbojpeg.h>

#include <cstdint>
#include <limits>
#include <string>

#include "render/image/image.h"

namespace unveil {

namespace {

// What handle_ points to: the compressor and a buffer large enough for the largest frame so far.
struct EncoderState {
  tjhandle compressor = nullptr;
  unsigned char* buffer = nullptr;
  unsigned long capacity = 0;
};

// libjpeg's own limit on each side.
constexpr int kMaxJpegSide = 65500;

int toTurboSubsampling(ChromaSubsampling subsampling) {
  switch (subsampling) {
    case ChromaSubsampling::k444: return TJSAMP_444;
    case ChromaSubsampling::k422: return TJSAMP_422;
    case ChromaSubsampling::k420: return TJSAMP_420;
  }
  return TJSAMP_420;
}

std::string turboError(tjhandle handle) {
  const char* message = tjGetErrorStr2(handle);
  return message ? message : "unknown TurboJPEG error";
}

class Decompressor {
 public:
  Decompressor() : handle_(tjInitDecompress()) {
    if (!handle_) throw ImageError("cannot create a JPEG decompressor: " + turboError(nullptr));
  }
  ~Decompressor() { tjDestroy(handle_); }
  Decompressor(const Decompressor&) = delete;
  Decompressor& operator=(const Decompressor&) = delete;
  tjhandle get() const { return handle_; }

 private:
  tjhandle handle_;
};

}  // namespace

JpegEncoder::JpegEncoder() {
  auto* state = new EncoderState;
  state->compressor = tjInitCompress();
  if (!state->compressor) {
    delete state;
    throw ImageError("cannot create a JPEG compressor: " + turboError(nullptr));
  }
  handle_ = state;
}

JpegEncoder::~JpegEncoder() {
  auto* state = static_cast<EncoderState*>(handle_);
  if (!state) return;
  if (state->buffer) tjFree(state->buffer);
  tjDestroy(state->compressor);
  delete state;
}

std::vector<std::uint8_t> JpegEncoder::encode(const std::uint8_t* rgba, int width, int height, int pitchBytes,
                                              const JpegSettings& settings) {
  if (!rgba) throw ImageError("JPEG encode: no pixels");
  if (width <= 0 || height <= 0 || width > kMaxJpegSide || height > kMaxJpegSide) {
    throw ImageError("JPEG encode: image size " + std::to_string(width) + "x" + std::to_string(height) +
                     " is outside 1.." + std::to_string(kMaxJpegSide));
  }
  if (static_cast<std::int64_t>(pitchBytes) < static_cast<std::int64_t>(width) * 4) {
    throw ImageError("JPEG encode: row pitch " + std::to_string(pitchBytes) + " is less than width * 4 = " +
                     std::to_string(static_cast<std::int64_t>(width) * 4));
  }
  if (settings.quality < 1 || settings.quality > 100) {
    throw ImageError("JPEG encode: quality " + std::to_string(settings.quality) + " is outside 1..100");
  }
  auto* state = static_cast<EncoderState*>(handle_);
  const int subsampling = toTurboSubsampling(settings.subsampling);
  const unsigned long needed = tjBufSize(width, height, subsampling);
  if (needed == static_cast<unsigned long>(-1)) throw ImageError("JPEG encode: " + turboError(nullptr));
  if (state->capacity < needed) {
    // Grown only, never shrunk: a stream of frames of one size allocates once.
    if (state->buffer) tjFree(state->buffer);
    state->capacity = 0;
    state->buffer = tjAlloc(static_cast<int>(needed));
    if (!state->buffer) throw ImageError("JPEG encode: cannot allocate " + std::to_string(needed) + " bytes");
    state->capacity = needed;
  }
  unsigned char* out = state->buffer;
  unsigned long size = state->capacity;
  const int result = tjCompress2(state->compressor, rgba, width, pitchBytes, height, TJPF_RGBA, &out, &size,
                                 subsampling, settings.quality, TJFLAG_NOREALLOC);
  if (result != 0 && (tjGetErrorCode(state->compressor) == TJERR_FATAL || size == 0)) {
    throw ImageError("JPEG encode failed: " + turboError(state->compressor));
  }
  return std::vector<std::uint8_t>(out, out + size);
}

ImageRgba8 decodeJpeg(std::span<const std::uint8_t> bytes, std::uint64_t maxPixels) {
  if (bytes.empty()) throw ImageError("JPEG decode: no data");
  if (bytes.size() > std::numeric_limits<unsigned long>::max()) throw ImageError("JPEG decode: data too large");
  Decompressor decompressor;
  int width = 0, height = 0, subsampling = 0, colorspace = 0;
  if (tjDecompressHeader3(decompressor.get(), bytes.data(), static_cast<unsigned long>(bytes.size()), &width,
                          &height, &subsampling, &colorspace) != 0) {
    throw ImageError("JPEG decode: corrupt header: " + turboError(decompressor.get()));
  }
  if (width <= 0 || height <= 0) throw ImageError("JPEG decode: empty image");
  const std::uint64_t pixels = static_cast<std::uint64_t>(width) * static_cast<std::uint64_t>(height);
  if (pixels > maxPixels) {
    throw ImageError("JPEG decode: " + std::to_string(width) + "x" + std::to_string(height) +
                     " exceeds the limit of " + std::to_string(maxPixels) + " pixels");
  }
  ImageRgba8 image(width, height);
  // Warnings (corrupt entropy data, premature end) stop decoding: a damaged upload is an error, not a gray image.
  if (tjDecompress2(decompressor.get(), bytes.data(), static_cast<unsigned long>(bytes.size()), image.pixels.data(),
                    width, 0, height, TJPF_RGBA, TJFLAG_STOPONWARNING) != 0) {
    throw ImageError("JPEG decode: corrupt data: " + turboError(decompressor.get()));
  }
  return image;
}

}  // namespace unveil

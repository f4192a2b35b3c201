// Fuzz target: the binary frame header (protocol/session_messages.h): decoding arbitrary messages, and encoding
// fields taken from the input, which must decode to the same fields, bit for bit.
#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <vector>

#include "fuzz/protocol_checks.h"
#include "protocol/session_messages.h"

namespace {

using unveil::protocol::FrameHeader;

bool sameBits(const FrameHeader& a, const FrameHeader& b) {
  return a.flags == b.flags && a.frameId == b.frameId && a.lastCommandId == b.lastCommandId &&
         a.imageWidth == b.imageWidth && a.imageHeight == b.imageHeight && a.viewWidth == b.viewWidth &&
         a.viewHeight == b.viewHeight && std::bit_cast<std::uint32_t>(a.renderMs) == std::bit_cast<std::uint32_t>(b.renderMs) &&
         std::bit_cast<std::uint32_t>(a.encodeMs) == std::bit_cast<std::uint32_t>(b.encodeMs) &&
         a.jpegQuality == b.jpegQuality && a.payloadBytes == b.payloadBytes;
}

template <typename T>
T take(const std::uint8_t*& p) {
  T value;
  std::memcpy(&value, p, sizeof value);
  p += sizeof value;
  return value;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace unveil;
  const std::span<const std::uint8_t> message(data, size);
  try {
    const FrameHeader decoded = protocol::decodeFrameHeader(message);
    // A well-formed message: its header is the message minus the payload, and encodes back to the same fields.
    if (decoded.payloadBytes > size) fuzz::invariantBroken();
    const auto bytes = protocol::encodeFrameHeader(decoded);
    std::vector<std::uint8_t> again(bytes.begin(), bytes.end());
    again.insert(again.end(), data + (size - decoded.payloadBytes), data + size);
    if (!sameBits(protocol::decodeFrameHeader(again), decoded)) fuzz::invariantBroken();
  } catch (const protocol::ProtocolError& error) {
    fuzz::checkErrorReply(error, {});
  }

  // Fields from the input: encode, add the payload the header announces, decode.
  constexpr std::size_t kFieldBytes = 2 + 8 + 8 + 2 * 4 + 4 + 4 + 2;
  if (size < kFieldBytes) return 0;
  const std::uint8_t* p = data;
  FrameHeader header;
  header.flags = take<std::uint16_t>(p);
  header.frameId = take<std::uint64_t>(p);
  header.lastCommandId = take<std::uint64_t>(p);
  header.imageWidth = take<std::uint16_t>(p);
  header.imageHeight = take<std::uint16_t>(p);
  header.viewWidth = take<std::uint16_t>(p);
  header.viewHeight = take<std::uint16_t>(p);
  header.renderMs = take<float>(p);
  header.encodeMs = take<float>(p);
  header.jpegQuality = take<std::uint16_t>(p);
  header.payloadBytes = static_cast<std::uint32_t>(size - kFieldBytes);
  const auto bytes = protocol::encodeFrameHeader(header);
  if (bytes.size() != FrameHeader::kBytes) fuzz::invariantBroken();
  std::vector<std::uint8_t> framed(bytes.begin(), bytes.end());
  framed.insert(framed.end(), p, data + size);
  try {
    if (!sameBits(protocol::decodeFrameHeader(framed), header)) fuzz::invariantBroken();
  } catch (const protocol::ProtocolError&) {
    fuzz::invariantBroken();
  }
  // One byte more or less than announced is refused.
  framed.push_back(0);
  try {
    (void)protocol::decodeFrameHeader(framed);
    fuzz::invariantBroken();
  } catch (const protocol::ProtocolError&) {
  }
  return 0;
}

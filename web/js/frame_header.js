// Reads the binary frame header of PROTOCOL.md section 5.5 (48 bytes, little-endian) in front of the JPEG.
export const FRAME_MAGIC = 0x31465655;
export const FRAME_HEADER_BYTES = 48;

export const FrameFlags = Object.freeze({
  interactive: 1 << 0,
  still: 1 << 1,
  lensAnimating: 1 << 2,
  lensOpen: 1 << 3,
});

// Returns the header's fields plus `jpeg`, a view of the JPEG bytes; throws on a malformed message.
export function parseFrameMessage(buffer) {
  if (!(buffer instanceof ArrayBuffer) || buffer.byteLength < FRAME_HEADER_BYTES) {
    throw new Error(`frame message too short (${buffer?.byteLength ?? 0} bytes)`);
  }
  const data = new DataView(buffer);
  const magic = data.getUint32(0, true);
  if (magic !== FRAME_MAGIC) throw new Error(`frame magic 0x${magic.toString(16)} is not UVF1`);
  const headerBytes = data.getUint16(4, true);
  if (headerBytes < FRAME_HEADER_BYTES || headerBytes > buffer.byteLength) {
    throw new Error(`frame header length ${headerBytes} is not valid`);
  }
  const flags = data.getUint16(6, true);
  const payloadBytes = data.getUint32(44, true);
  if (headerBytes + payloadBytes !== buffer.byteLength) {
    throw new Error(`frame payload ${payloadBytes} bytes does not match the message (${buffer.byteLength} bytes)`);
  }
  return {
    flags,
    interactive: (flags & FrameFlags.interactive) !== 0,
    still: (flags & FrameFlags.still) !== 0,
    lensAnimating: (flags & FrameFlags.lensAnimating) !== 0,
    lensOpen: (flags & FrameFlags.lensOpen) !== 0,
    frameId: Number(data.getBigUint64(8, true)),
    lastCommandId: Number(data.getBigUint64(16, true)),
    imageWidth: data.getUint16(24, true),
    imageHeight: data.getUint16(26, true),
    viewWidth: data.getUint16(28, true),
    viewHeight: data.getUint16(30, true),
    renderMs: data.getFloat32(32, true),
    encodeMs: data.getFloat32(36, true),
    jpegQuality: data.getUint16(40, true),
    payloadBytes,
    jpeg: new Uint8Array(buffer, headerBytes, payloadBytes),
  };
}

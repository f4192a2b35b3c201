// VTK XML ImageData loader: the real vtk-js files, every encoding built here, and malformed files.
#include <gtest/gtest.h>
#include <zlib.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "render/io/volume_loader.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

using test::expectVolumeError;
using test::ScratchDir;
using test::sharedData;
using test::writeBytes;

std::uint64_t readLe(const std::vector<std::uint8_t>& bytes, std::size_t at, std::size_t width) {
  std::uint64_t v = 0;
  for (std::size_t b = 0; b < width; ++b) v |= static_cast<std::uint64_t>(bytes.at(at + b)) << (8 * b);
  return v;
}

// The first zlib block of a file's appended data, inflated here with zlib alone.
std::vector<std::uint8_t> firstAppendedBlock(const std::filesystem::path& path) {
  const auto bytes = test::readBytes(path);
  const std::string text(bytes.begin(), bytes.end());
  const std::size_t tag = text.find("<AppendedData");
  EXPECT_NE(tag, std::string::npos);
  const std::size_t start = text.find('_', tag) + 1;
  const std::uint64_t blocks = readLe(bytes, start, 8);
  const std::uint64_t blockSize = readLe(bytes, start + 8, 8);
  const std::uint64_t firstCompressed = readLe(bytes, start + 24, 8);
  const std::size_t dataStart = start + static_cast<std::size_t>(24 + 8 * blocks);
  std::vector<std::uint8_t> out(static_cast<std::size_t>(blockSize));
  uLongf outSize = static_cast<uLongf>(out.size());
  EXPECT_EQ(uncompress(out.data(), &outSize, bytes.data() + dataStart, static_cast<uLong>(firstCompressed)), Z_OK);
  EXPECT_EQ(outSize, blockSize);
  return out;
}

void expectMatchesFirstBlock(const Volume& volume, const std::vector<std::uint8_t>& block) {
  const int nx = volume.dims().x, ny = volume.dims().y;
  for (std::size_t i = 0; i < block.size(); i += 97) {
    const int x = static_cast<int>(i % static_cast<std::size_t>(nx));
    const int y = static_cast<int>((i / static_cast<std::size_t>(nx)) % static_cast<std::size_t>(ny));
    const int z = static_cast<int>(i / static_cast<std::size_t>(nx * ny));
    ASSERT_EQ(volume.rawAt(x, y, z), static_cast<float>(block[i])) << "voxel " << i;
  }
}

TEST(VtiLoader, ReadsEngineZlibAppended) {
  const auto path = sharedData("ct/vtk-js-datasets/engine.vti");
  const Volume volume = loadVolume(path);
  EXPECT_EQ(volume.type(), VoxelType::kUint8);
  EXPECT_EQ(volume.dims().x, 256);
  EXPECT_EQ(volume.dims().y, 256);
  EXPECT_EQ(volume.dims().z, 128);
  EXPECT_FLOAT_EQ(volume.spacingMm().x, 1.f);
  EXPECT_FLOAT_EQ(volume.spacingMm().z, 1.f);
  EXPECT_EQ(volume.provenance.format, "vti");
  EXPECT_EQ(volume.provenance.originalType, "uint8");
  EXPECT_EQ(volume.provenance.source, path.string());
  EXPECT_GE(volume.valueMin(), 0.f);
  EXPECT_LE(volume.valueMax(), 255.f);
  EXPECT_GT(volume.valueMax(), 100.f);
  expectMatchesFirstBlock(volume, firstAppendedBlock(path));
}

TEST(VtiLoader, ReadsBonsaiAndAneurism) {
  for (const char* name : {"bonsai.vti", "aneurism.vti"}) {
    const auto path = sharedData(std::string("ct/vtk-js-datasets/") + name);
    const Volume volume = loadVti(path);
    EXPECT_EQ(volume.dims().x, 256) << name;
    EXPECT_EQ(volume.dims().y, 256) << name;
    EXPECT_EQ(volume.dims().z, 256) << name;
    EXPECT_GT(volume.valueMax(), volume.valueMin()) << name;
    expectMatchesFirstBlock(volume, firstAppendedBlock(path));
  }
}

TEST(VtiLoader, ReadsLidc2InlineBase64) {
  const Volume volume = loadVolume(sharedData("ct/vtk-js-datasets/LIDC2.vti"));
  EXPECT_EQ(volume.type(), VoxelType::kUint8);
  EXPECT_EQ(volume.dims().x, 256);
  EXPECT_EQ(volume.dims().y, 256);
  EXPECT_EQ(volume.dims().z, 133);
  EXPECT_FLOAT_EQ(volume.spacingMm().x, 1.40625f);
  EXPECT_FLOAT_EQ(volume.spacingMm().y, 1.40625f);
  EXPECT_FLOAT_EQ(volume.spacingMm().z, 2.5f);
  EXPECT_GT(volume.valueMax(), volume.valueMin());
}

TEST(VtiLoader, ReadsIsabelUncompressedFloat64) {
  const Volume volume = loadVolume(sharedData("flow/ttk-data/isabel_02.vti"));
  EXPECT_EQ(volume.type(), VoxelType::kFloat32);
  EXPECT_EQ(volume.dims().x, 125);
  EXPECT_EQ(volume.dims().y, 125);
  EXPECT_EQ(volume.dims().z, 25);
  EXPECT_NEAR(volume.spacingMm().x, 4.008f, 0.01f);
  EXPECT_EQ(volume.provenance.originalType, "float64");
  EXPECT_GE(volume.valueMin(), 0.f);
  EXPECT_NEAR(volume.valueMax(), 68.2f, 0.5f);
}

// --- files built here -------------------------------------------------------------------------------------

std::string base64(const std::vector<std::uint8_t>& data) {
  static const char* kAlphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (std::size_t i = 0; i < data.size(); i += 3) {
    const std::uint32_t b0 = data[i], b1 = i + 1 < data.size() ? data[i + 1] : 0u,
                        b2 = i + 2 < data.size() ? data[i + 2] : 0u;
    const std::uint32_t bits = (b0 << 16) | (b1 << 8) | b2;
    out += kAlphabet[(bits >> 18) & 63];
    out += kAlphabet[(bits >> 12) & 63];
    out += i + 1 < data.size() ? kAlphabet[(bits >> 6) & 63] : '=';
    out += i + 2 < data.size() ? kAlphabet[bits & 63] : '=';
  }
  return out;
}

void appendInt(std::vector<std::uint8_t>& out, std::uint64_t v, bool wide, bool bigEndian = false) {
  const std::size_t width = wide ? 8 : 4;
  for (std::size_t b = 0; b < width; ++b) {
    const std::size_t shift = bigEndian ? width - 1 - b : b;
    out.push_back(static_cast<std::uint8_t>(v >> (8 * shift)));
  }
}

std::vector<std::uint8_t> zlibCompress(const std::uint8_t* data, std::size_t size) {
  uLongf bound = compressBound(static_cast<uLong>(size));
  std::vector<std::uint8_t> out(bound);
  EXPECT_EQ(compress2(out.data(), &bound, data, static_cast<uLong>(size), 9), Z_OK);
  out.resize(bound);
  return out;
}

// VTK's compressed layout: [blocks, block size, last block size, compressed sizes...] then the zlib streams.
std::vector<std::uint8_t> zlibBlocks(const std::vector<std::uint8_t>& data, std::size_t blockSize, bool wide) {
  std::vector<std::vector<std::uint8_t>> streams;
  for (std::size_t at = 0; at < data.size(); at += blockSize) {
    streams.push_back(zlibCompress(data.data() + at, std::min(blockSize, data.size() - at)));
  }
  std::vector<std::uint8_t> out;
  appendInt(out, streams.size(), wide);
  appendInt(out, blockSize, wide);
  appendInt(out, data.size() % blockSize, wide);
  for (const auto& s : streams) appendInt(out, s.size(), wide);
  for (const auto& s : streams) out.insert(out.end(), s.begin(), s.end());
  return out;
}

struct VtiSpec {
  std::string extent = "0 3 0 2 0 1";
  std::string spacing = "0.5 0.25 2";
  std::string type = "Int16";
  std::string extraArrayAttributes;
  bool zlib = false;
  bool wide = true;
  bool inlineData = false;
  bool bigEndian = false;
};

// Writes a .vti whose (already encoded) array payload is `payload`.
std::filesystem::path writeVti(const ScratchDir& dir, const VtiSpec& spec, const std::vector<std::uint8_t>& payload,
                               const std::string& name = "built.vti") {
  std::string xml = "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"" +
                    std::string(spec.bigEndian ? "BigEndian" : "LittleEndian") + "\" header_type=\"" +
                    (spec.wide ? "UInt64" : "UInt32") + "\"" +
                    (spec.zlib ? " compressor=\"vtkZLibDataCompressor\"" : "") + ">\n" +
                    "  <ImageData WholeExtent=\"" + spec.extent + "\" Origin=\"0 0 0\" Spacing=\"" + spec.spacing +
                    "\">\n    <Piece Extent=\"" + spec.extent + "\">\n      <PointData Scalars=\"v\">\n" +
                    "        <DataArray type=\"" + spec.type + "\" Name=\"v\" " + spec.extraArrayAttributes;
  std::vector<std::uint8_t> file;
  if (spec.inlineData) {
    xml += " format=\"binary\">\n" + base64(payload) + "\n        </DataArray>\n      </PointData>\n" +
           "    </Piece>\n  </ImageData>\n</VTKFile>\n";
    file.assign(xml.begin(), xml.end());
  } else {
    xml += " format=\"appended\" offset=\"0\"/>\n      </PointData>\n    </Piece>\n  </ImageData>\n" +
           std::string("  <AppendedData encoding=\"raw\">\n   _");
    file.assign(xml.begin(), xml.end());
    file.insert(file.end(), payload.begin(), payload.end());
    const std::string tail = "\n  </AppendedData>\n</VTKFile>\n";
    file.insert(file.end(), tail.begin(), tail.end());
  }
  const auto path = dir / name;
  writeBytes(path, file);
  return path;
}

template <typename T>
std::vector<std::uint8_t> bytesOf(const std::vector<T>& values) {
  std::vector<std::uint8_t> out(values.size() * sizeof(T));
  std::memcpy(out.data(), values.data(), out.size());
  return out;
}

std::vector<std::uint8_t> rawPayload(const std::vector<std::uint8_t>& data, bool wide) {
  std::vector<std::uint8_t> out;
  appendInt(out, data.size(), wide);
  out.insert(out.end(), data.begin(), data.end());
  return out;
}

std::vector<std::int16_t> ramp16(std::size_t n) {
  std::vector<std::int16_t> v(n);
  for (std::size_t i = 0; i < n; ++i) v[i] = static_cast<std::int16_t>(static_cast<int>(i) * 37 - 400);
  return v;
}

void expectRamp(const Volume& volume) {
  ASSERT_EQ(volume.dims().x, 4);
  ASSERT_EQ(volume.dims().y, 3);
  ASSERT_EQ(volume.dims().z, 2);
  EXPECT_EQ(volume.type(), VoxelType::kFloat32);
  EXPECT_FLOAT_EQ(volume.spacingMm().x, 0.5f);
  EXPECT_FLOAT_EQ(volume.spacingMm().y, 0.25f);
  EXPECT_FLOAT_EQ(volume.spacingMm().z, 2.f);
  const auto ramp = ramp16(24);
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 4; ++x) {
        EXPECT_EQ(volume.rawAt(x, y, z), static_cast<float>(ramp[static_cast<std::size_t>((z * 3 + y) * 4 + x)]));
      }
  EXPECT_EQ(volume.valueMin(), -400.f);
  EXPECT_EQ(volume.valueMax(), static_cast<float>(23 * 37 - 400));
  EXPECT_EQ(volume.provenance.originalType, "int16");
}

TEST(VtiLoader, ReadsEveryEncodingOfInt16) {
  ScratchDir dir;
  const auto data = bytesOf(ramp16(24));
  for (const bool wide : {false, true}) {
    VtiSpec spec;
    spec.wide = wide;
    expectRamp(loadVti(writeVti(dir, spec, rawPayload(data, wide))));
    spec.inlineData = true;
    expectRamp(loadVti(writeVti(dir, spec, rawPayload(data, wide))));
    spec.zlib = true;
    // Blocks of 10 bytes: samples straddle block ends, and the last block is partial.
    expectRamp(loadVti(writeVti(dir, spec, zlibBlocks(data, 10, wide))));
    spec.inlineData = false;
    expectRamp(loadVti(writeVti(dir, spec, zlibBlocks(data, 10, wide))));
    expectRamp(loadVti(writeVti(dir, spec, zlibBlocks(data, 16, wide))));  // last block full: size 0 in header
  }
}

TEST(VtiLoader, ReadsBigEndianAndOtherTypes) {
  ScratchDir dir;
  {
    auto data = bytesOf(ramp16(24));
    for (std::size_t i = 0; i < data.size(); i += 2) std::swap(data[i], data[i + 1]);
    std::vector<std::uint8_t> payload;
    appendInt(payload, data.size(), true, true);
    payload.insert(payload.end(), data.begin(), data.end());
    VtiSpec spec;
    spec.bigEndian = true;
    expectRamp(loadVti(writeVti(dir, spec, payload)));
  }
  {
    std::vector<double> values(24);
    for (std::size_t i = 0; i < values.size(); ++i) values[i] = static_cast<double>(i) * 0.5 - 3.0;
    VtiSpec spec;
    spec.type = "Float64";
    const Volume volume = loadVti(writeVti(dir, spec, rawPayload(bytesOf(values), true)));
    EXPECT_EQ(volume.type(), VoxelType::kFloat32);
    EXPECT_EQ(volume.rawAt(3, 2, 1), 8.5f);
    EXPECT_EQ(volume.provenance.originalType, "float64");
  }
  {
    std::vector<std::uint16_t> values(24);
    for (std::size_t i = 0; i < values.size(); ++i) values[i] = static_cast<std::uint16_t>(i * 1000);
    VtiSpec spec;
    spec.type = "UInt16";
    const Volume volume = loadVti(writeVti(dir, spec, rawPayload(bytesOf(values), true)));
    EXPECT_EQ(volume.type(), VoxelType::kUint16);
    EXPECT_EQ(volume.rawAt(1, 1, 1), 17000.f);
  }
  {
    std::vector<float> values(24, 2.5f);
    values[5] = -1.f;
    VtiSpec spec;
    spec.type = "Float32";
    const Volume volume = loadVti(writeVti(dir, spec, rawPayload(bytesOf(values), true)));
    EXPECT_EQ(volume.rawAt(1, 1, 0), -1.f);
    EXPECT_EQ(volume.rawAt(0, 0, 0), 2.5f);
  }
}

TEST(VtiLoader, RejectsTruncatedFiles) {
  ScratchDir dir;
  auto bytes = test::readBytes(sharedData("ct/vtk-js-datasets/aneurism.vti"));
  bytes.resize(bytes.size() / 2);
  writeBytes(dir / "half.vti", bytes);
  expectVolumeError([&] { loadVolume(dir / "half.vti"); }, {"half.vti", "truncated"});

  // Files cut short inside their appended data (the closing tags after the data go too).
  const auto cut = [&](const std::filesystem::path& path, std::size_t keepPayload, std::size_t payloadSize) {
    auto file = test::readBytes(path);
    const std::size_t tail = std::string("\n  </AppendedData>\n</VTKFile>\n").size();
    file.resize(file.size() - tail - payloadSize + keepPayload);
    writeBytes(path, file);
    return path;
  };
  const auto data = bytesOf(ramp16(24));
  const auto raw = rawPayload(data, true);
  expectVolumeError([&] { loadVti(cut(writeVti(dir, {}, raw), raw.size() - 5, raw.size())); }, {"truncated"});

  VtiSpec spec;
  spec.zlib = true;
  const auto blocks = zlibBlocks(data, 10, true);
  expectVolumeError([&] { loadVti(cut(writeVti(dir, spec, blocks), blocks.size() - 3, blocks.size())); },
                    {"truncated"});
  // Cut inside the block header.
  expectVolumeError([&] { loadVti(cut(writeVti(dir, spec, blocks), 20, blocks.size())); }, {"truncated"});
  // Inline base64 cut short.
  spec.inlineData = true;
  const auto path = writeVti(dir, spec, blocks);
  auto text = test::readBytes(path);
  const std::string marker = "format=\"binary\">\n";
  const std::string all(text.begin(), text.end());
  const std::size_t at = all.find(marker) + marker.size() + 40;
  test::writeText(path, all.substr(0, at) + "\n</DataArray></PointData></Piece></ImageData></VTKFile>\n");
  expectVolumeError([&] { loadVti(path); }, {"truncated"});
}

TEST(VtiLoader, RejectsWrongBlockSizes) {
  ScratchDir dir;
  const auto data = bytesOf(ramp16(24));
  VtiSpec spec;
  spec.zlib = true;
  // The block size claims more than the array needs.
  auto blocks = zlibBlocks(data, 10, true);
  blocks[8] = 20;
  expectVolumeError([&] { loadVti(writeVti(dir, spec, blocks)); }, {"block header describes", "48 bytes"});
  // The last block size is larger than the block size.
  blocks = zlibBlocks(data, 10, true);
  blocks[16] = 11;
  expectVolumeError([&] { loadVti(writeVti(dir, spec, blocks)); }, {"bad zlib block sizes"});
  // An absurd block count.
  blocks = zlibBlocks(data, 10, true);
  blocks[7] = 0x40;
  expectVolumeError([&] { loadVti(writeVti(dir, spec, blocks)); }, {"block count"});
  // A compressed size pointing past the end of the file.
  blocks = zlibBlocks(data, 10, true);
  blocks[24 + 5] = 0x10;
  expectVolumeError([&] { loadVti(writeVti(dir, spec, blocks)); }, {"truncated"});
  // Uncompressed: the size prefix disagrees with the extent.
  expectVolumeError([&] { loadVti(writeVti(dir, {}, rawPayload(bytesOf(ramp16(20)), true))); },
                    {"holds 40 bytes", "need 48"});
}

TEST(VtiLoader, BoundsAZlibBomb) {
  ScratchDir dir;
  // One block that claims 1000 bytes but inflates to 64 MiB of zeros.
  std::vector<std::uint8_t> zeros(64u << 20, 0);
  const auto stream = zlibCompress(zeros.data(), zeros.size());
  zeros.clear();
  zeros.shrink_to_fit();
  std::vector<std::uint8_t> payload;
  appendInt(payload, 1, true);
  appendInt(payload, 1000, true);
  appendInt(payload, 1000, true);
  appendInt(payload, stream.size(), true);
  payload.insert(payload.end(), stream.begin(), stream.end());
  VtiSpec spec;
  spec.zlib = true;
  spec.type = "UInt8";
  spec.extent = "0 9 0 9 0 9";
  expectVolumeError([&] { loadVti(writeVti(dir, spec, payload)); }, {"more than the expected 1000 bytes"});

  // A header that claims a huge expansion is refused before inflating.
  spec.extent = "0 1023 0 1023 0 63";
  const std::vector<std::uint8_t> tiny = zlibCompress(zeros.data(), 0);
  payload.clear();
  appendInt(payload, 1, true);
  appendInt(payload, 64u << 20, true);
  appendInt(payload, 0, true);
  appendInt(payload, tiny.size(), true);
  payload.insert(payload.end(), tiny.begin(), tiny.end());
  expectVolumeError([&] { loadVti(writeVti(dir, spec, payload)); }, {"expansion ratio"});
}

TEST(VtiLoader, RejectsAbsurdExtentsAndUnsupportedArrays) {
  ScratchDir dir;
  const auto raw = rawPayload(bytesOf(ramp16(24)), true);
  VtiSpec spec;
  spec.extent = "0 99999999999 0 2 0 1";
  expectVolumeError([&] { loadVti(writeVti(dir, spec, raw)); }, {"WholeExtent axis 0"});
  spec.extent = "0 4000 0 4000 0 4000";
  expectVolumeError([&] { loadVti(writeVti(dir, spec, raw)); }, {"built.vti"});
  spec.extent = "5 2 0 2 0 1";
  expectVolumeError([&] { loadVti(writeVti(dir, spec, raw)); }, {"empty"});
  spec.extent = "0 3 0 2";
  expectVolumeError([&] { loadVti(writeVti(dir, spec, raw)); }, {"WholeExtent must have 6 numbers"});

  spec = {};
  spec.extraArrayAttributes = "NumberOfComponents=\"3\"";
  expectVolumeError([&] { loadVti(writeVti(dir, spec, raw)); }, {"3 components", "scalar"});
  spec = {};
  spec.type = "Bit";
  expectVolumeError([&] { loadVti(writeVti(dir, spec, raw)); }, {"unsupported type 'Bit'"});
  spec = {};
  spec.spacing = "1 0 1";
  expectVolumeError([&] { loadVti(writeVti(dir, spec, raw)); }, {"Spacing"});

  test::writeText(dir / "poly.vti", "<VTKFile type=\"PolyData\"><PolyData/></VTKFile>");
  expectVolumeError([&] { loadVolume(dir / "poly.vti"); }, {"'PolyData' is not ImageData"});
  test::writeText(dir / "junk.vti", "hello");
  expectVolumeError([&] { loadVolume(dir / "junk.vti"); }, {"not a VTK XML file"});
  test::writeText(dir / "open.vti", "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 1 0 1 0 1");
  expectVolumeError([&] { loadVolume(dir / "open.vti"); }, {"unterminated"});
  // The 3-component vector field among the shared files.
  expectVolumeError([&] { loadVolume(sharedData("flow/ttk-data/BuiltInExample1.vti")); }, {"3 components"});
}

}  // namespace
}  // namespace unveil

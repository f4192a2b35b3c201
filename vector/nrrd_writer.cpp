// NRRD output: little-endian voxels after a text header; gzip through zlib's gzip framing.
#include "vector/nrrd_writer.h"

#include <bit>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <zlib.h>

namespace unveil::vector {

namespace {

[[noreturn]] void fail(const std::filesystem::path& path, const std::string& what) {
  throw std::runtime_error(path.string() + ": " + what);
}

const char* nrrdTypeName(VoxelType type) {
  switch (type) {
    case VoxelType::kUint8: return "uchar";
    case VoxelType::kUint16: return "ushort";
    case VoxelType::kFloat32: return "float";
  }
  return "?";
}

// Key/value text must stay on one line.
std::string oneLine(std::string text) {
  for (char& c : text) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  return text;
}

void writeGzip(std::ofstream& out, const std::filesystem::path& path, std::span<const std::byte> data) {
  z_stream zs{};
  if (deflateInit2(&zs, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK) fail(path, "cannot start gzip encoder");
  std::vector<unsigned char> buffer(1 << 20);
  std::size_t offset = 0;
  int rc = Z_OK;
  do {
    // zlib counts in uInt: feed the data in pieces well below 4 GiB.
    const std::size_t chunk = std::min<std::size_t>(data.size() - offset, 1u << 30);
    zs.next_in = reinterpret_cast<Bytef*>(const_cast<std::byte*>(data.data() + offset));
    zs.avail_in = static_cast<uInt>(chunk);
    offset += chunk;
    const int flush = offset == data.size() ? Z_FINISH : Z_NO_FLUSH;
    do {
      zs.next_out = buffer.data();
      zs.avail_out = static_cast<uInt>(buffer.size());
      rc = deflate(&zs, flush);
      if (rc == Z_STREAM_ERROR) {
        deflateEnd(&zs);
        fail(path, "gzip encoder failed");
      }
      out.write(reinterpret_cast<const char*>(buffer.data()), static_cast<std::streamsize>(buffer.size() - zs.avail_out));
    } while (zs.avail_out == 0);
  } while (rc != Z_STREAM_END);
  deflateEnd(&zs);
}

}  // namespace

void writeNrrd(const std::filesystem::path& path, const Volume& volume, const NrrdWriteOptions& options) {
  static_assert(std::endian::native == std::endian::little, "the writer declares little-endian data");
  std::ostringstream header;
  header.precision(17);
  const Vec3i d = volume.dims();
  const Vec3f s = volume.spacingMm();
  header << "NRRD0004\n"
         << "# unveil density volume\n"
         << "type: " << nrrdTypeName(volume.type()) << "\n"
         << "dimension: 3\n"
         << "sizes: " << d.x << " " << d.y << " " << d.z << "\n"
         << "spacings: " << s.x << " " << s.y << " " << s.z << "\n"
         << "axis mins: " << options.originMm[0] << " " << options.originMm[1] << " " << options.originMm[2] << "\n"
         << "centers: cell cell cell\n"
         << "endian: little\n"
         << "encoding: " << (options.gzip ? "gzip" : "raw") << "\n";
  for (const auto& [key, value] : options.keyValues) header << oneLine(key) << ":=" << oneLine(value) << "\n";
  header << "\n";
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) fail(path, "cannot create");
  const std::string text = header.str();
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  if (options.gzip) {
    writeGzip(out, path, volume.bytes());
  } else {
    out.write(reinterpret_cast<const char*>(volume.bytes().data()), static_cast<std::streamsize>(volume.bytes().size()));
  }
  out.close();
  if (!out) fail(path, "write error");
}

}  // namespace unveil::vector

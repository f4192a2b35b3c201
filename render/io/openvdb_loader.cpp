// OpenVDB reader: checks the file layout, reads one float or double grid and resamples it into a dense volume.
#include <openvdb/io/Archive.h>
#include <openvdb/io/DelayedLoadMetadata.h>
#include <openvdb/io/GridDescriptor.h>
#include <openvdb/io/io.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Dense.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <memory>
#include <mutex>
#include <new>
#include <string>
#include <vector>

#include "render/io/io_common.h"
#include "render/io/volume_loader.h"

namespace unveil {

namespace {

using detail::throwVolumeError;

constexpr std::int64_t kVdbMagic = 0x56444220;
// Oldest layout this checker understands: UUID as text, no per-file compression flags.
constexpr std::uint32_t kOldestCheckedVersion = 220;
constexpr std::uint32_t kVersionGridInstancing = 216;
constexpr std::uint32_t kVersionGridCompression = 222;
constexpr std::uint32_t kMaxStringBytes = 1 << 20;
constexpr std::uint32_t kMaxGrids = 1 << 16;
// A tree node in memory over the bytes it takes in the file, at most: an internal node of 32^3 or 16^3 entries is
// about 34 times its two masks, a leaf (its buffer included) about 35 times its value mask; rounded up.
constexpr std::uint64_t kMaxTreeBytesPerFileByte = 40;

// OpenVDB reads without checking for the end of the stream, so a truncated file would load silently as garbage.
// This walks the file's own table of contents (header, metadata, grid descriptors with their byte ranges) and
// refuses any entry that points past the end of the file before OpenVDB sees it, with a message saying where.
class LayoutChecker {
 public:
  explicit LayoutChecker(detail::InputFile& file) : path_(file.path()), size_(file.size()), in_(file.stream()) {}

  void check() {
    if (size_ < 8 || readI64(size_) != kVdbMagic) throwVolumeError(path_, "not an OpenVDB file (bad magic number)");
    const std::uint32_t version = readU32(size_);
    if (version < kOldestCheckedVersion) {
      throwVolumeError(path_, "OpenVDB file format version " + std::to_string(version) +
                                  " is older than the supported " + std::to_string(kOldestCheckedVersion));
    }
    readU32(size_);  // library major version
    readU32(size_);  // library minor version
    const bool hasGridOffsets = readBytes(1, size_)[0] != 0;
    if (!hasGridOffsets) throwVolumeError(path_, "OpenVDB stream files without grid offsets are not supported");
    readBytes(36, size_);  // UUID
    skipMetaMap(size_);
    const std::uint32_t gridCount = readU32(size_);
    if (gridCount > kMaxGrids) throwVolumeError(path_, "OpenVDB file claims " + std::to_string(gridCount) + " grids");
    for (std::uint32_t i = 0; i < gridCount; ++i) {
      const std::string name = readString(size_);
      readString(size_);  // grid type
      if (version >= kVersionGridInstancing) readString(size_);  // instance parent
      const std::int64_t gridPos = readI64(size_), blockPos = readI64(size_), endPos = readI64(size_);
      const auto here = static_cast<std::int64_t>(position_);
      if (gridPos < here || blockPos < gridPos || endPos < blockPos ||
          static_cast<std::uint64_t>(endPos) > size_) {
        throwVolumeError(path_, "OpenVDB file is truncated or corrupt: grid '" + printable(name) +
                                    "' spans bytes " + std::to_string(gridPos) + ".." + std::to_string(endPos) +
                                    " of a " + std::to_string(size_) + "-byte file");
      }
      // The grid's own metadata sits between its start and its data blocks.
      seek(static_cast<std::uint64_t>(gridPos));
      const auto gridEnd = static_cast<std::uint64_t>(blockPos);
      if (version >= kVersionGridCompression) readU32(gridEnd);
      skipMetaMap(gridEnd);
      // The transform follows: OpenVDB allocates its type name's claimed length (found by fuzzing: 4 GB).
      readString(gridEnd);
      seek(static_cast<std::uint64_t>(endPos));
    }
  }

 private:
  static std::string printable(const std::string& s) {
    std::string out;
    for (char c : s.substr(0, 64)) out += (c >= 32 && c < 127) ? c : '?';
    return out;
  }

  [[noreturn]] void truncated() { throwVolumeError(path_, "OpenVDB file is truncated or corrupt (header)"); }

  std::vector<char> readBytes(std::uint64_t count, std::uint64_t bound) {
    if (count > bound || position_ > bound - count) truncated();
    std::vector<char> bytes(static_cast<std::size_t>(count));
    in_.read(bytes.data(), static_cast<std::streamsize>(count));
    if (static_cast<std::uint64_t>(in_.gcount()) != count) truncated();
    position_ += count;
    return bytes;
  }
  std::uint32_t readU32(std::uint64_t bound) {
    const auto bytes = readBytes(4, bound);
    std::uint32_t v;
    std::memcpy(&v, bytes.data(), 4);
    return v;
  }
  std::int64_t readI64(std::uint64_t bound) {
    const auto bytes = readBytes(8, bound);
    std::int64_t v;
    std::memcpy(&v, bytes.data(), 8);
    return v;
  }
  std::string readString(std::uint64_t bound) {
    const std::uint32_t length = readU32(bound);
    if (length > kMaxStringBytes) truncated();
    const auto bytes = readBytes(length, bound);
    return std::string(bytes.begin(), bytes.end());
  }
  void skip(std::uint64_t count, std::uint64_t bound) {
    if (count > bound || position_ > bound - count) truncated();
    seek(position_ + count);
  }
  void seek(std::uint64_t offset) {
    in_.seekg(static_cast<std::streamoff>(offset));
    if (!in_) truncated();
    position_ = offset;
  }
  // The metadata types OpenVDB reads as one value of the type's size (its own registrations, less the strings and
  // the delayed-load records, whose length is their own).
  static bool isFixedSizeMetadata(const std::string& typeName) {
    static const char* kFixed[] = {"bool",  "double", "float", "int32", "int64", "vec2i", "vec2s", "vec2d",
                                   "vec3i", "vec3s",  "vec3d", "vec4i", "vec4s", "vec4d", "mat4s", "mat4d"};
    for (const char* name : kFixed) {
      if (typeName == name) return openvdb::Metadata::isRegisteredType(typeName);
    }
    return false;
  }
  // OpenVDB's delayed-load record (a byte and a size per leaf node, each array raw or Blosc-compressed) is read
  // by counts and lengths of its own, not by the record's length: each is checked against the record here
  // (found by fuzzing: a compressed length of 1.6 GB was allocated). Leaves the stream at the record's end.
  void checkDelayedLoadRecord(std::uint64_t end) {
    const auto corrupt = [&](const std::string& what) {
      throwVolumeError(path_, "OpenVDB file is corrupt: a delayed-load record " + what);
    };
    const std::uint32_t leaves = readU32(end);
    // A leaf takes at least its 64-byte value mask in the file.
    if (leaves > size_ / 64) corrupt("for " + std::to_string(leaves) + " leaf nodes in a " + std::to_string(size_) + "-byte file");
    const auto array = [&](std::uint64_t rawBytes, bool mayBeAbsent) {
      const std::uint32_t compressed = readU32(end);
      if (mayBeAbsent && compressed == 0xFFFFFFFFu) return;
      if (compressed == 0) return skip(rawBytes, end);
      // Blosc's 16-byte header holds the uncompressed size at bytes 4 to 7.
      if (compressed < 16) corrupt("with a compressed array shorter than its header");
      const auto header = readBytes(16, end);
      std::uint32_t uncompressed = 0;
      std::memcpy(&uncompressed, header.data() + 4, 4);
      if (uncompressed != rawBytes) corrupt("whose compressed array does not hold its leaves");
      skip(compressed - 16, end);
    };
    array(leaves, false);
    array(std::uint64_t{leaves} * 8, true);
    seek(end);
  }

  void skipMetaMap(std::uint64_t bound) {
    const std::uint32_t count = readU32(bound);
    for (std::uint32_t i = 0; i < count; ++i) {
      readString(bound);  // name
      const std::string typeName = readString(bound);
      const std::uint32_t valueBytes = readU32(bound);
      // OpenVDB reads a value of a registered fixed-size type as sizeof the type whatever length the file gives,
      // so a length that differs would put its reader somewhere else than this walk (found by fuzzing: a name
      // length read from the middle of a string allocated 1.7 GB).
      if (isFixedSizeMetadata(typeName)) {
        const openvdb::Metadata::Ptr value = openvdb::Metadata::createMetadata(typeName);
        if (value->size() != valueBytes) {
          throwVolumeError(path_, "OpenVDB file is corrupt: metadata of type " + printable(typeName) + " holds " +
                                      std::to_string(valueBytes) + " bytes, not " + std::to_string(value->size()));
        }
      }
      if (typeName == openvdb::io::DelayedLoadMetadata::staticTypeName() && valueBytes != 0) {
        if (valueBytes > bound - position_) truncated();
        checkDelayedLoadRecord(position_ + valueBytes);
        continue;
      }
      skip(valueBytes, bound);
    }
  }

  const std::filesystem::path& path_;
  std::uint64_t size_;
  std::istream& in_;
  std::uint64_t position_ = 0;
};

// The most bytes a zlib or Blosc chunk of `rawBytes` can take: zlib adds about rawBytes / 1000 + 12 at worst,
// Blosc 16; the rest is room to spare.
constexpr std::uint64_t maxCompressedBytes(std::uint64_t rawBytes) { return rawBytes + rawBytes / 8 + 64; }

// OpenVDB's chunk readers (bloscFromStream, unzipFromStream) allocate whatever length a chunk claims before reading
// it, and read an uncompressed chunk of the claimed length into a buffer of the expected one (found by fuzzing: a
// leaf claiming 2^55 compressed bytes). This peeks at the values readCompressedValues is about to read at the
// stream's position (`count` values of a node whose active voxels are `valueMask`) and refuses a chunk that no
// writer makes: an uncompressed one of another length, or a compressed one longer than its compressor's worst
// case or than what is left before `streamEnd`. The stream is left where it was.
template <typename ValueT, typename MaskT>
void checkCompressedValues(std::istream& is, openvdb::Index count, const MaskT& valueMask, bool fromHalf,
                           std::uint64_t streamEnd) {
  namespace io = openvdb::io;
  const std::streampos start = is.tellg();
  const std::uint32_t compression = io::getDataCompression(is);
  const bool maskCompressed = (compression & io::COMPRESS_ACTIVE_MASK) != 0;
  const bool hasLayoutByte = io::getFormatVersion(is) >= openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION;
  std::int8_t layout = io::NO_MASK_AND_ALL_VALS;
  if (hasLayoutByte) is.read(reinterpret_cast<char*>(&layout), 1);
  if (layout < io::NO_MASK_OR_INACTIVE_VALS || layout > io::NO_MASK_AND_ALL_VALS) {
    OPENVDB_THROW(openvdb::IoError, "corrupt node values: unknown layout " + std::to_string(int{layout}));
  }
  // What readCompressedValues reads before the chunk: up to two inactive values, then a selection mask.
  std::uint64_t before = 0;
  if (layout == io::NO_MASK_AND_ONE_INACTIVE_VAL || layout == io::MASK_AND_ONE_INACTIVE_VAL) before += sizeof(ValueT);
  if (layout == io::MASK_AND_TWO_INACTIVE_VALS) before += 2 * sizeof(ValueT);
  if (layout == io::MASK_AND_NO_INACTIVE_VALS || layout == io::MASK_AND_ONE_INACTIVE_VAL ||
      layout == io::MASK_AND_TWO_INACTIVE_VALS) {
    before += MaskT::memUsage();
  }
  const openvdb::Index stored =
      maskCompressed && hasLayoutByte && layout != io::NO_MASK_AND_ALL_VALS ? valueMask.countOn() : count;
  // Half values with none stored read no chunk at all.
  const bool readsChunk = (compression & (io::COMPRESS_BLOSC | io::COMPRESS_ZIP)) != 0 && (stored > 0 || !fromHalf);
  if (readsChunk) {
    is.seekg(static_cast<std::streamoff>(before), std::ios_base::cur);
    std::int64_t claimed = 0;
    is.read(reinterpret_cast<char*>(&claimed), sizeof claimed);
    const std::uint64_t rawBytes = std::uint64_t{stored} * (fromHalf ? sizeof(openvdb::math::half) : sizeof(ValueT));
    const auto at = static_cast<std::uint64_t>(is.tellg());
    const std::uint64_t left = streamEnd > at ? streamEnd - at : 0;
    // A length of zero or less is an uncompressed chunk of minus that many bytes.
    const bool fits = claimed <= 0 ? std::uint64_t{0} - static_cast<std::uint64_t>(claimed) == rawBytes
                                   : static_cast<std::uint64_t>(claimed) <= std::min(maxCompressedBytes(rawBytes), left);
    if (!fits) {
      OPENVDB_THROW(openvdb::IoError, "corrupt node values: a chunk claims " + std::to_string(claimed) + " bytes for " +
                                          std::to_string(rawBytes) + " bytes of values, " + std::to_string(left) +
                                          " bytes before the end of the file");
    }
  }
  is.seekg(start);
}

// A leaf's buffer, checked before OpenVDB's LeafNode::readBuffers reads it (its value mask, in formats before 222
// its origin and buffer count, then its values); the stream is left where it was.
template <typename LeafT>
void checkLeafBuffer(std::istream& is, bool fromHalf, std::uint64_t streamEnd) {
  const std::streampos start = is.tellg();
  typename LeafT::NodeMaskType valueMask;
  valueMask.load(is);
  if (openvdb::io::getFormatVersion(is) < openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION) {
    std::int32_t origin[3];
    std::int8_t buffers = 0;
    is.read(reinterpret_cast<char*>(origin), sizeof origin);
    is.read(reinterpret_cast<char*>(&buffers), 1);
    // Writers have stored one buffer per leaf since before the oldest format read here; OpenVDB reads more with
    // unchecked chunk lengths.
    if (buffers != 1) OPENVDB_THROW(openvdb::IoError, "a leaf with " + std::to_string(int{buffers}) + " buffers");
  }
  checkCompressedValues<typename LeafT::ValueType>(is, LeafT::SIZE, valueMask, fromHalf, streamEnd);
  is.seekg(start);
}

// The buffers below an internal node, in the order OpenVDB's InternalNode::readBuffers reads them, each leaf's
// checked first.
template <typename NodeT>
void readInternalBuffers(NodeT& node, std::istream& is, bool fromHalf, std::uint64_t streamEnd) {
  using ChildT = typename NodeT::ChildNodeType;
  for (auto child = node.beginChildOn(); child; ++child) {
    if constexpr (ChildT::LEVEL > 0) {
      readInternalBuffers(*child, is, fromHalf, streamEnd);
    } else {
      checkLeafBuffer<ChildT>(is, fromHalf, streamEnd);
      child->readBuffers(is, fromHalf);
    }
  }
}

// The end of a seekable stream, for the checks above; the position is kept.
std::uint64_t streamEndOf(std::istream& is) {
  const std::streampos here = is.tellg();
  is.seekg(0, std::ios_base::end);
  const auto end = static_cast<std::uint64_t>(is.tellg());
  is.seekg(here);
  return end;
}

// An internal node's topology, read so that the node is whole whenever the file fails inside it: OpenVDB's own
// InternalNode::readTopology sets the child mask from the file before the children exist, so a file that fails
// while the values or a child are read leaves mask bits naming children that are not there, and destroying the
// tree reads through them (found by fuzzing: a crash in Tree::clear). Here the masks are read aside, the values
// set as tiles, and each child attached (addChild sets its bit) before it is read.
template <typename NodeT>
void readInternalTopology(NodeT& node, std::istream& is, bool fromHalf, std::uint64_t streamEnd) {
  using ChildT = typename NodeT::ChildNodeType;
  using ValueT = typename NodeT::ValueType;
  const std::uint32_t version = openvdb::io::getFormatVersion(is);
  if (version < openvdb::OPENVDB_FILE_VERSION_INTERNALNODE_COMPRESSION) {
    OPENVDB_THROW(openvdb::IoError, "files older than OpenVDB format 214 are not read");
  }
  const void* backgroundPtr = openvdb::io::getGridBackgroundValuePtr(is);
  const ValueT background = backgroundPtr ? *static_cast<const ValueT*>(backgroundPtr) : ValueT{};
  typename NodeT::NodeMaskType childMask, valueMask;
  childMask.load(is);
  valueMask.load(is);
  if (!is) OPENVDB_THROW(openvdb::IoError, "truncated node masks");
  // Before format 222 only the values of the positions without a child are stored, in order.
  const bool valuesOfTilesOnly = version < openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION;
  const openvdb::Index valueCount = valuesOfTilesOnly ? childMask.countOff() : NodeT::NUM_VALUES;
  {
    checkCompressedValues<ValueT>(is, valueCount, valueMask, fromHalf, streamEnd);
    std::unique_ptr<ValueT[]> values(new ValueT[valueCount]);
    openvdb::io::readCompressedValues(is, values.get(), valueCount, valueMask, fromHalf);
    openvdb::Index next = 0;
    for (openvdb::Index i = 0; i < NodeT::NUM_VALUES; ++i) {
      if (childMask.isOn(i)) continue;
      node.addTile(i, values[valuesOfTilesOnly ? next++ : i], valueMask.isOn(i));
    }
  }
  for (auto on = childMask.beginOn(); on; ++on) {
    auto child = std::make_unique<ChildT>(openvdb::PartialCreate(), node.offsetToGlobalCoord(on.pos()), background);
    ChildT* attached = child.get();
    if (!node.addChild(child.get())) OPENVDB_THROW(openvdb::IoError, "a child outside its node");
    child.release();  // owned by the node from here on
    if constexpr (ChildT::LEVEL > 0) {
      readInternalTopology(*attached, is, fromHalf, streamEnd);
    } else {
      attached->readTopology(is, fromHalf);
    }
  }
}

// The root level of a tree's topology, read so that nothing leaks when the file fails inside it: OpenVDB's own
// RootNode::readTopology attaches each child of the root only after the child's topology has been read, so a
// damaged file leaks that child and everything read below it (found by fuzzing: every refused upload cost memory).
// Here each child is attached first and then read (readInternalTopology); the tree owns whatever was read when
// an error comes, and every node of it is whole.
template <typename RootT>
void readRootTopology(RootT& root, std::istream& is, bool fromHalf, std::uint64_t streamEnd) {
  using ChildT = typename RootT::ChildNodeType;
  using ValueT = typename RootT::ValueType;
  if (openvdb::io::getFormatVersion(is) < openvdb::OPENVDB_FILE_VERSION_ROOTNODE_MAP) {
    root.readTopology(is, fromHalf);  // formats older than the checker accepts
    return;
  }
  ValueT background{};
  is.read(reinterpret_cast<char*>(&background), sizeof background);
  root.setBackground(background, false);
  openvdb::io::setGridBackgroundValuePtr(is, &root.background());
  openvdb::Index numTiles = 0, numChildren = 0;
  is.read(reinterpret_cast<char*>(&numTiles), sizeof numTiles);
  is.read(reinterpret_cast<char*>(&numChildren), sizeof numChildren);
  for (openvdb::Index n = 0; n < numTiles; ++n) {
    std::int32_t origin[3];
    ValueT value{};
    unsigned char active = 0;  // a byte, not a bool: any value the file holds is defined
    is.read(reinterpret_cast<char*>(origin), sizeof origin);
    is.read(reinterpret_cast<char*>(&value), sizeof value);
    is.read(reinterpret_cast<char*>(&active), 1);
    root.addTile(openvdb::Coord(origin), value, active != 0);
  }
  for (openvdb::Index n = 0; n < numChildren; ++n) {
    std::int32_t origin[3];
    is.read(reinterpret_cast<char*>(origin), sizeof origin);
    auto* child = new ChildT(openvdb::PartialCreate(), openvdb::Coord(origin), background);
    root.addChild(child);  // owned by the tree from here on
    readInternalTopology(*child, is, fromHalf, streamEnd);
  }
}

// A grid type that reads its topology with readRootTopology and its leaf buffers through checkLeafBuffer,
// registered in place of OpenVDB's float and double grids (same type name, same behaviour otherwise).
template <typename BaseGrid>
class OwningTopologyGrid final : public BaseGrid {
 public:
  static openvdb::GridBase::Ptr factory() { return std::make_shared<OwningTopologyGrid>(); }
  // Replaces the registered factory of BaseGrid's type with this one.
  static void install() {
    openvdb::GridBase::unregisterGrid(BaseGrid::gridType());
    openvdb::GridBase::registerGrid(BaseGrid::gridType(), factory);
  }
  void readTopology(std::istream& is) override {
    std::int32_t bufferCount = 0;  // TreeBase's field: always 1 in files of this age
    is.read(reinterpret_cast<char*>(&bufferCount), sizeof bufferCount);
    this->tree().clearAllAccessors();
    readRootTopology(this->tree().root(), is, this->saveFloatAsHalf(), streamEndOf(is));
  }
  // The unclipped read that Archive::readGrid makes: OpenVDB's Tree::readBuffers, with each leaf's buffer checked
  // before it is read (checkLeafBuffer). Float and double grids have no multi-pass buffers.
  using BaseGrid::readBuffers;
  void readBuffers(std::istream& is) override {
    this->tree().clearAllAccessors();
    const std::uint64_t streamEnd = streamEndOf(is);
    for (auto child = this->tree().root().beginChildOn(); child; ++child) {
      readInternalBuffers(*child, is, this->saveFloatAsHalf(), streamEnd);
    }
  }
};

void initializeOpenVdb() {
  static std::once_flag once;
  std::call_once(once, [] {
    openvdb::initialize();
    OwningTopologyGrid<openvdb::FloatGrid>::install();
    OwningTopologyGrid<openvdb::DoubleGrid>::install();
  });
}

std::string describeGrid(const openvdb::GridBase& grid, const std::string& name) {
  const std::string valueType = grid.valueType();
  std::string kind;
  if (valueType.rfind("ptdataidx", 0) == 0) {
    kind = "point data grid";
  } else if (valueType.rfind("ptidx", 0) == 0) {
    kind = "point index grid";
  } else if (valueType.rfind("vec", 0) == 0) {
    kind = valueType + " vector grid";
  } else {
    kind = valueType + " grid";
  }
  return "'" + name + "' (" + kind + ", " + grid.type() + ")";
}

bool isScalarFloatGrid(const openvdb::GridBase& grid) {
  return grid.isType<openvdb::FloatGrid>() || grid.isType<openvdb::DoubleGrid>();
}

template <typename GridT>
void copyGrid(const openvdb::GridBase::Ptr& base, const openvdb::CoordBBox& bbox, Volume& volume) {
  const auto grid = openvdb::gridPtrCast<GridT>(base);
  openvdb::tools::Dense<float, openvdb::tools::LayoutXYZ> dense(bbox, volume.voxels<float>());
  openvdb::tools::copyToDense(*grid, dense);
}

// Reads one grid through OpenVDB's archive machinery, but from a stream of ours that throws on any read past the
// end of the file: OpenVDB itself keeps going on a failed stream, and a damaged count then spins for a long time.
class GridReader : public openvdb::io::Archive {
 public:
  struct Entry {
    std::string name;
    openvdb::GridBase::Ptr grid;  // empty grid of the stored type
    openvdb::io::GridDescriptor descriptor;
  };

  explicit GridReader(std::istream& in) : in_(in) {
    readHeader(in_);
    setFormatVersion(in_);
    setLibraryVersion(in_);
    setDataCompression(in_);
    openvdb::MetaMap fileMetadata;
    fileMetadata.readMeta(in_);
    const std::int32_t count = readGridCount(in_);
    for (std::int32_t i = 0; i < count; ++i) {
      Entry entry;
      entry.grid = entry.descriptor.read(in_);
      entry.name = entry.descriptor.gridName();
      entries_.push_back(std::move(entry));
      entries_.back().descriptor.seekToEnd(in_);
    }
  }

  const std::vector<Entry>& entries() const { return entries_; }

  // The grid's own metadata (class, saved bounding box and sizes) without its tree.
  openvdb::MetaMap readMetadata(const Entry& entry) {
    entry.descriptor.seekToGrid(in_);
    if (openvdb::io::getFormatVersion(in_) >= kVersionGridCompression) readGridCompression(in_);
    openvdb::MetaMap metadata;
    metadata.readMeta(in_);
    return metadata;
  }

  openvdb::GridBase::Ptr readFull(const Entry& entry) {
    entry.descriptor.seekToGrid(in_);
    readGrid(entry.grid, entry.descriptor, in_);
    return entry.grid;
  }

  openvdb::io::Archive::Ptr copy() const override { return nullptr; }

 private:
  std::istream& in_;
  std::vector<Entry> entries_;
};

Volume readVdb(detail::InputFile& file, const LoadOptions& options) {
  const std::filesystem::path& path = file.path();
  std::istream& in = file.stream();
  in.clear();
  in.seekg(0);
  in.exceptions(std::ios::badbit | std::ios::failbit | std::ios::eofbit);
  GridReader reader(in);
  const auto& entries = reader.entries();
  if (entries.empty()) throwVolumeError(path, "OpenVDB file holds no grids");

  const GridReader::Entry* chosen = nullptr;
  std::string names;
  for (const auto& entry : entries) {
    const bool wanted = options.gridName.empty() ? isScalarFloatGrid(*entry.grid) : entry.name == options.gridName;
    if (wanted) {
      chosen = &entry;
      break;
    }
    names += (names.empty() ? "" : ", ") + describeGrid(*entry.grid, entry.name);
  }
  if (!chosen && !options.gridName.empty()) {
    throwVolumeError(path, "no grid named '" + options.gridName + "' (the file has " + names + ")");
  }
  if (!chosen) throwVolumeError(path, "no float or double grid to load; the file has " + names);
  const std::string gridName = chosen->name;
  if (!isScalarFloatGrid(*chosen->grid)) {
    throwVolumeError(path, "grid " + describeGrid(*chosen->grid, gridName) +
                               " cannot be loaded: only float and double grids can");
  }
  if (chosen->descriptor.isInstance()) {
    throwVolumeError(path, "grid '" + gridName + "' is an instance of '" + chosen->descriptor.instanceParentName() +
                               "'; instanced grids are not supported");
  }

  // Refuse oversized grids from their saved statistics before reading the tree.
  const openvdb::MetaMap metadata = reader.readMetadata(*chosen);
  const auto bboxMin = metadata.getMetadata<openvdb::Vec3IMetadata>(openvdb::GridBase::META_FILE_BBOX_MIN);
  const auto bboxMax = metadata.getMetadata<openvdb::Vec3IMetadata>(openvdb::GridBase::META_FILE_BBOX_MAX);
  const auto voxelCount = metadata.getMetadata<openvdb::Int64Metadata>(openvdb::GridBase::META_FILE_VOXEL_COUNT);
  if (bboxMin && bboxMax) {
    for (int axis = 0; axis < 3; ++axis) {
      const std::int64_t extent = static_cast<std::int64_t>(bboxMax->value()[axis]) - bboxMin->value()[axis] + 1;
      if (extent > options.limits.maxDimension) {
        throwVolumeError(path, "grid '" + gridName + "' spans " + std::to_string(extent) + " voxels on axis " +
                                   std::to_string(axis) + ", more than the limit of " +
                                   std::to_string(options.limits.maxDimension));
      }
    }
  }
  const auto memBytesMeta = metadata.getMetadata<openvdb::Int64Metadata>(openvdb::GridBase::META_FILE_MEM_BYTES);
  const std::uint64_t treeBytes =
      memBytesMeta && memBytesMeta->value() > 0 ? static_cast<std::uint64_t>(memBytesMeta->value()) : 0;
  if (treeBytes > options.limits.maxBytes) {
    throwVolumeError(path, "grid '" + gridName + "' needs " + std::to_string(treeBytes) +
                               " bytes in memory, more than the limit of " + std::to_string(options.limits.maxBytes));
  }
  if (bboxMin && bboxMax) {
    // The dense copy of the saved box, beside the tree it is copied from, must fit before the tree is read.
    std::int64_t saved[3];
    for (int axis = 0; axis < 3; ++axis) {
      saved[axis] = static_cast<std::int64_t>(bboxMax->value()[axis]) - bboxMin->value()[axis] + 1;
    }
    if (saved[0] >= 1 && saved[1] >= 1 && saved[2] >= 1) {
      const Vec3i savedDims{static_cast<int>(saved[0]), static_cast<int>(saved[1]), static_cast<int>(saved[2])};
      detail::checkedLoadBytes(path, VoxelType::kFloat32, savedDims, options, treeBytes);
    }
  }
  // The tree read from the file's own structure, whatever its metadata claim: every node costs at least its masks
  // in the file, and no node takes more than kMaxTreeBytesPerFileByte times that in memory, so the grid's byte
  // range bounds the tree before it is read.
  const auto gridBytes =
      static_cast<std::uint64_t>(chosen->descriptor.getEndPos() - chosen->descriptor.getGridPos());
  const std::uint64_t maxTreeBytes = gridBytes * kMaxTreeBytesPerFileByte;
  if (options.memoryBudgetBytes && maxTreeBytes > *options.memoryBudgetBytes) {
    detail::throwVolumeMemoryError(path, "grid '" + gridName + "' may take up to " + std::to_string(maxTreeBytes) +
                               " bytes in memory as it is read (" + std::to_string(gridBytes) +
                               " bytes in the file), more than the " + std::to_string(*options.memoryBudgetBytes) +
                               " bytes of memory left for volumes");
  }

  const openvdb::GridBase::Ptr grid = reader.readFull(*chosen);
  if (!grid || !isScalarFloatGrid(*grid)) throwVolumeError(path, "cannot read grid '" + gridName + "'");
  if (!grid->transform().isLinear()) {
    throwVolumeError(path, "grid '" + gridName + "' has a non-linear (frustum) transform, which is not supported");
  }

  const openvdb::CoordBBox bbox = grid->evalActiveVoxelBoundingBox();
  if (bbox.empty()) throwVolumeError(path, "grid '" + gridName + "' has no active voxels");
  // A damaged tree can claim voxels far outside what was saved; the statistics written with the grid catch that
  // before a dense copy of the damage is allocated.
  if (bboxMin && bboxMax) {
    const openvdb::CoordBBox saved(openvdb::Coord(bboxMin->value()), openvdb::Coord(bboxMax->value()));
    if (!saved.isInside(bbox)) {
      throwVolumeError(path, "grid '" + gridName + "' is corrupt: its active voxels reach outside the bounding box "
                             "recorded in the file");
    }
  }
  if (voxelCount && voxelCount->value() >= 0 &&
      grid->activeVoxelCount() != static_cast<openvdb::Index64>(voxelCount->value())) {
    throwVolumeError(path, "grid '" + gridName + "' is corrupt: it has " + std::to_string(grid->activeVoxelCount()) +
                               " active voxels, the file records " + std::to_string(voxelCount->value()));
  }
  // In 64 bits: a damaged tree's box may span more than int32 (Coord::dim would overflow).
  std::int64_t extent[3];
  for (int axis = 0; axis < 3; ++axis) {
    extent[axis] = static_cast<std::int64_t>(bbox.max()[axis]) - bbox.min()[axis] + 1;
    if (extent[axis] < 1 || extent[axis] > options.limits.maxDimension) {
      throwVolumeError(path, "grid '" + gridName + "' spans " + std::to_string(extent[axis]) + " voxels on axis " +
                                 std::to_string(axis) + ", more than the limit of " +
                                 std::to_string(options.limits.maxDimension));
    }
  }
  const Vec3i dims{static_cast<int>(extent[0]), static_cast<int>(extent[1]), static_cast<int>(extent[2])};
  detail::checkedLoadBytes(path, VoxelType::kFloat32, dims, options);

  const openvdb::Vec3d voxelSize = grid->voxelSize();
  Vec3f spacing{};
  float* spacingOut[3] = {&spacing.x, &spacing.y, &spacing.z};
  for (int axis = 0; axis < 3; ++axis) {
    const double size = voxelSize[axis];
    if (!(size > 0.0) || !std::isfinite(size) || size > 1e6) {
      throwVolumeError(path, "grid '" + gridName + "' has an unusable voxel size " + std::to_string(size));
    }
    *spacingOut[axis] = static_cast<float>(size);
  }

  Volume volume = detail::allocateVolume(path, VoxelType::kFloat32, dims, spacing, options, grid->memUsage());
  const bool isDouble = grid->isType<openvdb::DoubleGrid>();
  double background = 0.0;
  if (isDouble) {
    copyGrid<openvdb::DoubleGrid>(grid, bbox, volume);
    background = openvdb::gridPtrCast<openvdb::DoubleGrid>(grid)->background();
  } else {
    copyGrid<openvdb::FloatGrid>(grid, bbox, volume);
    background = openvdb::gridPtrCast<openvdb::FloatGrid>(grid)->background();
  }

  volume.name = gridName;
  volume.provenance.format = "openvdb";
  volume.provenance.source = path.string();
  volume.provenance.originalType = isDouble ? "float64" : "float32";

  if (grid->getGridClass() == openvdb::GRID_LEVEL_SET) {
    // Signed distance (negative inside) becomes a density: 1 deep inside, falling to 0 at the surface and
    // staying 0 outside. The narrow-band width (the background) sets the ramp.
    float band = static_cast<float>(std::fabs(background));
    if (!(band > 0.f) || !std::isfinite(band)) band = 3.f * std::min({spacing.x, spacing.y, spacing.z});
    float* v = volume.voxels<float>();
    const std::uint64_t n = volume.voxelCount();
    for (std::uint64_t i = 0; i < n; ++i) {
      const float d = std::isfinite(v[i]) ? v[i] : band;
      v[i] = std::clamp(-d / band, 0.f, 1.f);
    }
    volume.setValueRange(0.f, 1.f);
  } else {
    volume.computeValueRange();
  }
  return volume;
}

}  // namespace

Volume loadOpenVdb(const std::filesystem::path& path, const LoadOptions& options) {
  detail::InputFile file = detail::openInput(path, options);
  initializeOpenVdb();  // the check asks OpenVDB's registry of metadata types
  LayoutChecker(file).check();
  try {
    return readVdb(file, options);
  } catch (const VolumeError&) {
    throw;
  } catch (const openvdb::Exception& e) {
    throwVolumeError(path, std::string("OpenVDB cannot read the file: ") + e.what());
  } catch (const std::ios_base::failure&) {
    throwVolumeError(path, "OpenVDB file is truncated or corrupt (a read went past the end of the file)");
  } catch (const std::bad_alloc&) {
    throwVolumeError(path, "OpenVDB ran out of memory reading the file (corrupt sizes?)");
  } catch (const std::exception& e) {
    throwVolumeError(path, std::string("OpenVDB cannot read the file: ") + e.what());
  }
}

}  // namespace unveil

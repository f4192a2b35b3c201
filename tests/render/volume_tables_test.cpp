// The tables derived once per volume, built among threads: every thread count gives the one-thread tables, and the
// brick ranges, value range and histogram are those of a scan of one voxel at a time; passes split by their own
// choice only for big volumes; tables built in the memory of a volume that is gone; voxel storage of its own and
// handed over.
#include <gtest/gtest.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <thread>

#include "render/backend.h"
#include "render/demo/demo_bag.h"
#include "render/frame.h"
#include "render/volume/huge_pages.h"
#include "render/volume/loaded_volume.h"
#include "render/volume/normal_volume.h"
#include "render/volume/parallel_ranges.h"
#include "render/volume/skip_grid.h"
#include "render/volume/table_memory.h"
#include "render/volume/volume.h"

namespace unveil {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

// Odd sizes (no axis a multiple of a brick), runs of one value, and in float volumes NaN, infinities and -0.
Volume mixedVolume(VoxelType type, Vec3i dims, unsigned seed) {
  Volume v(type, dims, Vec3f{1.f, 0.7f, 1.3f});
  std::mt19937 random(seed);
  std::uniform_real_distribution<float> unit(0.f, 1.f);
  const float top = type == VoxelType::kUint8 ? 255.f : type == VoxelType::kUint16 ? 65535.f : 2.f;
  for (int z = 0; z < dims.z; ++z)
    for (int y = 0; y < dims.y; ++y)
      for (int x = 0; x < dims.x; ++x) {
        const float u = unit(random);
        // Empty space in one corner, as in a bag.
        const float value = x + y < dims.x / 2 ? 0.f : (u < 0.3f ? 0.f : std::floor(unit(random) * top));
        v.setRaw(x, y, z, value);
        if (type == VoxelType::kFloat32) {
          const float special = unit(random);
          float* voxel = &v.voxels<float>()[v.index(x, y, z)];
          if (special < 0.01f) *voxel = kNaN;
          else if (special < 0.02f) *voxel = kInf;
          else if (special < 0.03f) *voxel = -kInf;
          else if (special < 0.05f) *voxel = -0.f;
          else if (special < 0.5f) *voxel = unit(random) * top;
        }
      }
  v.setValueRange(0.f, top);
  return v;
}

std::vector<Volume> mixedVolumes() {
  std::vector<Volume> out;
  unsigned seed = 11;
  for (VoxelType type : {VoxelType::kUint8, VoxelType::kUint16, VoxelType::kFloat32}) {
    out.push_back(mixedVolume(type, Vec3i{37, 29, 23}, seed++));
    out.push_back(mixedVolume(type, Vec3i{1, 5, 9}, seed++));   // one voxel wide
    out.push_back(mixedVolume(type, Vec3i{19, 17, 1}, seed++));  // one plane
  }
  return out;
}

std::string describe(const Volume& v) {
  return std::string(voxelTypeName(v.type())) + " " + std::to_string(v.dims().x) + "x" + std::to_string(v.dims().y) +
         "x" + std::to_string(v.dims().z);
}

template <typename T>
bool sameBytes(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

TEST(VolumeTables, EveryThreadCountGivesTheOneThreadTables) {
  for (const Volume& v : mixedVolumes()) {
    SCOPED_TRACE(describe(v));
    const BrickRanges ranges = computeBrickRanges(v, BrickRanges::kDefaultBrickVoxels, 1);
    const CellMaxima cells = computeCellMaxima(v, 1);
    const std::vector<PackedNormal> normals = computeUnitNormals(v, 1);
    std::vector<std::vector<std::uint8_t>> distances;
    const std::vector<int> levels{1, 40, 128, 250};
    for (int level : levels) distances.push_back(clearCellDistances(cells, level, 1));
    for (int threads : {2, 3, 5, 64}) {
      SCOPED_TRACE(threads);
      const BrickRanges r = computeBrickRanges(v, BrickRanges::kDefaultBrickVoxels, threads);
      EXPECT_TRUE(sameBytes(r.minValue, ranges.minValue));
      EXPECT_TRUE(sameBytes(r.maxValue, ranges.maxValue));
      const CellMaxima c = computeCellMaxima(v, threads);
      EXPECT_TRUE(sameBytes(c.levels, cells.levels));
      for (std::size_t i = 0; i < levels.size(); ++i) {
        EXPECT_TRUE(sameBytes(clearCellDistances(cells, levels[i], threads), distances[i])) << "level " << levels[i];
      }
      const std::vector<PackedNormal> n = computeUnitNormals(v, threads);
      ASSERT_EQ(n.size(), normals.size());
      EXPECT_EQ(std::memcmp(n.data(), normals.data(), n.size() * sizeof(PackedNormal)), 0);
    }
  }
}

// The range of the brick's voxels and those within two voxels of it, one voxel at a time (NaN passed over).
std::pair<float, float> brickRangeBruteForce(const Volume& v, int brick, int bx, int by, int bz) {
  const Vec3i d = v.dims();
  float lo = kInf, hi = -kInf;
  for (int z = std::max(bz * brick - 2, 0); z < std::min((bz + 1) * brick + 2, d.z); ++z)
    for (int y = std::max(by * brick - 2, 0); y < std::min((by + 1) * brick + 2, d.y); ++y)
      for (int x = std::max(bx * brick - 2, 0); x < std::min((bx + 1) * brick + 2, d.x); ++x) {
        const float raw = v.rawAt(x, y, z);
        lo = std::min(lo, raw);
        hi = std::max(hi, raw);
      }
  const float scale = 1.f / (v.valueMax() - v.valueMin());
  const float offset = -v.valueMin() * scale;
  return {lo * scale + offset, hi * scale + offset};
}

TEST(VolumeTables, APassSplitsByItsOwnChoiceOnlyWhereEachThreadHasItsShareOfVoxels) {
  const auto hardware = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  // A 128^3 bag is built on one thread however many cores there are.
  EXPECT_EQ(passThreads(0, 128, std::int64_t{128} * 128 * 128, kVoxelsPerPassWorker), 1);
  // A bigger one takes a thread per share, at most one per hardware thread and per item.
  const std::int64_t shares = 3;
  EXPECT_EQ(passThreads(0, 512, shares * kVoxelsPerPassWorker, kVoxelsPerPassWorker), std::min<int>(hardware, shares));
  EXPECT_EQ(passThreads(0, 512, shares * kVoxelsPerPassWorker + 1, kVoxelsPerPassWorker),
            std::min<int>(hardware, shares + 1));
  EXPECT_EQ(passThreads(0, 2, 1000 * kVoxelsPerPassWorker, kVoxelsPerPassWorker), std::min(hardware, 2));
  // Threads asked for are given (tests and benches), within the items.
  EXPECT_EQ(passThreads(3, 128, 1, kVoxelsPerPassWorker), 3);
  EXPECT_EQ(passThreads(5, 2, 1, kVoxelsPerPassWorker), 2);
  EXPECT_EQ(passThreads(0, 0, 0, kVoxelsPerPassWorker), 1);
}

TEST(VolumeTables, BrickRangesAreTheScanOfEachBrickAndItsBorder) {
  for (const Volume& v : mixedVolumes()) {
    SCOPED_TRACE(describe(v));
    for (int brick : {4, 8}) {
      const BrickRanges r = computeBrickRanges(v, brick);
      for (int bz = 0; bz < r.bricks.z; ++bz)
        for (int by = 0; by < r.bricks.y; ++by)
          for (int bx = 0; bx < r.bricks.x; ++bx) {
            const auto [lo, hi] = brickRangeBruteForce(v, brick, bx, by, bz);
            const std::size_t i = (static_cast<std::size_t>(bz) * r.bricks.y + by) * r.bricks.x + bx;
            ASSERT_EQ(r.minValue[i], lo) << "brick " << bx << " " << by << " " << bz;
            ASSERT_EQ(r.maxValue[i], hi) << "brick " << bx << " " << by << " " << bz;
          }
    }
  }
}

TEST(VolumeTables, ValueRangeIsTheLeastAndGreatestFiniteValue) {
  for (Volume v : mixedVolumes()) {
    SCOPED_TRACE(describe(v));
    float lo = kInf, hi = -kInf;
    for (int z = 0; z < v.dims().z; ++z)
      for (int y = 0; y < v.dims().y; ++y)
        for (int x = 0; x < v.dims().x; ++x) {
          const float raw = v.rawAt(x, y, z);
          if (!std::isfinite(raw)) continue;
          lo = std::min(lo, raw);
          hi = std::max(hi, raw);
        }
    v.computeValueRange();
    EXPECT_EQ(v.valueMin(), lo);
    EXPECT_EQ(v.valueMax(), hi);
  }
}

TEST(VolumeTables, HistogramCountsEveryFiniteVoxelInItsBin) {
  for (const Volume& v : mixedVolumes()) {
    SCOPED_TRACE(describe(v));
    for (int binCount : {1, 7, 256}) {
      std::vector<std::uint64_t> expected(static_cast<std::size_t>(binCount), 0);
      const double lo = v.valueMin();
      const double scale = binCount / (static_cast<double>(v.valueMax()) - lo);
      for (int z = 0; z < v.dims().z; ++z)
        for (int y = 0; y < v.dims().y; ++y)
          for (int x = 0; x < v.dims().x; ++x) {
            const float raw = v.rawAt(x, y, z);
            if (!std::isfinite(raw)) continue;
            ++expected[static_cast<std::size_t>(std::clamp((raw - lo) * scale, 0.0, binCount - 1.0))];
          }
      EXPECT_EQ(volumeHistogram(v, binCount), expected) << binCount << " bins";
    }
  }
}

// A small view of the whole demo bag, shaded or not: the frames whose tables the PrepareTables tests follow.
RenderView demoTablesView(const LoadedVolume& volume, bool shading) {
  RenderView view;
  view.width = 96;
  view.height = 72;
  view.camera.center = volume.volume.extentMm() * 0.5f;
  view.camera.eye = view.camera.center + Vec3f{0.f, -2.f, 0.5f} * length(volume.volume.extentMm());
  view.shading.enabled = shading ? 1 : 0;
  return view;
}

// The CPU backend builds a frame's tables when asked ahead of the frame (a bag loaded before its screener asks): the
// normals when the frame shades, the distances of its transfer function's level, and the frame then renders the
// same image; without shading no normals.
TEST(PrepareTables, TheCpuBuildsWhatItsFirstFrameWouldBuild) {
  const auto cpu = makeCpuBackend(2);
  for (const bool shading : {false, true}) {
    const LoadedVolume volume("demo", makeDemoBag(48));
    const RenderView view = demoTablesView(volume, shading);
    const PreparedFrame frame = prepareFrame(volume.volume, &volume.ranges, view);
    const int level = clearCellLevel(frame.params.transferFunction.visibleFrom);
    ASSERT_FALSE(volume.clearDistancesBuilt(level));
    ASSERT_FALSE(volume.unitNormalsBuilt());
    ImageRgba8 fresh;
    {
      const LoadedVolume other("demo", makeDemoBag(48));
      cpu->render(other, frame, fresh);
    }
    cpu->prepareTables(volume, frame);
    EXPECT_TRUE(volume.clearDistancesBuilt(level));
    EXPECT_EQ(volume.unitNormalsBuilt(), shading);
    ImageRgba8 image;
    cpu->render(volume, frame, image);
    EXPECT_TRUE(image.pixels == fresh.pixels) << (shading ? "shaded" : "unshaded");
  }
}

// A frame that does not wait for the tables (a session's interactive frame) renders with those built already and
// builds none: on a volume just loaded, bricks and central differences (the image of a backend without precomputed
// normals); once a frame that waits has built them, the tables' image.
TEST(PrepareTables, AFrameThatDoesNotWaitBuildsNoneAndUsesThoseBuilt) {
  const auto cpu = makeCpuBackend(2);
  const auto central = makeCpuBackend(2, GradientMode::kCentralDifferences);
  const LoadedVolume volume("demo", makeDemoBag(48));
  const RenderView view = demoTablesView(volume, true);
  const PreparedFrame waiting = prepareFrame(volume.volume, &volume.ranges, view);
  PreparedFrame quick = prepareFrame(volume.volume, &volume.ranges, view);
  quick.waitsForTables = false;
  const int level = clearCellLevel(waiting.params.transferFunction.visibleFrom);

  ImageRgba8 early;
  cpu->render(volume, quick, early);
  EXPECT_FALSE(volume.clearDistancesBuilt(level));
  EXPECT_FALSE(volume.unitNormalsBuilt());
  ImageRgba8 byDifferences;
  {
    const LoadedVolume other("demo", makeDemoBag(48));
    central->render(other, waiting, byDifferences);
  }
  EXPECT_TRUE(early.pixels == byDifferences.pixels) << "without tables: central differences, bricks";

  ImageRgba8 settled;
  cpu->render(volume, waiting, settled);
  EXPECT_TRUE(volume.clearDistancesBuilt(level));
  EXPECT_TRUE(volume.unitNormalsBuilt());
  EXPECT_FALSE(settled.pixels == early.pixels) << "the normals shade otherwise than the differences";
  ImageRgba8 later;
  cpu->render(volume, quick, later);
  EXPECT_TRUE(later.pixels == settled.pixels) << "with the tables built, the frame that does not wait uses them";
}

TEST(TableMemory, TablesBuiltInTheMemoryOfAVolumeThatIsGoneAreTheFreshOnes) {
  releaseSpareTables<std::uint8_t>();
  releaseSpareTables<PackedNormal>();
  ASSERT_EQ(spareTableBytes(), 0u);
  // Tables large enough to be kept (kMinSpareTableBytes), of two volumes of one size.
  const Vec3i dims{256, 256, 256};
  // Bytes of a simple generator, runs of zeros among them (filled directly: 16 M voxels).
  auto bytesVolume = [&](std::uint32_t seed) {
    Volume v(VoxelType::kUint8, dims, Vec3f{1.f, 1.f, 1.f});
    std::uint8_t* p = v.voxels<std::uint8_t>();
    for (std::uint64_t i = 0; i < v.voxelCount(); ++i) {
      seed = seed * 1664525u + 1013904223u;
      p[i] = (seed >> 24) < 96 ? 0 : static_cast<std::uint8_t>(seed >> 16);
    }
    return v;
  };
  const Volume first = bytesVolume(21);
  const Volume second = bytesVolume(22);
  const int level = 100;
  const CellMaxima cells = computeCellMaxima(second);
  const std::vector<std::uint8_t> distances = clearCellDistances(cells, level);
  const std::vector<PackedNormal> normals = computeUnitNormals(second);
  ASSERT_EQ(spareTableBytes(), 0u);
  {
    LoadedVolume gone("first", first);
    (void)gone.clearDistances(level);
    (void)gone.unitNormals();
  }
  const std::size_t kept = spareTableBytes();
  EXPECT_EQ(kept, cells.levels.size() * 2 + normals.size() * sizeof(PackedNormal)) << "the tables were not kept";
  LoadedVolume next("second", second);
  EXPECT_TRUE(next.cellMaxima().levels == cells.levels);
  EXPECT_TRUE(*next.clearDistances(level) == distances);
  ASSERT_EQ(next.unitNormals().size(), normals.size());
  EXPECT_EQ(std::memcmp(next.unitNormals().data(), normals.data(), normals.size() * sizeof(PackedNormal)), 0);
  EXPECT_EQ(spareTableBytes(), 0u) << "the next volume's tables took memory of their own";
}

int releases = 0;
void countRelease(std::byte* data, std::size_t) noexcept {
  ++releases;
  delete[] data;
}

TEST(VoxelStorage, HandedOverBytesAreGivenBackOnceAndCopiesHaveTheirOwn) {
  releases = 0;
  {
    auto* bytes = new std::byte[24]();
    Volume handed(VoxelType::kUint8, Vec3i{2, 3, 4}, Vec3f{1, 1, 1}, {}, VoxelStorage::adopt(bytes, 24, countRelease));
    EXPECT_TRUE(handed.adoptedStorage());
    EXPECT_EQ(handed.bytes().data(), bytes);
    handed.setRaw(1, 2, 3, 7.f);
    Volume copy = handed;
    EXPECT_FALSE(copy.adoptedStorage());
    EXPECT_NE(copy.bytes().data(), bytes);
    copy.setRaw(1, 2, 3, 9.f);
    EXPECT_EQ(handed.rawAt(1, 2, 3), 7.f);
    EXPECT_EQ(copy.rawAt(1, 2, 3), 9.f);
    Volume moved = std::move(handed);
    EXPECT_EQ(moved.bytes().data(), bytes);
    EXPECT_EQ(releases, 0);
  }
  EXPECT_EQ(releases, 1);
  EXPECT_THROW(Volume(VoxelType::kUint16, Vec3i{2, 3, 4}, Vec3f{1, 1, 1}, {}, VoxelStorage(24)), std::invalid_argument);
  Volume own(VoxelType::kFloat32, Vec3i{3, 1, 2}, Vec3f{1, 1, 1});
  EXPECT_FALSE(own.adoptedStorage());
  EXPECT_TRUE(std::all_of(own.bytes().begin(), own.bytes().end(), [](std::byte b) { return b == std::byte{0}; }));
}

// The huge-page advice changes no byte: zeroed voxels stay zeroed, filled memory keeps its contents over an
// unaligned range, and null, small or empty ranges are let be; with the advice off the same.
TEST(HugePages, AdviceChangesNoContents) {
  for (const bool on : {true, false}) {
    setHugePageAdvice(on);
    const std::size_t bytes = (std::size_t{32} << 20) + 12345;
    const VoxelStorage zeroed(bytes);
    EXPECT_EQ(std::count(zeroed.data(), zeroed.data() + zeroed.size(), std::byte{0}), static_cast<std::ptrdiff_t>(bytes));
    std::vector<std::uint8_t> filled(bytes);
    for (std::size_t i = 0; i < filled.size(); ++i) filled[i] = static_cast<std::uint8_t>(i * 131u + 7u);
    const std::vector<std::uint8_t> before = filled;
    adviseHugePages(filled.data() + 3, filled.size() - 5);
    EXPECT_TRUE(filled == before);
    adviseHugePages(nullptr, bytes);
    adviseHugePages(filled.data(), 0);
    adviseHugePages(filled.data(), kMinHugePageAdviceBytes - 1);
    EXPECT_TRUE(filled == before);
    const std::vector<std::uint8_t> table = takeTableMemory<std::uint8_t>(bytes);
    EXPECT_EQ(table.size(), bytes);
  }
  setHugePageAdvice(true);
}

// Pages of this process resident in memory (/proc/self/statm), or -1 where the system does not say.
long residentPages() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (f == nullptr) return -1;
  long size = 0, resident = -1;
  if (std::fscanf(f, "%ld %ld", &size, &resident) != 2) resident = -1;
  std::fclose(f);
  return resident;
}

// Faulting memory in keeps what it holds, takes the pages in before the first write where the kernel can (new
// memory resident at once, and a table from takeTableMemory zeroed as before), and does nothing below its threshold
// or with the advice off.
TEST(HugePages, FaultingInChangesNoContentsAndTakesThePagesIn) {
  const std::size_t bytes = kMinParallelFaultBytes + (std::size_t{3} << 20) + 4321;
  std::vector<std::uint8_t> filled(bytes);
  for (std::size_t i = 0; i < filled.size(); ++i) filled[i] = static_cast<std::uint8_t>(i * 29u + 3u);
  const std::vector<std::uint8_t> before = filled;
  faultInMemory(filled.data() + 1, filled.size() - 2);
  faultInMemory(filled.data(), filled.size(), 1);
  faultInMemory(nullptr, bytes);
  EXPECT_TRUE(filled == before);

  const long page = sysconf(_SC_PAGESIZE);
  for (const bool on : {false, true}) {
    setHugePageAdvice(on);
    void* p = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    ASSERT_NE(p, MAP_FAILED);
    const long r0 = residentPages();
    faultInMemory(p, bytes, 4);
    const long r1 = residentPages();
    const bool kernelPopulates = madvise(p, static_cast<std::size_t>(page), 23 /* MADV_POPULATE_WRITE */) == 0;
    if (r0 >= 0 && kernelPopulates) {
      const long pages = static_cast<long>(bytes) / page;
      if (on) {
        EXPECT_GE(r1 - r0, pages - 2) << "faulted in " << r1 - r0 << " of " << pages << " pages";
      } else {
        EXPECT_LT(r1 - r0, pages / 2) << "faulted in with the advice off";
      }
    }
    const auto* bytesOf = static_cast<const unsigned char*>(p);
    EXPECT_EQ(std::count(bytesOf, bytesOf + bytes, 0), static_cast<std::ptrdiff_t>(bytes));
    munmap(p, bytes);
  }
  setHugePageAdvice(true);
  releaseSpareTables<std::uint8_t>();
  const std::vector<std::uint8_t> table = takeTableMemory<std::uint8_t>(bytes);
  EXPECT_EQ(std::count(table.begin(), table.end(), 0), static_cast<std::ptrdiff_t>(bytes));
}

}  // namespace
}  // namespace unveil

// Decoding in a child process with the real `unveil decode`: the same volumes as in-process loads (NRRD, MetaImage,
// a DICOM folder), confinement kept, limits hit (address space, deadline) answered as errors; a hostile stand-in
// decoder's replies refused before anything is allocated; never a child left unreaped.
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <fstream>
#include <memory>
#include <thread>

#include "../io/io_test_util.h"
#include "render/io/decode_process.h"
#include "render/io/volume_loader.h"

namespace unveil {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSpaceLimited = false;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kAddressSpaceLimited = false;
#else
constexpr bool kAddressSpaceLimited = true;
#endif
#else
constexpr bool kAddressSpaceLimited = true;
#endif

std::array<int, 3> dimsOf(const Volume& v) { return {v.dims().x, v.dims().y, v.dims().z}; }
std::array<float, 3> spacingOf(const Volume& v) { return {v.spacingMm().x, v.spacingMm().y, v.spacingMm().z}; }

DecodeSettings realDecoder() {
  DecodeSettings settings;
  settings.executable = UNVEIL_EXECUTABLE;
  return settings;
}

DecodeSettings hostileDecoder(std::vector<std::string> arguments) {
  DecodeSettings settings;
  settings.executable = UNVEIL_HOSTILE_DECODER;
  settings.arguments = std::move(arguments);
  return settings;
}

// No child of this process is left, running or as a zombie.
void expectNoChildren() {
  errno = 0;
  EXPECT_EQ(::waitpid(-1, nullptr, WNOHANG), -1);
  EXPECT_EQ(errno, ECHILD);
}

void expectSameVolume(const Volume& child, const Volume& local) {
  EXPECT_EQ(child.type(), local.type());
  EXPECT_EQ(dimsOf(child), dimsOf(local));
  EXPECT_EQ(spacingOf(child), spacingOf(local));
  EXPECT_EQ(child.valueMin(), local.valueMin());
  EXPECT_EQ(child.valueMax(), local.valueMax());
  EXPECT_EQ(child.name, local.name);
  EXPECT_EQ(child.provenance.format, local.provenance.format);
  EXPECT_EQ(child.provenance.source, local.provenance.source);
  EXPECT_EQ(child.provenance.originalType, local.provenance.originalType);
  EXPECT_EQ(child.provenance.metadata, local.provenance.metadata);
  ASSERT_EQ(child.memoryBytes(), local.memoryBytes());
  EXPECT_TRUE(std::equal(child.bytes().begin(), child.bytes().end(), local.bytes().begin())) << "voxels differ";
}

void expectSameThroughTheChild(const fs::path& path, const LoadOptions& options) {
  const Volume local = loadVolume(path, options);
  const Volume child = decodeInChildProcess(path, options, realDecoder());
  expectSameVolume(child, local);
  expectNoChildren();
}

TEST(DecodeProcess, NrrdThroughTheChildIsTheInProcessVolume) {
  const fs::path tooth = test::sharedData("ct/vtk-js-datasets/tooth.nrrd");
  LoadOptions options;
  options.confineTo = tooth.parent_path();
  expectSameThroughTheChild(tooth, options);
}

TEST(DecodeProcess, MetaImageThroughTheChildIsTheInProcessVolume) {
  test::ScratchDir dir;
  // int16 samples, which the loader turns into float32 with its own value range.
  std::vector<std::int16_t> samples(20 * 12 * 7);
  for (std::size_t i = 0; i < samples.size(); ++i) samples[i] = static_cast<std::int16_t>(i * 37 % 3001 - 1000);
  test::writeText(dir / "scan.mhd",
                  "ObjectType = Image\nNDims = 3\nDimSize = 20 12 7\nElementSpacing = 0.5 0.75 2\n"
                  "ElementType = MET_SHORT\nElementDataFile = scan.raw\n");
  test::writeBytes(dir / "scan.raw", samples.data(), samples.size() * sizeof(std::int16_t));
  LoadOptions options;
  options.confineTo = dir.path();
  expectSameThroughTheChild(dir / "scan.mhd", options);
}

TEST(DecodeProcess, DicomFolderThroughTheChildIsTheInProcessVolume) {
  const fs::path series = test::sharedData("ct/lung_ct_cptac-lscc_C3N-00247");
  LoadOptions options;
  options.confineTo = series.parent_path();
  expectSameThroughTheChild(series, options);
}

TEST(DecodeProcess, FileErrorsAreTheLoadersOwn) {
  test::ScratchDir dir;
  test::writeText(dir / "broken.nrrd", "NRRD0004\nsizes: banana\n\n");
  LoadOptions options;
  options.confineTo = dir.path();
  std::string local;
  try {
    loadVolume(dir / "broken.nrrd", options);
  } catch (const VolumeError& e) {
    local = e.what();
  }
  ASSERT_FALSE(local.empty());
  test::expectVolumeError([&] { decodeInChildProcess(dir / "broken.nrrd", options, realDecoder()); }, {local});
  expectNoChildren();
}

// The child checks confinement again: a detached data file that links out of the folder is refused there too.
TEST(DecodeProcess, ConfinementHoldsInTheChild) {
  test::ScratchDir outside;
  test::ScratchDir data;
  const std::vector<std::uint8_t> voxels(8 * 8 * 8, 7);
  test::writeBytes(outside / "secret.raw", voxels);
  fs::create_symlink(outside / "secret.raw", data / "secret.raw");
  test::writeText(data / "leak.nhdr",
                  "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 8 8 8\nencoding: raw\ndata file: secret.raw\n");
  LoadOptions options;
  options.confineTo = data.path();
  test::expectVolumeError([&] { decodeInChildProcess(data / "leak.nhdr", options, realDecoder()); },
                          {"leak.nhdr"});
  options.confineTo = outside.path();
  // Confined to the other folder, the header itself is out of bounds.
  test::expectVolumeError([&] { decodeInChildProcess(data / "leak.nhdr", options, realDecoder()); },
                          {"leak.nhdr"});
  expectNoChildren();
}

// A volume within the load's limits that the child's address space cannot hold: the allocation fails there, and
// the server gets an error naming the address space limit.
TEST(DecodeProcess, VolumeBeyondTheAddressSpaceIsAnErrorNamingTheLimit) {
  if (!kAddressSpaceLimited) GTEST_SKIP() << "sanitizer builds decode without RLIMIT_AS";
  test::ScratchDir dir;
  const std::uint64_t edge = 320;  // 32 MiB of uint8
  std::vector<std::uint8_t> voxels(edge * edge * edge, 3);
  const std::string header = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 320 320 320\nencoding: raw\n\n";
  std::vector<std::uint8_t> file(header.begin(), header.end());
  file.insert(file.end(), voxels.begin(), voxels.end());
  test::writeBytes(dir / "big.nrrd", file);
  LoadOptions options;
  options.confineTo = dir.path();
  options.limits.maxBytes = 48ull << 20;  // the volume fits the limit...
  DecodeSettings settings = realDecoder();
  settings.addressSpaceMarginBytes = 0;  // ...but the program alone takes more address space than that
  test::expectVolumeError([&] { decodeInChildProcess(dir / "big.nrrd", options, settings); },
                          {"big.nrrd", "address space"});
  expectNoChildren();
  // With the default margin the same file decodes.
  EXPECT_EQ(dimsOf(decodeInChildProcess(dir / "big.nrrd", options, realDecoder())), (std::array<int, 3>{320, 320, 320}));
  expectNoChildren();
}

TEST(DecodeProcess, DecodePastItsDeadlineIsKilled) {
  const fs::path tooth = test::sharedData("ct/vtk-js-datasets/tooth.nrrd");
  DecodeSettings settings = realDecoder();
  settings.deadline = 1ms;
  test::expectVolumeError([&] { decodeInChildProcess(tooth, {}, settings); },
                          {"tooth.nrrd", "did not finish within 1 ms"});
  expectNoChildren();
}

TEST(DecodeProcess, HangingDecoderIsKilledAtTheDeadline) {
  DecodeSettings settings = hostileDecoder({"hang"});
  settings.deadline = 200ms;
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", {}, settings); },
                          {"input.nrrd", "did not finish within 200 ms"});
  expectNoChildren();
}

// The server's shutdown: a decode in progress is stopped at once (its child killed and reaped, before the
// deadline), and one asked for afterwards never starts; neither is a VolumeError (the file is not at fault).
TEST(DecodeProcess, CancelledDecodeKillsItsChildAtOnceAndLaterOnesNeverStart) {
  DecodeSettings settings = hostileDecoder({"hang"});
  settings.deadline = 30s;  // a decode that is not stopped ends here, as a VolumeError
  auto cancellation = std::make_shared<DecodeCancellation>();
  settings.cancellation = cancellation;
  EXPECT_FALSE(cancellation->cancelled());
  std::thread canceller([&] {
    std::this_thread::sleep_for(300ms);
    cancellation->cancel();
  });
  bool cancelled = false;
  try {
    decodeInChildProcess("input.nrrd", {}, settings);
  } catch (const DecodeCancelled& e) {
    cancelled = std::string(e.what()).find("input.nrrd") != std::string::npos;
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a cancellation: " << e.what();
  }
  canceller.join();
  EXPECT_TRUE(cancelled);
  expectNoChildren();
  EXPECT_TRUE(cancellation->cancelled());
  DecodeSettings valid = hostileDecoder({"valid"});
  valid.cancellation = cancellation;
  EXPECT_THROW(decodeInChildProcess("input.nrrd", {}, valid), DecodeCancelled);
  DecodeSettings real = realDecoder();
  real.cancellation = cancellation;
  EXPECT_THROW(decodeInChildProcess(test::sharedData("ct/vtk-js-datasets/tooth.nrrd"), {}, real), DecodeCancelled);
  real.inProcess = true;
  EXPECT_THROW(decodeVolume(test::sharedData("ct/vtk-js-datasets/tooth.nrrd"), {}, real), DecodeCancelled);
  expectNoChildren();
}

TEST(DecodeProcess, CrashingDecoderIsAnErrorNamingTheSignal) {
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", {}, hostileDecoder({"crash"})); },
                          {"input.nrrd", "signal 6 (SIGABRT)"});
  expectNoChildren();
}

TEST(DecodeProcess, HugeSizesAreRefusedBeforeAllocation) {
  LoadOptions options;
  bool reserved = false;
  options.reserveMemory = [&](std::uint64_t) { return reserved = true; };
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", options, hostileDecoder({"huge"})); },
                          {"input.nrrd", "the decoder's reply is refused"});
  EXPECT_FALSE(reserved) << "memory was asked for";
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", options, hostileDecoder({"lying-size"})); },
                          {"input.nrrd", "claims 1099511627776 voxel bytes for a volume of 4096"});
  EXPECT_FALSE(reserved) << "memory was asked for";
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", options, hostileDecoder({"short-memory"})); },
                          {"input.nrrd", "voxel memory holds 2048 bytes, not the 4096"});
  EXPECT_FALSE(reserved) << "memory was asked for";
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", options, hostileDecoder({"many-pairs"})); },
                          {"input.nrrd", "malformed", "4294967295 metadata pairs"});
  EXPECT_FALSE(reserved) << "memory was asked for";
  // A memory budget below the claimed volume refuses it as a loader would.
  options.memoryBudgetBytes = 1000;
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", options, hostileDecoder({"valid"})); },
                          {"input.nrrd", "1000 bytes"});
  EXPECT_FALSE(reserved) << "memory was asked for";
  expectNoChildren();
}

TEST(DecodeProcess, ValidStandInReplyIsTakenAsItSays) {
  const Volume volume = decodeInChildProcess("input.nrrd", {}, hostileDecoder({"valid"}));
  EXPECT_EQ(dimsOf(volume), (std::array<int, 3>{16, 16, 16}));
  EXPECT_EQ(volume.voxels<std::uint8_t>()[4095], 0x7f);
  EXPECT_EQ(volume.name, "hostile");
  expectNoChildren();
}

TEST(DecodeProcess, TheVoxelsStayInTheChildsMemoryFileAndAreTheServersOwnToChange) {
  const fs::path tooth = test::sharedData("ct/vtk-js-datasets/tooth.nrrd");
  LoadOptions options;
  options.confineTo = tooth.parent_path();
  std::uint64_t reserved = 0;
  options.reserveMemory = [&](std::uint64_t bytes) {
    reserved += bytes;
    return true;
  };
  const Volume local = loadVolume(tooth, {});
  Volume child = decodeInChildProcess(tooth, options, realDecoder());
  EXPECT_TRUE(child.adoptedStorage()) << "the voxels were copied out of the memory file";
  EXPECT_EQ(reserved, local.memoryBytes()) << "the volume's memory is reserved once, as for a load in the process";
  expectSameVolume(child, local);
  // A private mapping: a change (a projected threat) is this volume's alone.
  const float first = local.rawAt(0, 0, 0);
  child.setRaw(0, 0, 0, first + 1.f);
  const Volume again = decodeInChildProcess(tooth, options, realDecoder());
  EXPECT_EQ(child.rawAt(0, 0, 0), first + 1.f);
  EXPECT_EQ(again.rawAt(0, 0, 0), first);
  expectSameVolume(Volume(child), child);
  expectNoChildren();
}

TEST(DecodeProcess, AMemoryFileThatCannotBeSealedIsReadOut) {
  const Volume sealed = decodeInChildProcess("input.nrrd", {}, hostileDecoder({"sealed"}));
  EXPECT_FALSE(sealed.adoptedStorage()) << "mapped a memory file that others may still change";
  const Volume valid = decodeInChildProcess("input.nrrd", {}, hostileDecoder({"valid"}));
  EXPECT_TRUE(valid.adoptedStorage());
  expectSameVolume(sealed, valid);
  expectNoChildren();
}

TEST(DecodeProcess, GarbageAndFloodsAreRefused) {
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", {}, hostileDecoder({"garbage"})); },
                          {"input.nrrd", "malformed"});
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", {}, hostileDecoder({"bad-range"})); },
                          {"input.nrrd", "refused", "value range"});
  LoadOptions options;
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", options, hostileDecoder({"flood"})); },
                          {"input.nrrd", "reply is longer than"});
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", options, hostileDecoder({"unknown-mode"})); },
                          {"input.nrrd", "exited with status 64"});
  expectNoChildren();
}

// A decoder that leaves a process behind holding the pipe: the server does not wait for it, and it is killed.
TEST(DecodeProcess, ProcessesTheDecoderStartsAreKilled) {
  test::ScratchDir dir;
  const fs::path pidFile = dir / "orphan.pid";
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", {}, hostileDecoder({"orphan", pidFile})); },
                          {"input.nrrd", "without a reply"});
  expectNoChildren();
  pid_t orphan = 0;
  std::ifstream(pidFile) >> orphan;
  ASSERT_GT(orphan, 0);
  // Killed with the decoder's process group; its new parent reaps it.
  bool gone = false;
  for (int i = 0; i < 500 && !gone; ++i) {
    std::ifstream stat("/proc/" + std::to_string(orphan) + "/stat");
    std::string pid, name, state;
    gone = !(stat >> pid >> name >> state) || state == "Z" || state == "X";
    if (!gone) std::this_thread::sleep_for(10ms);
  }
  EXPECT_TRUE(gone) << "process " << orphan << " still runs";
}

TEST(DecodeProcess, MissingDecoderIsAnError) {
  DecodeSettings settings;
  settings.executable = "/nonexistent/unveil";
  test::expectVolumeError([&] { decodeInChildProcess("input.nrrd", {}, settings); }, {"input.nrrd"});
  expectNoChildren();
}

}  // namespace
}  // namespace unveil

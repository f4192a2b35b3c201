// Loading a volume file in a child process (`unveil decode`) under resource limits, and that child's side.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "render/io/volume_loader.h"
#include "render/volume/volume.h"

namespace unveil {

// Stops every decode that uses it, at once and for good (the server's shutdown): a decode child in progress is
// killed with its process group, and a decode asked for later does not start. One eventfd, readable from the
// cancel on, so that every waiting decode wakes.
class DecodeCancellation {
 public:
  DecodeCancellation();
  ~DecodeCancellation();
  DecodeCancellation(const DecodeCancellation&) = delete;
  DecodeCancellation& operator=(const DecodeCancellation&) = delete;
  void cancel();
  bool cancelled() const;
  int fd() const { return fd_; }

 private:
  int fd_ = -1;
};

// A decode stopped by its DecodeCancellation: says nothing about the file (callers must not reject it for this).
class DecodeCancelled : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// How the server decodes the files it is given (README of render/io, "Decoding in a child process").
struct DecodeSettings {
  static constexpr std::uint64_t kDefaultAddressSpaceMarginBytes = 1ull << 30;
  static constexpr int kDefaultCpuSeconds = 120;
  static constexpr std::chrono::milliseconds kDefaultDeadline{180'000};
  static constexpr int kDefaultMaxOpenFiles = 32;

  // Decode in the calling process (debugging: `serve --decode-in-process`); else in a child.
  bool inProcess = false;
  // The program to start and the arguments before the decode options: `unveil decode` by default, the running
  // executable itself (so that the child is the same build as the server).
  std::filesystem::path executable = "/proc/self/exe";
  std::vector<std::string> arguments{"decode"};
  // The child's address space (RLIMIT_AS): the load's memory (LoadOptions::memoryBudgetBytes, else
  // limits.maxBytes) plus this margin for the program, its libraries and the loader's small buffers.
  std::uint64_t addressSpaceMarginBytes = kDefaultAddressSpaceMarginBytes;
  // CPU time of the child (RLIMIT_CPU, seconds): SIGXCPU at this, SIGKILL a second later.
  int cpuSeconds = kDefaultCpuSeconds;
  // Wall-clock time from the start of the child to its reply; beyond it the child is killed.
  std::chrono::milliseconds deadline = kDefaultDeadline;
  // Descriptors the child may hold (RLIMIT_NOFILE): its reply pipe, the voxel memory, the files it reads.
  int maxOpenFiles = kDefaultMaxOpenFiles;
  // When set and cancelled, decodes throw DecodeCancelled instead of starting or going on. A decode in the
  // server itself (inProcess) is only kept from starting: once begun, it runs to its end.
  std::shared_ptr<const DecodeCancellation> cancellation;
};

// Loads `path` as loadVolume(path, options) would, in a child process started from settings.executable. The child
// gets the options, sets its own limits and confinement before it reads anything, and hands back the volume's
// description through a pipe and its voxels through a memory file. Every failure (the file's own errors, a
// crash, the deadline, a limit hit, a malformed reply) is a VolumeError naming `path` and the reason; the child
// is always reaped (and killed with its process group when it overstays). Every size in the reply is checked
// against options before anything is allocated; the voxels are allocated through the same path a loader uses
// (options.memoryBudgetBytes, options.reserveMemory). Cancelled (settings.cancellation), it kills the child and
// throws DecodeCancelled.
Volume decodeInChildProcess(const std::filesystem::path& path, const LoadOptions& options,
                            const DecodeSettings& settings);

// Either decodeInChildProcess or loadVolume, as settings.inProcess says.
Volume decodeVolume(const std::filesystem::path& path, const LoadOptions& options, const DecodeSettings& settings);

// The child's side: what `unveil decode` is told on its command line.
struct DecodeChildRequest {
  std::filesystem::path input;
  LoadOptions options;           // limits, expansion ratio, header size, grid, confinement, budget
  int replyFd = -1;              // the pipe to the server
  int voxelFd = -1;              // the memory file the voxels are written into
  std::uint64_t addressSpaceBytes = 0;  // 0: no RLIMIT_AS (sanitizer builds reserve terabytes of shadow memory)
  int cpuSeconds = DecodeSettings::kDefaultCpuSeconds;
  int maxOpenFiles = DecodeSettings::kDefaultMaxOpenFiles;
};

// Closes every other descriptor, sets the limits, leaves the network and restricts file access (as far as the
// kernel allows), loads the input and writes the reply. Returns the process exit code.
int runDecodeChild(const DecodeChildRequest& request);

// Reads what decodeChildArguments wrote (the arguments after `unveil decode`); throws std::invalid_argument.
DecodeChildRequest parseDecodeChildArguments(const std::vector<std::string>& args);

// The decode options as command-line arguments (what decodeInChildProcess passes, what `unveil decode` reads).
std::vector<std::string> decodeChildArguments(const std::filesystem::path& input, const LoadOptions& options,
                                              std::uint64_t addressSpaceBytes, const DecodeSettings& settings);

}  // namespace unveil

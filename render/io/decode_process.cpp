// Decoding in a child process: the server's side (spawn, deadline, reaping, the reply checked before anything is
// allocated) and the child's (limits, no network, read access to its input only, the reply).
#include "render/io/decode_process.h"

#include <fcntl.h>
#include <linux/landlock.h>
#include <malloc.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <spawn.h>
#include <sys/eventfd.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>
#include <new>
#include <optional>
#include <span>
#include <stdexcept>
#include <string_view>

#include "render/io/io_common.h"

extern char** environ;

namespace unveil {

namespace fs = std::filesystem;

namespace {

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitizerReservesAddressSpace = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(memory_sanitizer) || __has_feature(thread_sanitizer)
constexpr bool kSanitizerReservesAddressSpace = true;
#else
constexpr bool kSanitizerReservesAddressSpace = false;
#endif
#else
constexpr bool kSanitizerReservesAddressSpace = false;
#endif

// The reply: a magic, a status, then either an error message or the volume's description (its voxels are in the
// memory file). Native byte order: both ends are the same build on the same machine.
constexpr char kReplyMagic[8] = {'U', 'N', 'V', 'D', 'E', 'C', '0', '1'};
constexpr std::uint32_t kStatusOk = 0;
constexpr std::uint32_t kStatusError = 1;
constexpr std::uint32_t kStatusMemoryError = 2;  // the load's memory budget refused it (VolumeMemoryError)
// An error message longer than this is cut; a longer one in a reply is refused.
constexpr std::size_t kMaxErrorBytes = 16 * 1024;
// Metadata pairs a reply may carry (the loaders keep far fewer: header limits bound them).
constexpr std::uint32_t kMaxMetadataPairs = 65'536;
// The descriptors the child finds its pipe and memory file on.
constexpr int kChildReplyFd = 3;
constexpr int kChildVoxelFd = 4;
// Exit codes of the child beside 0 (a reply was written, success or error).
constexpr int kExitNoReply = 3;
constexpr int kExitBadRequest = 2;

// The most reply bytes the server reads: the description's strings are bounded by the loaders' header limits.
std::size_t maxReplyBytes(const LoadOptions& options) { return 2 * options.maxHeaderBytes + (1u << 20); }

class ReplyWriter {
 public:
  template <typename T>
  void put(const T& value) {
    const auto* p = reinterpret_cast<const char*>(&value);
    bytes_.append(p, sizeof(T));
  }
  void putString(std::string_view text) {
    put(static_cast<std::uint32_t>(text.size()));
    bytes_.append(text);
  }
  void putMagic() { bytes_.append(kReplyMagic, sizeof kReplyMagic); }
  const std::string& bytes() const { return bytes_; }

 private:
  std::string bytes_;
};

// Reads the reply, refusing any field that reaches past its end.
class ReplyReader {
 public:
  explicit ReplyReader(std::string_view bytes) : bytes_(bytes) {}
  template <typename T>
  T get() {
    need(sizeof(T));
    T value;
    std::memcpy(&value, bytes_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return value;
  }
  std::string getString(std::size_t maxBytes) {
    const auto size = get<std::uint32_t>();
    if (size > maxBytes) throw std::runtime_error("a string of " + std::to_string(size) + " bytes");
    need(size);
    std::string text(bytes_.substr(at_, size));
    at_ += size;
    return text;
  }
  bool atEnd() const { return at_ == bytes_.size(); }
  std::size_t remaining() const { return bytes_.size() - at_; }

 private:
  void need(std::size_t count) {
    if (count > bytes_.size() - at_) throw std::runtime_error("it ends inside a field");
  }
  std::string_view bytes_;
  std::size_t at_ = 0;
};

bool writeAll(int fd, const char* data, std::size_t size) {
  while (size > 0) {
    const ssize_t n = ::write(fd, data, size);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    data += n;
    size -= static_cast<std::size_t>(n);
  }
  return true;
}

std::string errnoText(const char* what) { return std::string(what) + ": " + std::strerror(errno); }

std::string signalName(int signal) {
  const char* abbrev = sigabbrev_np(signal);
  return "signal " + std::to_string(signal) + (abbrev ? std::string(" (SIG") + abbrev + ")" : std::string());
}

// ---------------------------------------------------------------------------------------------------------------
// The server's side.

// The child process: killed with its process group and reaped whatever happens.
class Child {
 public:
  explicit Child(pid_t pid) : pid_(pid) {
    pidFd_ = static_cast<int>(::syscall(SYS_pidfd_open, pid, 0));
  }
  ~Child() {
    if (reaped_) return;
    killGroup();
    int status = 0;
    while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
    if (pidFd_ >= 0) ::close(pidFd_);
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  int pidFd() const { return pidFd_; }
  // Whether the child has exited (it is not reaped: its process id, and so its group's, stays taken).
  bool exited() {
    siginfo_t info{};
    if (::waitid(P_PID, static_cast<id_t>(pid_), &info, WEXITED | WNOHANG | WNOWAIT) != 0) return false;
    return info.si_pid == pid_;
  }
  // Kills whatever the child may have started too: it leads its own process group.
  void killGroup() { ::kill(-pid_, SIGKILL); }
  int reap() {
    killGroup();
    int status = 0;
    while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
    reaped_ = true;
    if (pidFd_ >= 0) ::close(pidFd_);
    pidFd_ = -1;
    return status;
  }

 private:
  pid_t pid_;
  int pidFd_ = -1;
  bool reaped_ = false;
};

class Descriptor {
 public:
  explicit Descriptor(int fd = -1) : fd_(fd) {}
  ~Descriptor() { reset(); }
  Descriptor(const Descriptor&) = delete;
  Descriptor& operator=(const Descriptor&) = delete;
  int get() const { return fd_; }
  void reset(int fd = -1) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = fd;
  }

 private:
  int fd_;
};

// A descriptor at or above `floor`, close-on-exec, so that the child's dup2 onto 3 and 4 never meets itself.
int raisedDescriptor(int fd, int floor) {
  if (fd >= floor) return fd;
  const int raised = ::fcntl(fd, F_DUPFD_CLOEXEC, floor);
  ::close(fd);
  return raised;
}

[[noreturn]] void fail(const fs::path& path, const std::string& reason) { detail::throwVolumeError(path, reason); }

// How voxels in a mapping of the memory file are given back.
void unmapVoxels(std::byte* data, std::size_t bytes) noexcept { ::munmap(data, bytes); }

// `cancel`: checked between the chunks of voxels copied out of the child's memory file (a large scan's take a
// while).
Volume readReply(const fs::path& path, const LoadOptions& options, const std::string& reply, int voxelFd,
                 const DecodeCancellation* cancel) {
  ReplyReader in(reply);
  std::uint32_t status = 0;
  try {
    const auto magic = in.get<std::array<char, sizeof kReplyMagic>>();
    if (std::memcmp(magic.data(), kReplyMagic, sizeof kReplyMagic) != 0) throw std::runtime_error("no magic");
    status = in.get<std::uint32_t>();
    if (status == kStatusError || status == kStatusMemoryError) {
      std::string message = in.getString(kMaxErrorBytes);
      if (!in.atEnd()) throw std::runtime_error("bytes after the error");
      // The child's message names the input as the loader does; it is passed on as it is.
      if (status == kStatusMemoryError) throw VolumeMemoryError(message);
      throw VolumeError(message);
    }
    if (status != kStatusOk) throw std::runtime_error("status " + std::to_string(status));
  } catch (const std::runtime_error& e) {
    if (dynamic_cast<const VolumeError*>(&e) != nullptr) throw;
    fail(path, std::string("the decoder's reply is malformed: ") + e.what());
  }
  std::uint32_t typeCode = 0;
  Vec3i dims{};
  Vec3f spacing{};
  float lo = 0, hi = 0;
  std::uint64_t voxelBytes = 0;
  std::string name, format, source, originalType;
  std::vector<std::pair<std::string, std::string>> metadata;
  try {
    typeCode = in.get<std::uint32_t>();
    dims = Vec3i{in.get<std::int32_t>(), in.get<std::int32_t>(), in.get<std::int32_t>()};
    spacing = Vec3f{in.get<float>(), in.get<float>(), in.get<float>()};
    lo = in.get<float>();
    hi = in.get<float>();
    voxelBytes = in.get<std::uint64_t>();
    const std::size_t maxText = options.maxHeaderBytes;
    name = in.getString(maxText);
    format = in.getString(maxText);
    source = in.getString(maxText);
    originalType = in.getString(maxText);
    const auto pairs = in.get<std::uint32_t>();
    // Each pair takes at least its two length fields: a count beyond what is left is refused before reserving.
    if (pairs > kMaxMetadataPairs || pairs > in.remaining() / 8) {
      throw std::runtime_error(std::to_string(pairs) + " metadata pairs");
    }
    metadata.reserve(pairs);
    for (std::uint32_t i = 0; i < pairs; ++i) {
      std::string key = in.getString(maxText);
      std::string value = in.getString(maxText);
      metadata.emplace_back(std::move(key), std::move(value));
    }
    if (!in.atEnd()) throw std::runtime_error(std::to_string(in.remaining()) + " bytes after the description");
  } catch (const std::runtime_error& e) {
    fail(path, std::string("the decoder's reply is malformed: ") + e.what());
  }
  if (typeCode > static_cast<std::uint32_t>(VoxelType::kFloat32)) {
    fail(path, "the decoder's reply names voxel type " + std::to_string(typeCode));
  }
  const auto type = static_cast<VoxelType>(typeCode);
  // The sizes the child claims are checked as a loader checks a header's, before anything is allocated.
  std::uint64_t expected = 0;
  try {
    expected = detail::checkedLoadBytes(path, type, dims, options);
  } catch (const VolumeError& e) {
    fail(path, std::string("the decoder's reply is refused: ") + e.what());
  }
  if (voxelBytes != expected) {
    fail(path, "the decoder's reply claims " + std::to_string(voxelBytes) + " voxel bytes for a volume of " +
                   std::to_string(expected));
  }
  // The child is gone; sealed, the memory file can no longer be shrunk, grown or written by anyone (a process the
  // child might have left behind with it included), so its size is checked once and for good, and it can be
  // mapped: the voxels stay where the child decoded them, no copy. Where it cannot be sealed (a writable mapping
  // of it survives somewhere), the voxels are read out of it instead, as they are.
  const bool sealed =
      ::fcntl(voxelFd, F_ADD_SEALS, F_SEAL_SHRINK | F_SEAL_GROW | F_SEAL_WRITE | F_SEAL_SEAL) == 0;
  struct stat info {};
  if (::fstat(voxelFd, &info) != 0 || static_cast<std::uint64_t>(info.st_size) != expected) {
    fail(path, "the decoder's voxel memory holds " + std::to_string(info.st_size) + " bytes, not the " +
                   std::to_string(expected) + " its reply claims");
  }
  bool mapped = false;
  LoadOptions allocation = options;
  if (sealed) {
    allocation.allocateVoxels = [&](std::uint64_t bytes) {
      // Private: what the server changes in the volume (a projected threat) is its own copy of those pages.
      void* at = ::mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE, voxelFd, 0);
      if (at == MAP_FAILED) return options.allocateVoxels ? options.allocateVoxels(bytes) : VoxelStorage(bytes);
      mapped = true;
      return VoxelStorage::adopt(static_cast<std::byte*>(at), bytes, unmapVoxels);
    };
  }
  Volume volume;
  try {
    volume = detail::allocateVolume(path, type, dims, spacing, allocation);
    volume.setValueRange(lo, hi);
  } catch (const VolumeError& e) {
    std::string message = e.what();
    // A spacing or range that a loader could not have produced is the decoder's fault; memory refusals are not.
    if (message.rfind(path.string(), 0) != 0) message = path.string() + ": the decoder's reply is refused: " + message;
    if (dynamic_cast<const VolumeMemoryError*>(&e) != nullptr) throw VolumeMemoryError(message);
    throw VolumeError(message);
  }
  const std::span<std::byte> bytes = volume.bytes();
  std::uint64_t done = mapped ? bytes.size() : 0;
  while (done < bytes.size()) {
    if (cancel != nullptr && cancel->cancelled()) {
      throw DecodeCancelled(path.string() + ": the decode was stopped (the server is shutting down)");
    }
    const std::size_t chunk = std::min<std::uint64_t>(bytes.size() - done, 64u << 20);
    const ssize_t n = ::pread(voxelFd, bytes.data() + done, chunk, static_cast<off_t>(done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) fail(path, "the decoder's voxel memory ends after " + std::to_string(done) + " bytes");
    done += static_cast<std::uint64_t>(n);
  }
  volume.name = std::move(name);
  volume.provenance.format = std::move(format);
  volume.provenance.source = std::move(source);
  volume.provenance.originalType = std::move(originalType);
  volume.provenance.metadata = std::move(metadata);
  return volume;
}

}  // namespace

std::vector<std::string> decodeChildArguments(const fs::path& input, const LoadOptions& options,
                                              std::uint64_t addressSpaceBytes, const DecodeSettings& settings) {
  std::vector<std::string> args{"--reply-fd", std::to_string(kChildReplyFd), "--voxel-fd",
                                std::to_string(kChildVoxelFd), "--max-dimension",
                                std::to_string(options.limits.maxDimension), "--max-bytes",
                                std::to_string(options.limits.maxBytes), "--max-expansion",
                                std::to_string(options.maxExpansionRatio), "--max-header-bytes",
                                std::to_string(options.maxHeaderBytes), "--address-space-bytes",
                                std::to_string(addressSpaceBytes), "--cpu-seconds",
                                std::to_string(settings.cpuSeconds), "--max-open-files",
                                std::to_string(settings.maxOpenFiles)};
  if (!options.confineTo.empty()) args.insert(args.end(), {"--confine-to", options.confineTo.string()});
  if (options.memoryBudgetBytes) args.insert(args.end(), {"--memory-budget", std::to_string(*options.memoryBudgetBytes)});
  if (!options.gridName.empty()) args.insert(args.end(), {"--grid", options.gridName});
  // "--" so that an input named like an option stays the input.
  args.insert(args.end(), {"--", input.string()});
  return args;
}

DecodeCancellation::DecodeCancellation() : fd_(::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK)) {
  if (fd_ < 0) throw std::runtime_error(errnoText("cannot create the decode cancellation"));
}

DecodeCancellation::~DecodeCancellation() { ::close(fd_); }

void DecodeCancellation::cancel() {
  const std::uint64_t one = 1;
  // Never read: the counter stays non-zero, and every poll on it from now on returns at once.
  (void)!::write(fd_, &one, sizeof one);
}

bool DecodeCancellation::cancelled() const {
  pollfd p{fd_, POLLIN, 0};
  return ::poll(&p, 1, 0) > 0 && (p.revents & POLLIN) != 0;
}

namespace {

[[noreturn]] void throwCancelled(const fs::path& path) {
  throw DecodeCancelled(path.string() + ": the decode was stopped (the server is shutting down)");
}

bool isCancelled(const DecodeSettings& settings) { return settings.cancellation && settings.cancellation->cancelled(); }

}  // namespace

Volume decodeInChildProcess(const fs::path& path, const LoadOptions& options, const DecodeSettings& settings) {
  if (isCancelled(settings)) throwCancelled(path);
  std::uint64_t budget = options.limits.maxBytes;
  if (options.memoryBudgetBytes) budget = std::min(budget, *options.memoryBudgetBytes);
  std::uint64_t addressSpace = budget > std::numeric_limits<std::uint64_t>::max() - settings.addressSpaceMarginBytes
                                   ? std::numeric_limits<std::uint64_t>::max()
                                   : budget + settings.addressSpaceMarginBytes;
  if (kSanitizerReservesAddressSpace) addressSpace = 0;

  Descriptor voxels(raisedDescriptor(::memfd_create("unveil-voxels", MFD_CLOEXEC | MFD_ALLOW_SEALING), 5));
  if (voxels.get() < 0) fail(path, errnoText("cannot create the decoder's voxel memory"));
  int pipeFds[2];
  if (::pipe2(pipeFds, O_CLOEXEC) != 0) fail(path, errnoText("cannot create the decoder's pipe"));
  Descriptor replyRead(raisedDescriptor(pipeFds[0], 5));
  Descriptor replyWrite(raisedDescriptor(pipeFds[1], 5));
  if (replyRead.get() < 0 || replyWrite.get() < 0) fail(path, errnoText("cannot create the decoder's pipe"));

  std::vector<std::string> args;
  args.push_back(settings.executable.string());
  args.insert(args.end(), settings.arguments.begin(), settings.arguments.end());
  const auto options_ = decodeChildArguments(path, options, addressSpace, settings);
  args.insert(args.end(), options_.begin(), options_.end());
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);

  // posix_spawn (no fork of the server's memory); the child gets /dev/null as 0-2, its pipe and memory file as 3
  // and 4, and no other descriptor: the server's sockets and files stay behind whatever their close-on-exec flag.
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_adddup2(&actions, replyWrite.get(), kChildReplyFd);
  posix_spawn_file_actions_adddup2(&actions, voxels.get(), kChildVoxelFd);
  posix_spawn_file_actions_addclosefrom_np(&actions, kChildVoxelFd + 1);
  posix_spawnattr_t attributes;
  posix_spawnattr_init(&attributes);
  // Its own process group (killed as one), default signal handling and no blocked signals (the server blocks
  // SIGINT and SIGTERM in every thread and ignores SIGPIPE).
  sigset_t none, defaults;
  sigemptyset(&none);
  sigemptyset(&defaults);
  for (int s : {SIGPIPE, SIGINT, SIGTERM, SIGXCPU, SIGXFSZ, SIGCHLD, SIGHUP}) sigaddset(&defaults, s);
  posix_spawnattr_setpgroup(&attributes, 0);
  posix_spawnattr_setsigmask(&attributes, &none);
  posix_spawnattr_setsigdefault(&attributes, &defaults);
  posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETPGROUP | POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
  // The server's environment, with glibc's malloc told to back large blocks with transparent huge pages: the
  // child's volume is touched once and handed back, and on a virtual machine each 4 KiB page fault is dear.
  std::vector<std::string> environment;
  std::string tunables = "GLIBC_TUNABLES=glibc.malloc.hugetlb=1";
  for (char** e = environ; e != nullptr && *e != nullptr; ++e) {
    const std::string_view entry(*e);
    if (entry.rfind("GLIBC_TUNABLES=", 0) == 0) {
      tunables = std::string(entry) + ":glibc.malloc.hugetlb=1";
    } else {
      environment.emplace_back(entry);
    }
  }
  environment.push_back(tunables);
  std::vector<char*> envp;
  for (auto& e : environment) envp.push_back(e.data());
  envp.push_back(nullptr);
  pid_t pid = -1;
  const int spawnError = ::posix_spawn(&pid, argv[0], &actions, &attributes, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attributes);
  if (spawnError != 0) {
    fail(path, "cannot start the decoder " + settings.executable.string() + ": " + std::strerror(spawnError));
  }
  Child child(pid);
  replyWrite.reset();

  const auto deadline = std::chrono::steady_clock::now() + settings.deadline;
  const std::size_t maxReply = maxReplyBytes(options);
  std::string reply;
  bool eof = false;
  bool exited = false;
  bool timedOut = false;
  char buffer[64 * 1024];
  ::fcntl(replyRead.get(), F_SETFL, O_NONBLOCK);
  while (!eof || !exited) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      timedOut = true;
      break;
    }
    pollfd fds[3] = {{eof ? -1 : replyRead.get(), POLLIN, 0},
                     {exited ? -1 : child.pidFd(), POLLIN, 0},
                     {settings.cancellation ? settings.cancellation->fd() : -1, POLLIN, 0}};
    // Without a process descriptor (an old kernel) the child's exit is looked for every 10 ms.
    const bool pollsExit = child.pidFd() >= 0;
    const int timeout = static_cast<int>(std::min<std::int64_t>(left.count() + 1, pollsExit ? 60'000 : 10));
    const int ready = ::poll(fds, 3, timeout);
    if (ready < 0 && errno != EINTR) fail(path, errnoText("waiting for the decoder"));
    if (fds[2].revents & POLLIN) {
      child.reap();  // killed with its group, then reaped
      throwCancelled(path);
    }
    if (!eof) {
      for (;;) {
        const ssize_t n = ::read(replyRead.get(), buffer, sizeof buffer);
        if (n > 0) {
          if (reply.size() + static_cast<std::size_t>(n) > maxReply) {
            fail(path, "the decoder's reply is longer than " + std::to_string(maxReply) + " bytes");
          }
          reply.append(buffer, static_cast<std::size_t>(n));
          continue;
        }
        if (n == 0) eof = true;
        break;  // EAGAIN: nothing more for now
      }
    }
    if (!exited && child.exited()) {
      exited = true;
      // What it started would keep the pipe open: gone with the group. The pipe then reads to its end.
      child.killGroup();
    }
  }
  const int status = child.reap();
  if (isCancelled(settings)) throwCancelled(path);
  if (timedOut) {
    fail(path, "the decoder did not finish within " + std::to_string(settings.deadline.count()) +
                   " ms and was stopped");
  }
  if (WIFSIGNALED(status)) {
    const int signal = WTERMSIG(status);
    std::string reason = "the decoder was ended by " + signalName(signal);
    if (signal == SIGXCPU || signal == SIGKILL) {
      reason += ": past its CPU time limit of " + std::to_string(settings.cpuSeconds) + " s, or killed by the system";
    } else if (addressSpace > 0) {
      reason += " (its address space is limited to " + std::to_string(addressSpace) + " bytes)";
    }
    fail(path, reason);
  }
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (code == kExitNoReply) {
    fail(path, "the decoder ran out of memory (its address space is limited to " + std::to_string(addressSpace) +
                   " bytes)");
  }
  if (code != 0) {
    if (!reply.empty()) readReply(path, options, reply, voxels.get(), settings.cancellation.get());  // an error reply says why
    fail(path, "the decoder exited with status " + std::to_string(code) + " and no reply");
  }
  if (reply.empty()) fail(path, "the decoder exited without a reply");
  return readReply(path, options, reply, voxels.get(), settings.cancellation.get());
}

Volume decodeVolume(const fs::path& path, const LoadOptions& options, const DecodeSettings& settings) {
  if (settings.inProcess) {
    if (isCancelled(settings)) throwCancelled(path);
    return loadVolume(path, options);
  }
  return decodeInChildProcess(path, options, settings);
}

// -------------------------------------------------------------------------------------------------------------
// The child's side.

namespace {

// The reply for an allocation that failed: written without allocating.
void replyOutOfMemory(int fd, const fs::path& input) {
  static char message[4096];
  const std::string_view what = ": out of memory while decoding (the decoder's address space limit)";
  const std::string& name = input.native();
  const std::size_t nameBytes = std::min(name.size(), sizeof message - what.size());
  std::memcpy(message, name.data(), nameBytes);
  std::memcpy(message + nameBytes, what.data(), what.size());
  const auto size = static_cast<std::uint32_t>(nameBytes + what.size());
  char head[sizeof kReplyMagic + 8];
  std::memcpy(head, kReplyMagic, sizeof kReplyMagic);
  std::memcpy(head + sizeof kReplyMagic, &kStatusError, 4);
  std::memcpy(head + sizeof kReplyMagic + 4, &size, 4);
  if (!writeAll(fd, head, sizeof head) || !writeAll(fd, message, size)) ::_exit(kExitNoReply);
}

bool replyError(int fd, std::string message, std::uint32_t status = kStatusError) {
  if (message.size() > kMaxErrorBytes) message.resize(kMaxErrorBytes);
  ReplyWriter out;
  out.putMagic();
  out.put(status);
  out.putString(message);
  return writeAll(fd, out.bytes().data(), out.bytes().size());
}

bool setLimit(int resource, rlim_t soft, rlim_t hard) {
  const rlimit limit{soft, hard};
  return ::setrlimit(resource, &limit) == 0;
}

// Leaves the network: a network namespace of its own has no interface but a down loopback. Unprivileged, a user
// namespace is needed to make one; where neither is permitted, the child has no sockets of the server and at
// most maxOpenFiles descriptors (and Landlock, below, refuses TCP where the kernel has it).
void leaveNetwork() {
  if (::unshare(CLONE_NEWNET) == 0) return;
  ::unshare(CLONE_NEWUSER | CLONE_NEWNET);
}

// Landlock (Linux 5.13 and later): from here on the child may read beneath its confinement only (the folder, or
// the one file), write nowhere, and, with ABI 4 and later, neither bind nor connect TCP sockets; ABI 6 also keeps
// it from abstract Unix sockets and signals outside. Older kernels: the loaders' own confinement checks remain.
void restrictFiles(const fs::path& input, const fs::path& confineTo) {
  const long abi = ::syscall(SYS_landlock_create_ruleset, nullptr, 0, LANDLOCK_CREATE_RULESET_VERSION);
  if (abi < 1) return;
  struct RulesetAttr {
    std::uint64_t handledAccessFs;
    std::uint64_t handledAccessNet;
    std::uint64_t scoped;
  } attr{};
  // ABI 1: bits 0..12 (execute to make_sym); 2: refer (13); 3: truncate (14); 5: ioctl_dev (15).
  attr.handledAccessFs = (1ull << 13) - 1;
  if (abi >= 2) attr.handledAccessFs |= 1ull << 13;
  if (abi >= 3) attr.handledAccessFs |= 1ull << 14;
  if (abi >= 5) attr.handledAccessFs |= 1ull << 15;
  std::size_t attrSize = sizeof(std::uint64_t);
  if (abi >= 4) {
    attr.handledAccessNet = (1ull << 0) | (1ull << 1);  // bind and connect TCP
    attrSize = 2 * sizeof(std::uint64_t);
  }
  if (abi >= 6) {
    attr.scoped = (1ull << 0) | (1ull << 1);  // abstract Unix sockets, signals
    attrSize = 3 * sizeof(std::uint64_t);
  }
  const int ruleset = static_cast<int>(::syscall(SYS_landlock_create_ruleset, &attr, attrSize, 0));
  if (ruleset < 0) return;
  std::error_code error;
  fs::path root = confineTo.empty() ? input : confineTo;
  if (confineTo.empty() && !fs::is_directory(root, error)) root = root.parent_path();
  if (root.empty()) root = ".";
  const int rootFd = ::open(root.c_str(), O_PATH | O_CLOEXEC);
  if (rootFd >= 0) {
    struct stat info {};
    ::fstat(rootFd, &info);
    landlock_path_beneath_attr beneath{};
    beneath.allowed_access = LANDLOCK_ACCESS_FS_READ_FILE;
    if (S_ISDIR(info.st_mode)) beneath.allowed_access |= LANDLOCK_ACCESS_FS_READ_DIR;
    beneath.parent_fd = rootFd;
    ::syscall(SYS_landlock_add_rule, ruleset, LANDLOCK_RULE_PATH_BENEATH, &beneath, 0);
    ::close(rootFd);
  }
  ::prctl(PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0);
  ::syscall(SYS_landlock_restrict_self, ruleset, 0);
  ::close(ruleset);
}

// Set by the new-handler when an allocation fails: the loader reports "out of memory" in its own words, and the
// reply adds that the address space limit is the cause.
std::atomic<bool> allocationFailed{false};

void noteAllocationFailure() {
  allocationFailed = true;
  std::set_new_handler(nullptr);
  throw std::bad_alloc();
}

std::uint64_t parseUnsigned(const std::string& name, const std::string& text) {
  std::size_t used = 0;
  const unsigned long long value = std::stoull(text, &used);
  if (used != text.size() || text.empty() || text[0] == '-') throw std::invalid_argument(name + ": " + text);
  return value;
}

}  // namespace

DecodeChildRequest parseDecodeChildArguments(const std::vector<std::string>& args) {
  DecodeChildRequest request;
  std::size_t i = 0;
  auto value = [&](const std::string& name) -> const std::string& {
    if (i + 1 >= args.size()) throw std::invalid_argument(name + " needs a value");
    return args[++i];
  };
  for (; i < args.size(); ++i) {
    const std::string& a = args[i];
    try {
      if (a == "--") {
        if (i + 2 != args.size()) throw std::invalid_argument("one input after --");
        request.input = args[i + 1];
        break;
      } else if (a == "--reply-fd") {
        request.replyFd = static_cast<int>(parseUnsigned(a, value(a)));
      } else if (a == "--voxel-fd") {
        request.voxelFd = static_cast<int>(parseUnsigned(a, value(a)));
      } else if (a == "--max-dimension") {
        request.options.limits.maxDimension = static_cast<int>(std::min<std::uint64_t>(parseUnsigned(a, value(a)), 1 << 30));
      } else if (a == "--max-bytes") {
        request.options.limits.maxBytes = parseUnsigned(a, value(a));
      } else if (a == "--max-expansion") {
        request.options.maxExpansionRatio = std::stod(value(a));
      } else if (a == "--max-header-bytes") {
        request.options.maxHeaderBytes = parseUnsigned(a, value(a));
      } else if (a == "--address-space-bytes") {
        request.addressSpaceBytes = parseUnsigned(a, value(a));
      } else if (a == "--cpu-seconds") {
        request.cpuSeconds = static_cast<int>(std::min<std::uint64_t>(parseUnsigned(a, value(a)), 1 << 30));
      } else if (a == "--max-open-files") {
        request.maxOpenFiles = static_cast<int>(std::min<std::uint64_t>(parseUnsigned(a, value(a)), 1 << 20));
      } else if (a == "--confine-to") {
        request.options.confineTo = value(a);
      } else if (a == "--memory-budget") {
        request.options.memoryBudgetBytes = parseUnsigned(a, value(a));
      } else if (a == "--grid") {
        request.options.gridName = value(a);
      } else {
        throw std::invalid_argument("unknown option " + a);
      }
    } catch (const std::invalid_argument&) {
      throw;
    } catch (const std::exception&) {
      throw std::invalid_argument(a + ": not a number");
    }
  }
  if (request.input.empty()) throw std::invalid_argument("no input (give it after --)");
  if (request.replyFd < 0 || request.voxelFd < 0) throw std::invalid_argument("--reply-fd and --voxel-fd are needed");
  if (request.cpuSeconds < 1 || request.maxOpenFiles < 8) {
    throw std::invalid_argument("--cpu-seconds must be at least 1, --max-open-files at least 8");
  }
  return request;
}

int runDecodeChild(const DecodeChildRequest& request) {
  const int reply = request.replyFd;
  const int voxels = request.voxelFd;
  if (::fcntl(reply, F_GETFD) < 0 || ::fcntl(voxels, F_GETFD) < 0) return kExitBadRequest;
  // Nothing but the standard streams, the pipe and the memory file stays open (whoever started it).
  for (int fd = 3, top = std::max(reply, voxels); fd <= top; ++fd) {
    if (fd != reply && fd != voxels) ::close(fd);
  }
  ::close_range(static_cast<unsigned>(std::max(reply, voxels)) + 1, ~0u, 0);
  // Gone with the server, whatever ends it.
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  ::prctl(PR_SET_DUMPABLE, 0);
  // One malloc arena: threads a library starts do not reserve 64 MiB of address space each.
  ::mallopt(M_ARENA_MAX, 1);
  const auto cpu = static_cast<rlim_t>(request.cpuSeconds);
  bool limited = setLimit(RLIMIT_CORE, 0, 0) &&
                 setLimit(RLIMIT_NOFILE, static_cast<rlim_t>(request.maxOpenFiles), static_cast<rlim_t>(request.maxOpenFiles)) &&
                 setLimit(RLIMIT_CPU, cpu, cpu + 1);
  if (limited && request.addressSpaceBytes > 0) {
    // The memory file is a file: RLIMIT_FSIZE bounds what the child can put in it.
    limited = setLimit(RLIMIT_AS, request.addressSpaceBytes, request.addressSpaceBytes) &&
              setLimit(RLIMIT_FSIZE, request.addressSpaceBytes, request.addressSpaceBytes);
  }
  if (!limited) {
    replyError(reply, request.input.string() + ": the decoder cannot set its resource limits: " + std::strerror(errno));
    return 0;
  }
  leaveNetwork();
  restrictFiles(request.input, request.options.confineTo);
  std::set_new_handler(noteAllocationFailure);
  // The volume is decoded straight into the memory file, mapped (shared, so the server sees what is written): no
  // copy of it is written there afterwards. Once only: should a loader allocate another volume, that one, and a
  // memory file that cannot be mapped, take memory of their own and are written into the file at the end.
  std::byte* inFile = nullptr;
  std::uint64_t inFileBytes = 0;
  LoadOptions options = request.options;
  options.allocateVoxels = [&](std::uint64_t bytes) {
    if (inFile != nullptr || ::ftruncate(voxels, static_cast<off_t>(bytes)) != 0) return VoxelStorage(bytes);
    // Populated at once: every page is written anyway, and one call costs less than a fault per page.
    void* at = ::mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_POPULATE, voxels, 0);
    if (at == MAP_FAILED) {
      (void)!::ftruncate(voxels, 0);
      return VoxelStorage(bytes);
    }
    inFile = static_cast<std::byte*>(at);
    inFileBytes = bytes;
    return VoxelStorage::adopt(inFile, bytes, unmapVoxels);
  };
  try {
    const Volume volume = loadVolume(request.input, options);
    const std::span<const std::byte> bytes = volume.bytes();
    const bool decodedInFile = inFile != nullptr && bytes.data() == inFile && bytes.size() == inFileBytes;
    if (!decodedInFile && ::ftruncate(voxels, 0) != 0) {
      replyError(reply, request.input.string() + ": the decoder cannot hand back the voxels: " + std::strerror(errno));
      return 0;
    }
    std::uint64_t done = decodedInFile ? bytes.size() : 0;
    while (done < bytes.size()) {
      const ssize_t n = ::pwrite(voxels, bytes.data() + done, std::min<std::uint64_t>(bytes.size() - done, 64u << 20),
                                 static_cast<off_t>(done));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        replyError(reply, request.input.string() + ": the decoder cannot hand back the voxels: " + std::strerror(errno));
        return 0;
      }
      done += static_cast<std::uint64_t>(n);
    }
    ReplyWriter out;
    out.putMagic();
    out.put(kStatusOk);
    out.put(static_cast<std::uint32_t>(volume.type()));
    const Vec3i dims = volume.dims();
    const Vec3f spacing = volume.spacingMm();
    for (std::int32_t d : {dims.x, dims.y, dims.z}) out.put(d);
    for (float s : {spacing.x, spacing.y, spacing.z}) out.put(s);
    out.put(volume.valueMin());
    out.put(volume.valueMax());
    out.put(static_cast<std::uint64_t>(bytes.size()));
    out.putString(volume.name);
    out.putString(volume.provenance.format);
    out.putString(volume.provenance.source);
    out.putString(volume.provenance.originalType);
    out.put(static_cast<std::uint32_t>(volume.provenance.metadata.size()));
    for (const auto& [key, value] : volume.provenance.metadata) {
      out.putString(key);
      out.putString(value);
    }
    return writeAll(reply, out.bytes().data(), out.bytes().size()) ? 0 : kExitNoReply;
  } catch (const std::bad_alloc&) {
    replyOutOfMemory(reply, request.input);
  } catch (const VolumeMemoryError& e) {
    if (!replyError(reply, e.what(), kStatusMemoryError)) return kExitNoReply;
  } catch (const std::exception& e) {
    std::string message = e.what();
    if (allocationFailed && request.addressSpaceBytes > 0) {
      message += " (the decoder's address space is limited to " + std::to_string(request.addressSpaceBytes) + " bytes)";
    }
    if (!replyError(reply, std::move(message))) return kExitNoReply;
  }
  return 0;
}

}  // namespace unveil

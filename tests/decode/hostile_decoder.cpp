// A stand-in for `unveil decode` that misbehaves as a compromised decoder could: sizes beyond every limit,
// replies that lie about the voxel memory, garbage, endless output, a crash, a hang, a process left behind, a
// memory file the server cannot seal.
// Usage: unveil_hostile_decoder MODE [ARG] [the decode options, ignored]; it writes on descriptors 3 and 4 as the
// real decoder does (render/io/decode_process.cpp).
#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>

namespace {

constexpr int kReplyFd = 3;
constexpr int kVoxelFd = 4;

class Reply {
 public:
  Reply() { bytes_.append("UNVDEC01", 8); }
  template <typename T>
  Reply& put(T value) {
    bytes_.append(reinterpret_cast<const char*>(&value), sizeof value);
    return *this;
  }
  Reply& putString(const std::string& text) {
    put(static_cast<std::uint32_t>(text.size()));
    bytes_ += text;
    return *this;
  }
  void send() const {
    std::size_t done = 0;
    while (done < bytes_.size()) {
      const ssize_t n = ::write(kReplyFd, bytes_.data() + done, bytes_.size() - done);
      if (n <= 0) std::exit(1);
      done += static_cast<std::size_t>(n);
    }
  }

 private:
  std::string bytes_;
};

// An ok reply for a uint8 volume of n^3 voxels, claiming voxelBytes and the value range [lo, hi].
Reply volumeReply(std::int32_t n, std::uint64_t voxelBytes, float lo = 0, float hi = 255, std::uint32_t pairs = 0) {
  Reply reply;
  reply.put<std::uint32_t>(0).put<std::uint32_t>(0);  // ok, uint8
  reply.put(n).put(n).put(n);
  reply.put(1.f).put(1.f).put(1.f);
  reply.put(lo).put(hi);
  reply.put(voxelBytes);
  reply.putString("hostile").putString("nrrd").putString("hostile").putString("uint8");
  reply.put(pairs);
  return reply;
}

void fillVoxels(std::uint64_t bytes) {
  const std::string chunk(1 << 16, '\x7f');
  for (std::uint64_t done = 0; done < bytes;) {
    const auto n = static_cast<std::size_t>(std::min<std::uint64_t>(chunk.size(), bytes - done));
    if (::pwrite(kVoxelFd, chunk.data(), n, static_cast<off_t>(done)) != static_cast<ssize_t>(n)) std::exit(1);
    done += n;
  }
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "";
  if (mode == "huge") {
    // 8192^3 float32 voxels: 2 TiB, beyond every limit.
    Reply reply;
    reply.put<std::uint32_t>(0).put<std::uint32_t>(2);
    reply.put<std::int32_t>(8192).put<std::int32_t>(8192).put<std::int32_t>(8192);
    reply.put(1.f).put(1.f).put(1.f).put(0.f).put(1.f);
    reply.put<std::uint64_t>(8192ull * 8192 * 8192 * 4);
    reply.putString("").putString("nrrd").putString("").putString("float32").put<std::uint32_t>(0);
    reply.send();
  } else if (mode == "lying-size") {
    // 16^3 voxels, but 1 TiB of them claimed.
    fillVoxels(16 * 16 * 16);
    volumeReply(16, 1ull << 40).send();
  } else if (mode == "short-memory") {
    // The reply is right, the memory file holds half the voxels.
    fillVoxels(16 * 16 * 16 / 2);
    volumeReply(16, 16 * 16 * 16).send();
  } else if (mode == "bad-range") {
    fillVoxels(16 * 16 * 16);
    volumeReply(16, 16 * 16 * 16, 5.f, 5.f).send();
  } else if (mode == "many-pairs") {
    // Four billion metadata pairs announced in a few bytes.
    fillVoxels(16 * 16 * 16);
    volumeReply(16, 16 * 16 * 16, 0, 255, 0xffffffffu).send();
  } else if (mode == "valid") {
    fillVoxels(16 * 16 * 16);
    volumeReply(16, 16 * 16 * 16).send();
  } else if (mode == "sealed") {
    // A valid reply, but the memory file sealed against further seals: the server cannot seal it to map it.
    fillVoxels(16 * 16 * 16);
    if (::fcntl(kVoxelFd, F_ADD_SEALS, F_SEAL_SEAL) != 0) return 1;
    volumeReply(16, 16 * 16 * 16).send();
  } else if (mode == "garbage") {
    const char noise[] = "\x13\x37garbage that is no reply at all\xff\xfe";
    if (::write(kReplyFd, noise, sizeof noise) < 0) return 1;
  } else if (mode == "flood") {
    const std::string chunk(1 << 16, 'x');
    while (::write(kReplyFd, chunk.data(), chunk.size()) > 0) {
    }
  } else if (mode == "crash") {
    // SIGABRT rather than SIGSEGV: a sanitizer build turns a segmentation fault into a report and exit status 1.
    std::abort();
  } else if (mode == "hang") {
    for (;;) ::pause();
  } else if (mode == "orphan" && argc > 2) {
    // Leaves a process holding the pipe open, tells the test its id, and exits without a reply.
    const pid_t pid = ::fork();
    if (pid == 0) {
      for (;;) ::pause();
    }
    std::ofstream(argv[2]) << pid << "\n";
    return 0;
  } else {
    return 64;
  }
  return 0;
}

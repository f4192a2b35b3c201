// `unveil decode`: what the server starts to decode one volume file in a process of its own (render/io/README.md).
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "app/commands.h"
#include "render/io/decode_process.h"

namespace unveil {

namespace {

// Set once this process is a decoder child (see __lsan_is_turned_off below).
bool decodeChildRunning = false;

constexpr const char* kDecodeHelp = R"(usage: unveil decode --reply-fd N --voxel-fd N [limits] -- INPUT

Started by `unveil serve` (unless --decode-in-process): loads one volume file under resource limits, without
network and with read access to its input only, and hands the volume back through the pipe on --reply-fd and
the memory file on --voxel-fd. Not meant to be run by hand; see render/io/README.md, "Decoding in a child
process", for the options.
)";

}  // namespace

int runDecodeCommand(int argc, char** argv) {
  decodeChildRunning = true;
  std::vector<std::string> args(argv + 2, argv + argc);
  if (args.size() == 1 && (args[0] == "--help" || args[0] == "-h")) {
    std::fputs(kDecodeHelp, stdout);
    return 0;
  }
  DecodeChildRequest request;
  try {
    request = parseDecodeChildArguments(args);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "unveil decode: %s\n\n%s", e.what(), kDecodeHelp);
    return 2;
  }
  return runDecodeChild(request);
}

}  // namespace unveil

// Sanitizer builds: LeakSanitizer's check at exit stops the process's threads with ptrace, which the decoder's
// sandbox (its own namespaces, Landlock) refuses, and a refused check turns a good decode into exit status 1. The
// child's memory ends with it; the server's own leak checks are unaffected. A plain build never calls this.
extern "C" int __lsan_is_turned_off() { return unveil::decodeChildRunning ? 1 : 0; }

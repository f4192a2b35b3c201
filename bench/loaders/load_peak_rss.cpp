// Peak resident memory of loading hostile volume files: each case runs in a fresh process (this program again,
// with --load), whose maximum resident set size the parent reads from wait4's rusage; the table says what the
// loader answered and what that cost.
// Usage: unveil_load_peak_rss [--folder DIR] [--with-accepted]
//   --folder DIR      where the hostile files are written (kept: the 4 GiB stream takes a while to make)
//   --with-accepted   also load the 4 GiB volume without a budget, which succeeds and takes its 4 GiB
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "render/io/volume_loader.h"

namespace {

namespace fs = std::filesystem;

// Appends `size` zero bytes as one gzip stream, written as it is produced (the tool itself stays small).
void appendGzipZeros(std::ofstream& out, std::uint64_t size) {
  z_stream z{};
  if (deflateInit2(&z, 9, Z_DEFLATED, 15 + 16, 9, Z_DEFAULT_STRATEGY) != Z_OK) std::abort();
  std::vector<unsigned char> zeros(1 << 20, 0), buffer(1 << 16);
  std::uint64_t done = 0;
  int flush = Z_NO_FLUSH;
  do {
    const auto n = static_cast<uInt>(std::min<std::uint64_t>(zeros.size(), size - done));
    done += n;
    flush = done == size ? Z_FINISH : Z_NO_FLUSH;
    z.next_in = zeros.data();
    z.avail_in = n;
    do {
      z.next_out = buffer.data();
      z.avail_out = static_cast<uInt>(buffer.size());
      deflate(&z, flush);
      out.write(reinterpret_cast<const char*>(buffer.data()), static_cast<std::streamsize>(buffer.size() - z.avail_out));
    } while (z.avail_out == 0);
  } while (flush != Z_FINISH);
  deflateEnd(&z);
}

void writeText(const fs::path& path, const std::string& text) { std::ofstream(path, std::ios::binary) << text; }

struct Case {
  std::string name;
  fs::path file;
  std::string declared;
  std::uint64_t budgetBytes;  // 0: none
};

// The hostile files: made once, kept in the folder.
std::vector<Case> makeCases(const fs::path& folder, bool withAccepted) {
  fs::create_directories(folder);
  std::vector<Case> cases;
  // What the process costs with any load at all: the libraries' start-up.
  writeText(folder / "tiny.nrrd", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n" +
                                      std::string(8, '\x01'));
  cases.push_back({"baseline: an 8-voxel NRRD", folder / "tiny.nrrd", "2x2x2 uint8", 0});
  const fs::path ratio = folder / "ratio-bomb.nrrd";
  if (!fs::exists(ratio)) {
    std::ofstream out(ratio, std::ios::binary);
    out << "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2048 2048 2048\nencoding: gzip\n\n";
    appendGzipZeros(out, 1ull << 30);  // about 1 MB of gzip for 8 GiB declared
  }
  cases.push_back({"gzip: 1 MB declaring 8 GiB", ratio, "2048^3 uint8 (8 GiB)", 0});
  const fs::path big = folder / "zeros-4gib.nrrd";
  if (!fs::exists(big)) {
    std::fprintf(stderr, "writing %s (4 GiB of zeros as gzip)...\n", big.c_str());
    std::ofstream out(big, std::ios::binary);
    out << "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2048 2048 1024\nencoding: gzip\n\n";
    appendGzipZeros(out, 4ull << 30);
  }
  cases.push_back({"gzip: 4 MB of a 4 GiB volume, 2 GiB budget", big, "2048x2048x1024 uint8 (4 GiB)", 2ull << 30});
  if (withAccepted) cases.push_back({"gzip: 4 MB of a 4 GiB volume, no budget", big, "2048x2048x1024 uint8 (4 GiB)", 0});
  writeText(folder / "short.nhdr",
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2048 2048 1024\nencoding: raw\nline skip: 1\n"
            "data file: short.raw\n");
  writeText(folder / "short.raw", "one line\n" + std::string(1024, 'x'));
  cases.push_back({"raw: 1 KB data file, line skip", folder / "short.nhdr", "2048x2048x1024 uint8 (4 GiB)", 0});
  const fs::path inlineVti = folder / "inline-64mb.vti";
  if (!fs::exists(inlineVti)) {
    std::ofstream out(inlineVti, std::ios::binary);
    out << "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n"
           "<ImageData WholeExtent=\"0 1 0 1 0 1\" Spacing=\"1 1 1\">\n<Piece Extent=\"0 1 0 1 0 1\">\n"
           "<PointData Scalars=\"v\">\n<DataArray type=\"UInt8\" Name=\"v\" format=\"binary\">";
    const std::string chunk(1 << 20, 'A');
    for (int i = 0; i < 64; ++i) out << chunk;
    out << "</DataArray>\n</PointData>\n</Piece>\n</ImageData>\n</VTKFile>\n";
  }
  cases.push_back({"vti: 64 MB of base64 for 8 voxels", inlineVti, "2x2x2 uint8", 0});
  return cases;
}

// The child: loads one file and prints the outcome on stdout.
int loadOne(const char* file, std::uint64_t budgetBytes) {
  unveil::LoadOptions options;
  if (budgetBytes > 0) options.memoryBudgetBytes = budgetBytes;
  try {
    const unveil::Volume volume = unveil::loadVolume(file, options);
    std::printf("loaded, %llu bytes", static_cast<unsigned long long>(volume.memoryBytes()));
  } catch (const std::exception& e) {
    std::string message = e.what();
    const std::size_t colon = message.find(": ");
    if (colon != std::string::npos) message = message.substr(colon + 2);  // drop the path
    std::printf("refused: %s", message.c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 4 && std::strcmp(argv[1], "--load") == 0) return loadOne(argv[2], std::strtoull(argv[3], nullptr, 10));
  fs::path folder = fs::temp_directory_path() / "unveil-load-peak-rss";
  bool withAccepted = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--folder") == 0 && i + 1 < argc) {
      folder = argv[++i];
    } else if (std::strcmp(argv[i], "--with-accepted") == 0) {
      withAccepted = true;
    } else {
      std::fprintf(stderr, "usage: %s [--folder DIR] [--with-accepted]\n", argv[0]);
      return 2;
    }
  }
  std::printf("| case | file bytes | declared | max RSS | wall | outcome |\n|---|---|---|---|---|---|\n");
  for (const Case& c : makeCases(folder, withAccepted)) {
    int out[2];
    if (pipe(out) != 0) return 1;
    const auto start = std::chrono::steady_clock::now();
    const pid_t pid = fork();
    if (pid == 0) {
      dup2(out[1], STDOUT_FILENO);
      close(out[0]);
      const std::string budget = std::to_string(c.budgetBytes);
      execl("/proc/self/exe", argv[0], "--load", c.file.c_str(), budget.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    close(out[1]);
    std::string outcome;
    char buffer[4096];
    for (ssize_t n; (n = read(out[0], buffer, sizeof buffer)) > 0;) outcome.append(buffer, static_cast<std::size_t>(n));
    close(out[0]);
    int status = 0;
    struct rusage usage {};
    wait4(pid, &status, 0, &usage);
    const double wallS = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (outcome.size() > 140) outcome = outcome.substr(0, 137) + "...";
    std::printf("| %s | %llu | %s | %.1f MB | %.2f s | %s |\n", c.name.c_str(),
                static_cast<unsigned long long>(fs::file_size(c.file)), c.declared.c_str(),
                static_cast<double>(usage.ru_maxrss) / 1024.0, wallS, outcome.c_str());
    std::fflush(stdout);
  }
  return 0;
}

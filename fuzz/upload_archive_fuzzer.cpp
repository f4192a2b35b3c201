// Fuzz target: an upload of several files (render/io/upload_archive.cpp): the input as a zip archive extracted into a
// private folder, and split into multipart parts (protocol/multipart.cpp) written there. What is accepted must keep
// the bounds: every file inside the folder, no more files than the limit, no more bytes than the limit; anything
// else must be an UploadArchiveError or a ProtocolError.
#include <cstddef>
#include <cstdint>
#include <filesystem>

#include "fuzz/fuzz_files.h"
#include "protocol/errors.h"
#include "protocol/multipart.h"
#include "render/io/upload_archive.h"

namespace {

using namespace unveil;

void checkFolder(const std::filesystem::path& folder, const UploadArchiveLimits& limits,
                 const std::vector<WrittenFile>& written) {
  if (written.size() > limits.maxFiles) __builtin_trap();
  std::uint64_t bytes = 0;
  std::size_t files = 0;
  std::error_code error;
  // Nothing beside the folder, nothing nested in it: the files are written flat.
  for (const auto& entry : std::filesystem::directory_iterator(folder.parent_path(), error)) {
    if (entry.path() != folder) __builtin_trap();
  }
  for (const auto& entry : std::filesystem::directory_iterator(folder, error)) {
    if (!entry.is_regular_file() || entry.is_symlink()) __builtin_trap();
    bytes += entry.file_size();
    ++files;
  }
  if (files != written.size() || bytes > limits.maxExpandedBytes) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  UploadArchiveLimits limits;
  limits.maxFiles = 16;
  limits.maxExpandedBytes = 1 << 20;
  {
    const auto& root = fuzz::privateFolder().fresh();
    const std::filesystem::path folder = root / "upload";
    std::filesystem::create_directory(folder);
    try {
      checkFolder(folder, limits, extractZip(input, folder, limits));
    } catch (const UploadArchiveError&) {
    }
  }
  {
    const auto& root = fuzz::privateFolder().fresh();
    const std::filesystem::path folder = root / "upload";
    std::filesystem::create_directory(folder);
    try {
      protocol::MultipartLimits multipart;
      multipart.maxParts = limits.maxFiles;
      const auto parts = protocol::parseMultipart(input, "XyZ", multipart);
      if (parts.size() > multipart.maxParts) __builtin_trap();
      std::vector<UploadedFile> files;
      for (const auto& part : parts) {
        if (part.bytes.data() < input.data() || part.bytes.data() + part.bytes.size() > input.data() + input.size()) {
          __builtin_trap();
        }
        files.push_back(UploadedFile{part.fileName, part.bytes});
      }
      checkFolder(folder, limits, writeUploadedFiles(files, folder, limits));
    } catch (const protocol::ProtocolError&) {
    } catch (const UploadArchiveError&) {
    }
  }
  return 0;
}

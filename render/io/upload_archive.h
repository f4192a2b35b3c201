// Scan files uploaded together (a zip archive, or the file parts of a multipart body): every name and size checked
// before a byte is written, then written flat into one folder that the loaders read as a series.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "render/io/volume_loader.h"

namespace unveil {

// What an upload of several files may hold (render/io/README.md, "Uploads of several files"; the server's
// --upload-max-files and --upload-max-expanded-mb).
struct UploadArchiveLimits {
  static constexpr std::size_t kDefaultMaxFiles = 4096;
  static constexpr std::uint64_t kDefaultMaxExpandedBytes = 2ull << 30;
  // A file's own name (after the folders an archive puts it in), and the whole name with its folders.
  static constexpr std::size_t kMaxNameBytes = 200;
  static constexpr std::size_t kMaxPathBytes = 1024;
  // Folders an archive may nest a file in.
  static constexpr int kMaxFolderDepth = 16;

  // Entries of an archive (files, folders and the entries passed over alike), or parts of a multipart body.
  std::size_t maxFiles = kDefaultMaxFiles;
  // The files' bytes once written (a zip's uncompressed sizes), all together.
  std::uint64_t maxExpandedBytes = kDefaultMaxExpandedBytes;
  // Uncompressed over compressed size of one deflated entry (as for gzip in the loaders).
  double maxExpansionRatio = LoadOptions::kDefaultMaxExpansionRatio;
};

// An upload of several files that is refused: the message says which entry and why.
class UploadArchiveError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The name a file gets in the upload's folder: the last part of `path` (an archive's entry name, a part's file
// name), once the whole path is checked: printable UTF-8, relative, no "..", "." or empty part, no backslash or
// drive letter, within the length and depth bounds. nullopt for what is passed over rather than written: folders,
// macOS resource forks (__MACOSX/, ._name), names starting with a dot, DICOMDIR indexes. Throws UploadArchiveError.
std::optional<std::string> uploadedFileName(std::string_view path);

// True when `bytes` start as a zip archive does (a local file header, or the end record of an empty archive).
bool looksLikeZip(std::string_view bytes);

struct WrittenFile {
  std::string name;
  std::uint64_t bytes = 0;
};

// A zip archive held in memory, written into `folder` (which must exist and be empty). The archive is read from
// its central directory; before anything is written every entry is checked: at most limits.maxFiles entries, no
// Zip64, encryption, compression other than stored or deflate, or entry that is a link or device; the local
// header agreeing with the directory; no two entries' bytes overlapping; no two files of one name (after the
// folders are dropped); the sizes within limits.maxExpandedBytes and each entry's ratio. Each entry is then
// inflated into its file, stopped at the first byte beyond its stated size, and its CRC-32 checked. Throws
// UploadArchiveError (the folder may then hold some files: the caller removes it).
std::vector<WrittenFile> extractZip(std::string_view archive, const std::filesystem::path& folder,
                                    const UploadArchiveLimits& limits);

// Files given one by one (multipart parts: their file names and bytes), written into `folder` under the same
// checks of names, duplicates, count and total size.
struct UploadedFile {
  std::string path;
  std::string_view bytes;
};
std::vector<WrittenFile> writeUploadedFiles(const std::vector<UploadedFile>& files, const std::filesystem::path& folder,
                                            const UploadArchiveLimits& limits);

}  // namespace unveil

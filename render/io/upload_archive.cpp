// Uploads of several files: a zip archive read from its central directory with every entry checked first, or
// multipart parts, written flat into one folder through descriptors that follow no link.
#include "render/io/upload_archive.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <map>
#include <memory>

namespace unveil {

namespace {

constexpr std::uint32_t kLocalHeaderSignature = 0x04034b50;
constexpr std::uint32_t kCentralHeaderSignature = 0x02014b50;
constexpr std::uint32_t kEndSignature = 0x06054b50;
constexpr std::uint32_t kZip64LocatorSignature = 0x07064b50;
constexpr std::size_t kEndRecordBytes = 22;
constexpr std::size_t kCentralHeaderBytes = 46;
constexpr std::size_t kLocalHeaderBytes = 30;
constexpr std::size_t kZip64LocatorBytes = 20;
constexpr std::size_t kMaxCommentBytes = 0xffff;
constexpr std::uint16_t kFlagEncrypted = 1u << 0;
constexpr std::uint16_t kFlagStrongEncryption = 1u << 6;
constexpr std::uint16_t kMethodStored = 0;
constexpr std::uint16_t kMethodDeflate = 8;
constexpr std::uint16_t kMadeByUnix = 3;
// Written in steps of this much, so that a bomb never costs more than one buffer.
constexpr std::size_t kChunkBytes = 64 * 1024;

[[noreturn]] void refuse(const std::string& problem) { throw UploadArchiveError(problem); }

std::uint16_t u16(std::string_view b, std::size_t at) {
  return static_cast<std::uint16_t>(static_cast<unsigned char>(b[at]) | (static_cast<unsigned char>(b[at + 1]) << 8));
}
std::uint32_t u32(std::string_view b, std::size_t at) {
  return static_cast<std::uint32_t>(u16(b, at)) | (static_cast<std::uint32_t>(u16(b, at + 2)) << 16);
}

// The name as a message quotes it: printable ASCII kept, every other byte as \xNN, cut at 80 bytes.
std::string quoteName(std::string_view name) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out = "'";
  for (std::size_t i = 0; i < name.size() && i < 80; ++i) {
    const auto c = static_cast<unsigned char>(name[i]);
    if (c >= 0x20 && c < 0x7f && c != '\'' && c != '\\') {
      out += static_cast<char>(c);
    } else {
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 15];
    }
  }
  if (name.size() > 80) out += "...";
  return out + "'";
}

// Why `text` is not printable UTF-8 (control characters, bytes that are no UTF-8, overlong forms, surrogates).
std::optional<std::string> unprintable(std::string_view text) {
  for (std::size_t i = 0; i < text.size();) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c < 0x80) {
      if (c < 0x20 || c == 0x7f) return "holds a control character";
      ++i;
      continue;
    }
    std::size_t extra = 0;
    std::uint32_t code = 0;
    if ((c & 0xe0) == 0xc0) {
      extra = 1, code = c & 0x1f;
    } else if ((c & 0xf0) == 0xe0) {
      extra = 2, code = c & 0x0f;
    } else if ((c & 0xf8) == 0xf0) {
      extra = 3, code = c & 0x07;
    } else {
      return "is not UTF-8";
    }
    if (i + extra >= text.size()) return "is not UTF-8";
    for (std::size_t k = 1; k <= extra; ++k) {
      const auto next = static_cast<unsigned char>(text[i + k]);
      if ((next & 0xc0) != 0x80) return "is not UTF-8";
      code = (code << 6) | (next & 0x3f);
    }
    if ((extra == 1 && code < 0x80) || (extra == 2 && code < 0x800) || (extra == 3 && code < 0x10000) ||
        (code >= 0xd800 && code <= 0xdfff) || code > 0x10ffff || (code >= 0x80 && code < 0xa0)) {
      return "is not printable UTF-8";
    }
    i += extra + 1;
  }
  return std::nullopt;
}

bool equalsIgnoringCase(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

// The upload's folder, opened once: every file is created beneath this descriptor, never through a path.
class Folder {
 public:
  explicit Folder(const std::filesystem::path& folder)
      : fd_(::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC)) {
    if (fd_ < 0) refuse("cannot open the upload's folder: " + std::string(std::strerror(errno)));
  }
  ~Folder() { ::close(fd_); }
  Folder(const Folder&) = delete;
  Folder& operator=(const Folder&) = delete;

  // A new file of that name (O_EXCL: never one that exists, never through a link).
  int create(const std::string& name) const {
    const int fd = ::openat(fd_, name.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0640);
    if (fd < 0) refuse("cannot write " + quoteName(name) + ": " + std::strerror(errno));
    return fd;
  }

 private:
  int fd_;
};

class OutputFile {
 public:
  OutputFile(const Folder& folder, std::string name) : name_(std::move(name)), fd_(folder.create(name_)) {}
  ~OutputFile() {
    if (fd_ >= 0) ::close(fd_);
  }
  OutputFile(const OutputFile&) = delete;
  OutputFile& operator=(const OutputFile&) = delete;

  void write(const char* data, std::size_t bytes) {
    while (bytes > 0) {
      const ssize_t n = ::write(fd_, data, bytes);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) refuse("cannot write " + quoteName(name_) + ": " + std::strerror(errno));
      data += n;
      bytes -= static_cast<std::size_t>(n);
    }
  }
  // The files must survive a crash once their bag is in the store.
  void close() {
    const bool synced = ::fsync(fd_) == 0;
    const int error = errno;
    ::close(fd_);
    fd_ = -1;
    if (!synced) refuse("cannot write " + quoteName(name_) + ": " + std::strerror(error));
  }

 private:
  std::string name_;
  int fd_;
};

// Names kept so far, by their written name: a second entry that would be written under one is refused.
class NameSet {
 public:
  void add(const std::string& written, std::string_view path) {
    const auto [it, added] = names_.emplace(written, std::string(path));
    if (!added) {
      refuse("two entries would both be written as " + quoteName(written) + " (" + quoteName(it->second) + " and " +
             quoteName(path) + "): the files of one upload need distinct names");
    }
  }

 private:
  std::map<std::string, std::string> names_;
};

struct ZipEntry {
  std::string path;
  std::optional<std::string> name;  // nullopt: passed over
  std::uint16_t flags = 0;
  std::uint16_t method = 0;
  std::uint32_t crc = 0;
  std::uint64_t compressedBytes = 0;
  std::uint64_t bytes = 0;
  std::uint64_t headerOffset = 0;
  std::uint64_t dataOffset = 0;  // after the local header
};

void inflateEntry(std::string_view data, const ZipEntry& entry, OutputFile& out) {
  z_stream stream{};
  if (inflateInit2(&stream, -MAX_WBITS) != Z_OK) refuse("cannot start inflating " + quoteName(entry.path));
  const std::unique_ptr<z_stream, int (*)(z_stream*)> guard(&stream, inflateEnd);
  stream.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  stream.avail_in = static_cast<uInt>(data.size());
  std::vector<char> buffer(kChunkBytes);
  std::uint64_t produced = 0;
  std::uint32_t crc = static_cast<std::uint32_t>(crc32(0L, Z_NULL, 0));
  int status = Z_OK;
  while (status != Z_STREAM_END) {
    stream.next_out = reinterpret_cast<Bytef*>(buffer.data());
    stream.avail_out = static_cast<uInt>(buffer.size());
    status = inflate(&stream, Z_NO_FLUSH);
    if (status == Z_BUF_ERROR) refuse(quoteName(entry.path) + " is truncated");
    if (status != Z_OK && status != Z_STREAM_END) {
      refuse(quoteName(entry.path) + " does not inflate (" + (stream.msg ? stream.msg : "damaged data") + ")");
    }
    const std::size_t n = buffer.size() - stream.avail_out;
    if (n > entry.bytes - produced) {
      refuse(quoteName(entry.path) + " inflates to more than the " + std::to_string(entry.bytes) +
             " bytes its directory entry states");
    }
    out.write(buffer.data(), n);
    crc = static_cast<std::uint32_t>(crc32(crc, reinterpret_cast<const Bytef*>(buffer.data()), static_cast<uInt>(n)));
    produced += n;
  }
  if (produced != entry.bytes) {
    refuse(quoteName(entry.path) + " inflates to " + std::to_string(produced) + " bytes, its directory entry states " +
           std::to_string(entry.bytes));
  }
  if (crc != entry.crc) refuse(quoteName(entry.path) + " fails its CRC-32 check (damaged)");
}

}  // namespace

std::optional<std::string> uploadedFileName(std::string_view path) {
  if (path.empty()) refuse("an entry has an empty name");
  if (path.size() > UploadArchiveLimits::kMaxPathBytes) {
    refuse("the entry name " + quoteName(path) + " is " + std::to_string(path.size()) + " bytes long, more than " +
           std::to_string(UploadArchiveLimits::kMaxPathBytes));
  }
  if (const auto problem = unprintable(path)) refuse("the entry name " + quoteName(path) + " " + *problem);
  if (path.find('\\') != std::string_view::npos) {
    refuse("the entry name " + quoteName(path) + " holds a backslash (a Windows path): use '/' between folders");
  }
  if (path.front() == '/') refuse("the entry name " + quoteName(path) + " is absolute");
  if (path.size() >= 2 && path[1] == ':') refuse("the entry name " + quoteName(path) + " starts with a drive letter");
  const bool folder = path.back() == '/';
  if (folder) path.remove_suffix(1);
  std::vector<std::string_view> parts;
  for (std::size_t start = 0; start <= path.size();) {
    const std::size_t end = std::min(path.find('/', start), path.size());
    const std::string_view part = path.substr(start, end - start);
    if (part.empty()) refuse("the entry name " + quoteName(path) + " has an empty folder name ('//')");
    if (part == "..") refuse("the entry name " + quoteName(path) + " climbs out of the archive ('..')");
    if (part == ".") refuse("the entry name " + quoteName(path) + " has a '.' folder");
    parts.push_back(part);
    start = end + 1;
  }
  if (parts.size() > static_cast<std::size_t>(UploadArchiveLimits::kMaxFolderDepth) + 1) {
    refuse("the entry name " + quoteName(path) + " is nested more than " +
           std::to_string(UploadArchiveLimits::kMaxFolderDepth) + " folders deep");
  }
  if (folder) return std::nullopt;
  const std::string_view name = parts.back();
  if (name.size() > UploadArchiveLimits::kMaxNameBytes) {
    refuse("the file name " + quoteName(name) + " is " + std::to_string(name.size()) + " bytes long, more than " +
           std::to_string(UploadArchiveLimits::kMaxNameBytes));
  }
  if (parts.front() == "__MACOSX" || name.front() == '.' || equalsIgnoringCase(name, "DICOMDIR")) return std::nullopt;
  return std::string(name);
}

bool looksLikeZip(std::string_view bytes) {
  return bytes.size() >= 4 && (u32(bytes, 0) == kLocalHeaderSignature || u32(bytes, 0) == kEndSignature);
}

std::vector<WrittenFile> extractZip(std::string_view archive, const std::filesystem::path& folder,
                                    const UploadArchiveLimits& limits) {
  if (archive.size() < kEndRecordBytes) refuse("not a zip archive (too short)");
  // The end record: the last one whose comment reaches exactly to the end of the archive.
  std::optional<std::size_t> end;
  const std::size_t lowest = archive.size() > kEndRecordBytes + kMaxCommentBytes
                                 ? archive.size() - kEndRecordBytes - kMaxCommentBytes
                                 : 0;
  for (std::size_t at = archive.size() - kEndRecordBytes + 1; at-- > lowest;) {
    if (u32(archive, at) == kEndSignature && at + kEndRecordBytes + u16(archive, at + 20) == archive.size()) {
      end = at;
      break;
    }
  }
  if (!end) refuse("not a zip archive (no end of central directory record)");
  if (*end >= kZip64LocatorBytes && u32(archive, *end - kZip64LocatorBytes) == kZip64LocatorSignature) {
    refuse("Zip64 archives are not taken (no scan upload needs entries or archives over 4 GiB)");
  }
  const std::uint16_t disk = u16(archive, *end + 4), directoryDisk = u16(archive, *end + 6);
  const std::uint16_t entriesHere = u16(archive, *end + 8), entryCount = u16(archive, *end + 10);
  const std::uint32_t directoryBytes = u32(archive, *end + 12), directoryOffset = u32(archive, *end + 16);
  if (entryCount == 0xffff || directoryBytes == 0xffffffffu || directoryOffset == 0xffffffffu) {
    refuse("Zip64 archives are not taken (no scan upload needs entries or archives over 4 GiB)");
  }
  if (disk != 0 || directoryDisk != 0 || entriesHere != entryCount) refuse("split (multi-disk) zip archives are not taken");
  if (entryCount > limits.maxFiles) {
    refuse("the archive holds " + std::to_string(entryCount) + " entries, more than the " +
           std::to_string(limits.maxFiles) + " an upload may hold");
  }
  if (static_cast<std::uint64_t>(directoryOffset) + directoryBytes != *end) {
    refuse("the central directory does not end where the end record begins (damaged, or data before the archive)");
  }

  std::vector<ZipEntry> entries;
  NameSet names;
  std::uint64_t expanded = 0;
  std::size_t at = directoryOffset;
  for (std::size_t i = 0; i < entryCount; ++i) {
    const std::string where = "entry " + std::to_string(i + 1);
    if (at + kCentralHeaderBytes > *end || u32(archive, at) != kCentralHeaderSignature) {
      refuse(where + ": the central directory is damaged");
    }
    ZipEntry e;
    const std::uint16_t madeBy = u16(archive, at + 4);
    e.flags = u16(archive, at + 8);
    e.method = u16(archive, at + 10);
    e.crc = u32(archive, at + 16);
    const std::uint32_t compressed = u32(archive, at + 20), size = u32(archive, at + 24);
    const std::uint16_t nameBytes = u16(archive, at + 28), extraBytes = u16(archive, at + 30),
                        commentBytes = u16(archive, at + 32), startDisk = u16(archive, at + 34);
    const std::uint32_t external = u32(archive, at + 38), offset = u32(archive, at + 42);
    const std::size_t next = at + kCentralHeaderBytes + nameBytes + extraBytes + commentBytes;
    if (next > *end) refuse(where + ": the central directory is damaged");
    e.path.assign(archive.substr(at + kCentralHeaderBytes, nameBytes));
    at = next;
    e.name = uploadedFileName(e.path);
    const std::string entry = quoteName(e.path);
    if (compressed == 0xffffffffu || size == 0xffffffffu || offset == 0xffffffffu || startDisk == 0xffff) {
      refuse(entry + " needs Zip64, which is not taken");
    }
    if ((e.flags & (kFlagEncrypted | kFlagStrongEncryption)) != 0) refuse(entry + " is encrypted");
    if ((madeBy >> 8) == kMadeByUnix) {
      const std::uint32_t type = (external >> 16) & S_IFMT;
      if (type == S_IFLNK) refuse(entry + " is a symbolic link");
      if (type != 0 && type != S_IFREG && type != S_IFDIR) refuse(entry + " is not a regular file");
    }
    e.compressedBytes = compressed;
    e.bytes = size;
    e.headerOffset = offset;
    if (e.name) {
      if (e.method != kMethodStored && e.method != kMethodDeflate) {
        refuse(entry + " is compressed with method " + std::to_string(e.method) + "; only stored (0) and deflate (8) are taken");
      }
      if (e.method == kMethodStored && e.compressedBytes != e.bytes) {
        refuse(entry + " is stored, but its compressed and uncompressed sizes differ");
      }
      if (e.method == kMethodDeflate &&
          static_cast<double>(e.bytes) > limits.maxExpansionRatio * static_cast<double>(std::max<std::uint64_t>(e.compressedBytes, 1))) {
        refuse(entry + " claims to inflate " + std::to_string(e.compressedBytes) + " bytes to " + std::to_string(e.bytes) +
               ", more than " + std::to_string(static_cast<long long>(limits.maxExpansionRatio)) +
               " times its size (a zip bomb?)");
      }
      expanded += e.bytes;
      if (expanded > limits.maxExpandedBytes) {
        refuse("the archive's files expand to more than the " + std::to_string(limits.maxExpandedBytes) +
               " bytes an upload may hold");
      }
      names.add(*e.name, e.path);
    }
    entries.push_back(std::move(e));
  }

  // Each local header agrees with its directory entry, and no two entries share a byte (overlapping entries make
  // a small archive inflate to many large files).
  std::vector<std::pair<std::uint64_t, std::uint64_t>> spans;
  for (ZipEntry& e : entries) {
    const std::string entry = quoteName(e.path);
    const std::uint64_t h = e.headerOffset;
    if (h + kLocalHeaderBytes > directoryOffset || u32(archive, h) != kLocalHeaderSignature) {
      refuse(entry + ": its local header is missing or damaged");
    }
    const std::uint16_t nameBytes = u16(archive, h + 26), extraBytes = u16(archive, h + 28);
    if (h + kLocalHeaderBytes + nameBytes + extraBytes > directoryOffset ||
        archive.substr(h + kLocalHeaderBytes, nameBytes) != e.path) {
      refuse(entry + ": its local header names another file than the central directory");
    }
    if (u16(archive, h + 8) != e.method || (u16(archive, h + 6) & (kFlagEncrypted | kFlagStrongEncryption)) != 0) {
      refuse(entry + ": its local header disagrees with the central directory");
    }
    e.dataOffset = h + kLocalHeaderBytes + nameBytes + extraBytes;
    if (e.dataOffset + e.compressedBytes > directoryOffset) refuse(entry + ": its data reach past the archive's files");
    spans.emplace_back(h, e.dataOffset + e.compressedBytes);
  }
  std::sort(spans.begin(), spans.end());
  for (std::size_t i = 1; i < spans.size(); ++i) {
    if (spans[i].first < spans[i - 1].second) refuse("two entries share bytes of the archive (overlapping entries)");
  }

  const Folder out(folder);
  std::vector<WrittenFile> written;
  for (const ZipEntry& e : entries) {
    if (!e.name) continue;
    OutputFile file(out, *e.name);
    const std::string_view data = archive.substr(e.dataOffset, e.compressedBytes);
    if (e.method == kMethodStored) {
      const auto crc = static_cast<std::uint32_t>(
          crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(data.data()), static_cast<uInt>(data.size())));
      if (crc != e.crc) refuse(quoteName(e.path) + " fails its CRC-32 check (damaged)");
      file.write(data.data(), data.size());
    } else {
      inflateEntry(data, e, file);
    }
    file.close();
    written.push_back(WrittenFile{*e.name, e.bytes});
  }
  if (written.empty()) refuse("the archive holds no files");
  return written;
}

std::vector<WrittenFile> writeUploadedFiles(const std::vector<UploadedFile>& files, const std::filesystem::path& folder,
                                            const UploadArchiveLimits& limits) {
  if (files.size() > limits.maxFiles) {
    refuse("the upload holds " + std::to_string(files.size()) + " files, more than the " +
           std::to_string(limits.maxFiles) + " it may hold");
  }
  NameSet names;
  std::uint64_t total = 0;
  std::vector<std::pair<std::string, const UploadedFile*>> kept;
  for (const UploadedFile& f : files) {
    const std::optional<std::string> name = uploadedFileName(f.path);
    if (!name) continue;
    names.add(*name, f.path);
    total += f.bytes.size();
    if (total > limits.maxExpandedBytes) {
      refuse("the upload's files hold more than the " + std::to_string(limits.maxExpandedBytes) + " bytes it may hold");
    }
    kept.emplace_back(*name, &f);
  }
  if (kept.empty()) refuse("the upload holds no files");
  const Folder out(folder);
  std::vector<WrittenFile> written;
  for (const auto& [name, f] : kept) {
    OutputFile file(out, name);
    file.write(f->bytes.data(), f->bytes.size());
    file.close();
    written.push_back(WrittenFile{name, f->bytes.size()});
  }
  return written;
}

}  // namespace unveil

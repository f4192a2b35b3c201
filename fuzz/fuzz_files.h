// The fuzz targets' files: a private folder per process, and an input split into a small tree of files in it.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace unveil::fuzz {

// Between the files of one input: the first file is the one loaded, the others are named d1, d2, ...
inline constexpr std::string_view kFileSeparator = "\n--unveil-file--\n";
inline constexpr std::size_t kMaxFiles = 8;

// A folder of this process's own under the temporary directory, emptied before each input and removed at exit.
class PrivateFolder {
 public:
  PrivateFolder() {
    std::string pattern = (std::filesystem::temp_directory_path() / "unveil-fuzz-XXXXXX").string();
    if (!::mkdtemp(pattern.data())) std::abort();
    path_ = pattern;
  }
  ~PrivateFolder() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  PrivateFolder(const PrivateFolder&) = delete;
  PrivateFolder& operator=(const PrivateFolder&) = delete;

  // Empties the folder and returns a fresh sub-folder for this input (the root a load is confined to).
  const std::filesystem::path& fresh() {
    std::error_code ec;
    std::filesystem::remove_all(path_ / "root", ec);
    std::filesystem::create_directories(path_ / "root", ec);
    root_ = path_ / "root";
    return root_;
  }

 private:
  std::filesystem::path path_;
  std::filesystem::path root_;
};

inline PrivateFolder& privateFolder() {
  static PrivateFolder folder;
  return folder;
}

inline void writeFile(const std::filesystem::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// The input as files in `folder`: the parts between separators are named after `names` in order, then d1, d2, ...
// (at most kMaxFiles parts; the rest stays in the last one). Returns the path of the first file.
inline std::filesystem::path writeTree(const std::filesystem::path& folder, const std::uint8_t* data, std::size_t size,
                                       const std::vector<std::string>& names) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  std::vector<std::string_view> parts;
  std::size_t start = 0;
  while (parts.size() + 1 < kMaxFiles) {
    const std::size_t at = input.find(kFileSeparator, start);
    if (at == std::string_view::npos) break;
    parts.push_back(input.substr(start, at - start));
    start = at + kFileSeparator.size();
  }
  parts.push_back(input.substr(start));
  for (std::size_t i = 0; i < parts.size(); ++i) {
    writeFile(folder / (i < names.size() ? names[i] : "d" + std::to_string(i)), parts[i]);
  }
  return folder / names.at(0);
}

}  // namespace unveil::fuzz

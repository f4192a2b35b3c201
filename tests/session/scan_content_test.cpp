// A scan's content hash: a file's own SHA-256, a folder's independent of its files' names and order.
#include "session/scan_content.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

namespace unveil::session {
namespace {

namespace fs = std::filesystem;

class ScanContentTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::random_device random;
    dir_ = fs::temp_directory_path() / ("unveil-scan-content-" + std::to_string(random()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path write(const std::string& name, const std::string& bytes) {
    const fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << bytes;
    return p;
  }
  fs::path dir_;
};

TEST_F(ScanContentTest, AFileIsItsOwnSha256) {
  // The digest `sha256sum` prints for "abc" (FIPS 180-2's example).
  EXPECT_EQ(scanContentSha256({write("a.nrrd", "abc")}),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(scanContentSha256({write("empty.nrrd", "")}),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  // Larger than one read buffer: the same digest as the bytes hashed whole would give, and not the prefix's.
  const std::string big(3 * (1 << 20) + 17, 'x');
  const std::string whole = scanContentSha256({write("big.raw", big)});
  EXPECT_NE(whole, scanContentSha256({write("big-prefix.raw", big.substr(0, 1 << 20))}));
  EXPECT_EQ(whole, scanContentSha256({write("big-copy.raw", big)}));
}

TEST_F(ScanContentTest, AFolderIsTheSameWhateverItsFilesAreCalledOrListed) {
  const auto a = write("slice-1.dcm", "first slice"), b = write("slice-2.dcm", "second slice");
  const auto c = write("IM0002", "first slice"), d = write("IM0001", "second slice");
  const std::string series = scanContentSha256({a, b});
  EXPECT_EQ(series.size(), 64u);
  EXPECT_EQ(scanContentSha256({b, a}), series);
  EXPECT_EQ(scanContentSha256({c, d}), series) << "renamed slices";
  EXPECT_NE(scanContentSha256({a}), series);
  EXPECT_NE(scanContentSha256({a, write("slice-3.dcm", "second slice!")}), series);
  EXPECT_THROW(scanContentSha256({dir_ / "missing.dcm"}), std::runtime_error);
  EXPECT_THROW(scanContentSha256({}), std::runtime_error);
}

}  // namespace
}  // namespace unveil::session

// Uploads of several files: zip archives built here byte by byte (stored and deflated entries, and every hostile
// form: climbing names, duplicates, too many entries, bombs by size, ratio and lying sizes, overlapping entries,
// bad CRCs, encryption, links, Zip64) are written flat into their folder or refused naming the entry and the
// reason, with nothing written outside the folder.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <zlib.h>

#include <fstream>
#include <optional>
#include <sstream>

#include "render/io/upload_archive.h"
#include "tests/io/io_test_util.h"

namespace unveil {
namespace {

using test::ScratchDir;

std::string le16(std::uint32_t v) { return {static_cast<char>(v & 0xff), static_cast<char>((v >> 8) & 0xff)}; }
std::string le32(std::uint32_t v) { return le16(v & 0xffff) + le16(v >> 16); }

std::string deflateRaw(const std::string& data) {
  z_stream s{};
  deflateInit2(&s, Z_BEST_COMPRESSION, Z_DEFLATED, -MAX_WBITS, 8, Z_DEFAULT_STRATEGY);
  std::string out(deflateBound(&s, static_cast<uLong>(data.size())), '\0');
  s.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  s.avail_in = static_cast<uInt>(data.size());
  s.next_out = reinterpret_cast<Bytef*>(out.data());
  s.avail_out = static_cast<uInt>(out.size());
  deflate(&s, Z_FINISH);
  out.resize(s.total_out);
  deflateEnd(&s);
  return out;
}

std::uint32_t crcOf(const std::string& data) {
  return static_cast<std::uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(data.data()), static_cast<uInt>(data.size())));
}

struct Entry {
  Entry(std::string n, std::string d, bool deflate = true) : name(std::move(n)), data(std::move(d)), deflated(deflate) {}
  std::string name;
  std::string data;
  bool deflated = true;
  std::uint16_t flags = 0;
  std::optional<std::uint16_t> method;       // overrides stored/deflate in both headers
  std::optional<std::uint32_t> statedSize;   // a lie about the uncompressed size
  std::optional<std::uint32_t> crc;          // a lie about the CRC
  std::uint32_t unixMode = 0100644;          // the external attributes' file type and mode
  std::optional<std::string> localName;      // another name in the local header
};

struct Built {
  std::string bytes;
  std::vector<std::uint32_t> offsets;  // of each local header
};

// A zip archive: local headers and data, the central directory, the end record. `patchDirectory` may change the
// central directory entries' offsets (to make entries overlap) before they are written.
Built buildZip(const std::vector<Entry>& entries, const std::function<void(std::vector<std::uint32_t>&)>& patchOffsets = {},
               std::optional<std::uint16_t> statedCount = std::nullopt) {
  Built b;
  std::vector<std::string> compressed;
  for (const Entry& e : entries) {
    const std::string data = e.deflated ? deflateRaw(e.data) : e.data;
    compressed.push_back(data);
    const std::uint16_t method = e.method.value_or(e.deflated ? 8 : 0);
    const std::string local = e.localName.value_or(e.name);
    b.offsets.push_back(static_cast<std::uint32_t>(b.bytes.size()));
    b.bytes += le32(0x04034b50) + le16(20) + le16(e.flags) + le16(method) + le16(0) + le16(0) +
               le32(e.crc.value_or(crcOf(e.data))) + le32(static_cast<std::uint32_t>(data.size())) +
               le32(e.statedSize.value_or(static_cast<std::uint32_t>(e.data.size()))) +
               le16(static_cast<std::uint32_t>(local.size())) + le16(0) + local + data;
  }
  std::vector<std::uint32_t> offsets = b.offsets;
  if (patchOffsets) patchOffsets(offsets);
  const std::uint32_t directoryOffset = static_cast<std::uint32_t>(b.bytes.size());
  std::string directory;
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const Entry& e = entries[i];
    const std::uint16_t method = e.method.value_or(e.deflated ? 8 : 0);
    directory += le32(0x02014b50) + le16(0x031e) + le16(20) + le16(e.flags) + le16(method) + le16(0) + le16(0) +
                 le32(e.crc.value_or(crcOf(e.data))) + le32(static_cast<std::uint32_t>(compressed[i].size())) +
                 le32(e.statedSize.value_or(static_cast<std::uint32_t>(e.data.size()))) +
                 le16(static_cast<std::uint32_t>(e.name.size())) + le16(0) + le16(0) + le16(0) + le16(0) +
                 le32(e.unixMode << 16) + le32(offsets[i]) + e.name;
  }
  const std::uint16_t count = statedCount.value_or(static_cast<std::uint16_t>(entries.size()));
  b.bytes += directory + le32(0x06054b50) + le16(0) + le16(0) + le16(count) + le16(count) +
             le32(static_cast<std::uint32_t>(directory.size())) + le32(directoryOffset) + le16(0);
  return b;
}

std::string readFile(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::size_t filesIn(const std::filesystem::path& folder) {
  return static_cast<std::size_t>(std::distance(std::filesystem::directory_iterator(folder), std::filesystem::directory_iterator()));
}

// The refusal's message, which must hold every needle.
void expectRefused(const std::function<void()>& extract, std::initializer_list<std::string> needles) {
  try {
    extract();
    ADD_FAILURE() << "expected an UploadArchiveError";
  } catch (const UploadArchiveError& e) {
    for (const std::string& needle : needles) EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

class UploadArchive : public ::testing::Test {
 protected:
  UploadArchive() { std::filesystem::create_directory(folder()); }
  std::filesystem::path folder() const { return dir_ / "upload"; }
  std::vector<WrittenFile> extract(const Built& zip) { return extractZip(zip.bytes, folder(), limits_); }
  void expectZipRefused(const Built& zip, std::initializer_list<std::string> needles) {
    expectRefused([&] { extract(zip); }, needles);
  }

  ScratchDir dir_;
  UploadArchiveLimits limits_;
};

TEST_F(UploadArchive, StoredAndDeflatedFilesAreWrittenFlatAndIndexesAndForksPassedOver) {
  const std::string slice(3000, 'a');
  const Built zip = buildZip({{"series/", ""},
                              {"series/0001.dcm", slice + "1"},
                              {"series/0002.dcm", "second slice", false},
                              {"__MACOSX/series/._0001.dcm", "fork"},
                              {"DICOMDIR", "index"},
                              {"series/.DS_Store", "finder"}});
  const auto written = extract(zip);
  ASSERT_EQ(written.size(), 2u);
  EXPECT_EQ(written[0].name, "0001.dcm");
  EXPECT_EQ(written[0].bytes, slice.size() + 1);
  EXPECT_EQ(readFile(folder() / "0001.dcm"), slice + "1");
  EXPECT_EQ(readFile(folder() / "0002.dcm"), "second slice");
  EXPECT_EQ(filesIn(folder()), 2u);
  EXPECT_TRUE(looksLikeZip(zip.bytes));
  EXPECT_FALSE(looksLikeZip("DICM"));
}

TEST_F(UploadArchive, NamesThatClimbOutOrAreNoPlainPathsAreRefused) {
  const std::vector<std::pair<std::string, std::string>> cases{
      {"../evil.dcm", "climbs out"},         {"a/../../evil.dcm", "climbs out"},
      {"/etc/evil.dcm", "is absolute"},      {"C:/evil.dcm", "drive letter"},
      {"a\\..\\evil.dcm", "backslash"},      {"a//evil.dcm", "empty folder name"},
      {"./evil.dcm", "'.' folder"},          {std::string("ev\nil.dcm"), "control character"},
      {std::string("ev\xff" "il.dcm"), "not UTF-8"}, {std::string(201, 'x'), "more than 200"}};
  for (const auto& [name, needle] : cases) {
    SCOPED_TRACE(name);
    expectZipRefused(buildZip({{"fine.dcm", "ok"}, {name, "payload"}}), {needle});
    // Refused before a byte is written: neither the good entry nor anything beside the folder.
    EXPECT_EQ(filesIn(folder()), 0u);
    EXPECT_FALSE(std::filesystem::exists(dir_ / "evil.dcm"));
  }
  std::string deep;
  for (int i = 0; i < UploadArchiveLimits::kMaxFolderDepth + 1; ++i) deep += "d/";
  expectZipRefused(buildZip({{deep + "x.dcm", "x"}}), {"nested more than 16 folders"});
}

TEST_F(UploadArchive, TwoEntriesOfOneNameAreRefused) {
  expectZipRefused(buildZip({{"a/1.dcm", "x"}, {"b/1.dcm", "y"}}), {"both be written as '1.dcm'", "'a/1.dcm'", "'b/1.dcm'"});
  expectZipRefused(buildZip({{"1.dcm", "x"}, {"1.dcm", "x"}}), {"both be written as '1.dcm'"});
  EXPECT_EQ(filesIn(folder()), 0u);
}

TEST_F(UploadArchive, TooManyEntriesAreRefusedBeforeTheyAreRead) {
  limits_.maxFiles = 3;
  expectZipRefused(buildZip({{"1", "a"}, {"2", "b"}, {"3", "c"}, {"4", "d"}}), {"holds 4 entries, more than the 3"});
  // The stated count is what is checked, before any entry is parsed.
  expectZipRefused(buildZip({{"1", "a"}}, {}, 60000), {"holds 60000 entries"});
  limits_.maxFiles = 4;
  EXPECT_EQ(extract(buildZip({{"1", "a"}, {"2", "b"}, {"3", "c"}, {"4", "d"}})).size(), 4u);
}

TEST_F(UploadArchive, BombsAreRefusedBySizeRatioAndLyingSizes) {
  const std::string zeros(8 << 20, '\0');
  // The total: each entry fine, together more than the upload may expand to.
  limits_.maxExpandedBytes = 12 << 20;
  expectZipRefused(buildZip({{"1.dcm", zeros}, {"2.dcm", zeros}}), {"expand to more than the 12582912 bytes"});
  EXPECT_EQ(filesIn(folder()), 0u);
  // The ratio of one entry (zeros deflate about a thousand times).
  limits_.maxExpandedBytes = UploadArchiveLimits::kDefaultMaxExpandedBytes;
  limits_.maxExpansionRatio = 100;
  expectZipRefused(buildZip({{"1.dcm", zeros}}), {"'1.dcm' claims to inflate", "more than 100 times", "zip bomb"});
  // An entry that states a small size and inflates to more stops at its stated size.
  limits_.maxExpansionRatio = LoadOptions::kDefaultMaxExpansionRatio;
  Entry liar{"liar.dcm", std::string(1 << 20, 'z')};
  liar.statedSize = 1000;
  expectZipRefused(buildZip({liar}), {"'liar.dcm' inflates to more than the 1000 bytes"});
  EXPECT_LE(std::filesystem::file_size(folder() / "liar.dcm"), 1000u);
  // And one that states more than it holds is short.
  std::filesystem::remove_all(folder());
  std::filesystem::create_directory(folder());
  Entry shortOne{"short.dcm", std::string(5000, 'z')};
  shortOne.statedSize = 6000;
  expectZipRefused(buildZip({shortOne}), {"'short.dcm' inflates to 5000 bytes", "states 6000"});
}

TEST_F(UploadArchive, EntriesSharingBytesAreRefused) {
  // The second entry's header sits inside the first entry's stored data (a small archive that inflates to many
  // large files): both local headers are valid, the directory points into the first entry.
  const std::string inner = "PK-inner-payload";
  Built zip = buildZip({{"outer.dcm", std::string(200, 'o'), false}, {"inner.dcm", inner, false}},
                       [](std::vector<std::uint32_t>& offsets) { offsets[0] = offsets[1] - 10; });
  // Offsets are patched in the directory only, so the first one now points 10 bytes before the second's header:
  // not a header any more, which is refused on its own.
  expectZipRefused(zip, {"'outer.dcm': its local header is missing or damaged"});
  // A real overlap: the first entry's stored data hold the second's header and data.
  const Built second = buildZip({{"inner.dcm", inner, false}});
  const std::string innerRecord = second.bytes.substr(0, second.bytes.find(std::string("PK\1\2", 4)));
  Entry outer{"outer.dcm", innerRecord, false};
  Built overlapping = buildZip({outer, {"inner.dcm", inner, false}}, [&](std::vector<std::uint32_t>& offsets) {
    offsets[1] = 30 + static_cast<std::uint32_t>(outer.name.size());  // inside outer's data
  });
  expectZipRefused(overlapping, {"share bytes"});
  EXPECT_EQ(filesIn(folder()), 0u);
}

TEST_F(UploadArchive, DamagedEncryptedLinkedAndUnknownEntriesAreRefused) {
  Entry badCrc{"crc.dcm", "some data"};
  badCrc.crc = 12345;
  expectZipRefused(buildZip({badCrc}), {"'crc.dcm' fails its CRC-32 check"});
  Entry storedBadCrc{"crc2.dcm", "some data", false};
  storedBadCrc.crc = 1;
  expectZipRefused(buildZip({storedBadCrc}), {"'crc2.dcm' fails its CRC-32 check"});
  // A CRC is known only once the entry is written: the caller removes the folder of a refused upload.
  std::filesystem::remove_all(folder());
  std::filesystem::create_directory(folder());
  Entry encrypted{"secret.dcm", "x"};
  encrypted.flags = 1;
  expectZipRefused(buildZip({encrypted}), {"'secret.dcm' is encrypted"});
  Entry bzip{"b.dcm", "x"};
  bzip.method = 12;
  expectZipRefused(buildZip({bzip}), {"'b.dcm' is compressed with method 12"});
  Entry link{"link.dcm", "/etc/passwd", false};
  link.unixMode = 0120777;
  expectZipRefused(buildZip({link}), {"'link.dcm' is a symbolic link"});
  Entry fifo{"fifo.dcm", "", false};
  fifo.unixMode = 0010644;
  expectZipRefused(buildZip({fifo}), {"'fifo.dcm' is not a regular file"});
  Entry renamed{"a.dcm", "x"};
  renamed.localName = "../b.dcm";
  expectZipRefused(buildZip({renamed}), {"names another file than the central directory"});
  Built zip64 = buildZip({{"a.dcm", "x"}}, {}, 0xffff);
  expectZipRefused(zip64, {"Zip64"});
  const Built whole = buildZip({{"a.dcm", "x"}});
  expectZipRefused(Built{whole.bytes.substr(0, whole.bytes.size() - 5), {}}, {"no end of central directory"});
  expectZipRefused(Built{whole.bytes + "trailing", {}}, {"no end of central directory"});
  expectZipRefused(Built{std::string("PK\5\6") + std::string(18, '\0'), {}}, {"holds no files"});
  EXPECT_EQ(filesIn(folder()), 0u);
}

TEST_F(UploadArchive, FilesGivenOneByOneGetTheSameChecks) {
  const std::string a = "first", b = "second";
  auto written = writeUploadedFiles({{"s/1.dcm", a}, {"s/2.dcm", b}, {".hidden", a}}, folder(), limits_);
  ASSERT_EQ(written.size(), 2u);
  EXPECT_EQ(readFile(folder() / "2.dcm"), b);
  std::filesystem::remove_all(folder());
  std::filesystem::create_directory(folder());
  expectRefused([&] { writeUploadedFiles({{"1.dcm", a}, {"x/1.dcm", b}}, folder(), limits_); }, {"both be written as '1.dcm'"});
  expectRefused([&] { writeUploadedFiles({{"../1.dcm", a}}, folder(), limits_); }, {"climbs out"});
  limits_.maxFiles = 1;
  expectRefused([&] { writeUploadedFiles({{"1.dcm", a}, {"2.dcm", b}}, folder(), limits_); }, {"holds 2 files, more than the 1"});
  limits_.maxFiles = 10;
  limits_.maxExpandedBytes = 8;
  expectRefused([&] { writeUploadedFiles({{"1.dcm", a}, {"2.dcm", b}}, folder(), limits_); }, {"more than the 8 bytes"});
  expectRefused([&] { writeUploadedFiles({{"__MACOSX/._1.dcm", a}}, folder(), limits_); }, {"holds no files"});
  EXPECT_EQ(filesIn(folder()), 0u);
}

}  // namespace
}  // namespace unveil

// Static file resolution: confinement to the web directory, index pages, content types, the placeholder page.
#include "server/static_files.h"

#include <gtest/gtest.h>

#include "server_test_util.h"

namespace unveil::server {
namespace {

TEST(StaticFiles, PlaceholderWithoutAClient) {
  testing::TempDir web("static-empty");
  StaticFiles::File file;
  EXPECT_EQ(StaticFiles(web.path()).lookup("/", file), StaticFiles::Result::kFound);
  EXPECT_NE(file.body.find("unveil"), std::string::npos);
  EXPECT_EQ(file.contentType, "text/html; charset=utf-8");
  EXPECT_EQ(StaticFiles("").lookup("/", file), StaticFiles::Result::kFound);
  EXPECT_EQ(StaticFiles("").lookup("/x.js", file), StaticFiles::Result::kNotFound);
}

TEST(StaticFiles, ServesInsideRefusesOutside) {
  testing::TempDir web("static-web");
  testing::TempDir outside("static-outside");
  std::filesystem::create_directories(web.path() / "css");
  testing::writeFile(web.path() / "index.html", "<p>hi</p>");
  testing::writeFile(web.path() / "css" / "site.css", "p{}");
  testing::writeFile(outside.path() / "secret.txt", "secret");
  std::filesystem::create_symlink(outside.path() / "secret.txt", web.path() / "leak.txt");
  const StaticFiles files(web.path());
  StaticFiles::File file;
  ASSERT_EQ(files.lookup("/", file), StaticFiles::Result::kFound);
  EXPECT_EQ(file.body, "<p>hi</p>");
  ASSERT_EQ(files.lookup("/css/site.css", file), StaticFiles::Result::kFound);
  EXPECT_EQ(file.contentType, "text/css; charset=utf-8");
  ASSERT_EQ(files.lookup("/css/./site.css?x#y", file), StaticFiles::Result::kFound);
  EXPECT_EQ(files.lookup("/css/../../secret.txt", file), StaticFiles::Result::kForbidden);
  EXPECT_EQ(files.lookup("/%2E%2E/secret.txt", file), StaticFiles::Result::kForbidden);
  EXPECT_EQ(files.lookup("/..%2fsecret.txt", file), StaticFiles::Result::kForbidden);
  EXPECT_EQ(files.lookup("/css%5c..%5csecret.txt", file), StaticFiles::Result::kForbidden);
  EXPECT_EQ(files.lookup("/leak.txt", file), StaticFiles::Result::kForbidden);
  EXPECT_EQ(files.lookup("/bad%zz", file), StaticFiles::Result::kNotFound);
  EXPECT_EQ(files.lookup("/missing", file), StaticFiles::Result::kNotFound);
}

TEST(StaticFiles, ContentTypes) {
  EXPECT_EQ(contentTypeFor("a.html"), "text/html; charset=utf-8");
  EXPECT_EQ(contentTypeFor("a.JS"), "text/javascript; charset=utf-8");
  EXPECT_EQ(contentTypeFor("a.svg"), "image/svg+xml");
  EXPECT_EQ(contentTypeFor("a.wasm"), "application/wasm");
  EXPECT_EQ(contentTypeFor("a.bin"), "application/octet-stream");
}

TEST(StaticFiles, PercentDecoding) {
  std::string out;
  EXPECT_TRUE(percentDecode("a%20b%2Fc", out));
  EXPECT_EQ(out, "a b/c");
  EXPECT_FALSE(percentDecode("a%2", out));
  EXPECT_FALSE(percentDecode("a%g0", out));
}

}  // namespace
}  // namespace unveil::server

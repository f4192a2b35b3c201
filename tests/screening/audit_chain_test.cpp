// The audit record's canonical form byte for byte as documented, SHA-256 against a published vector, the export line.
#include "screening/audit_chain.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

namespace unveil::screening {
namespace {

AuditRecord sample() {
  AuditRecord r;
  r.seq = 42;
  r.timeMs = 1'765'000'000'123;
  r.user = "zoë";
  r.role = "screener";
  r.bagId = 7;
  r.action = "bag.decided";
  r.payload = R"({"level":1,"verdict":"clear"})";
  r.prevHash = std::string(kGenesisHash);
  return r;
}

TEST(AuditChain, CanonicalFormIsTheDocumentedBytes) {
  const std::string expected =
      "unveil-audit-v1\n"
      "seq 2\n42\n"
      "time_ms 13\n1765000000123\n"
      "user 4\nzo\xc3\xab\n"
      "role 8\nscreener\n"
      "bag 1\n7\n"
      "action 11\nbag.decided\n"
      "payload 29\n{\"level\":1,\"verdict\":\"clear\"}\n"
      "prev 64\n0000000000000000000000000000000000000000000000000000000000000000\n";
  EXPECT_EQ(auditCanonicalForm(sample()), expected);
  AuditRecord noBag = sample();
  noBag.bagId.reset();
  EXPECT_NE(auditCanonicalForm(noBag).find("\nbag 0\n\naction"), std::string::npos);
}

TEST(AuditChain, HashIsSha256OfTheCanonicalForm) {
  // FIPS 180-2 test vector.
  EXPECT_EQ(sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(auditRecordHash(sample()), sha256Hex(auditCanonicalForm(sample())));
  // Every field is covered: changing any one changes the hash.
  const std::string base = auditRecordHash(sample());
  std::vector<AuditRecord> changed(8, sample());
  changed[0].seq = 43;
  changed[1].timeMs += 1;
  changed[2].user = "zoe";
  changed[3].role = "level2";
  changed[4].bagId = 8;
  changed[5].action = "bag.added";
  changed[6].payload = R"({"level":1,"verdict":"suspect"})";
  changed[7].prevHash[63] = '1';
  for (std::size_t i = 0; i < changed.size(); ++i) EXPECT_NE(auditRecordHash(changed[i]), base) << "field " << i;
  // Length prefixes keep field boundaries: moving a byte from one field to the next is a different record.
  AuditRecord a = sample();
  AuditRecord b = sample();
  a.user = "ab";
  a.role = "c";
  b.user = "a";
  b.role = "bc";
  EXPECT_NE(auditRecordHash(a), auditRecordHash(b));
}

TEST(AuditChain, ExportLineCarriesThePayloadVerbatim) {
  AuditRecord r = sample();
  r.payload = R"({"x":1.5,"y":"é"})";
  r.hash = auditRecordHash(r);
  const std::string line = auditRecordJsonLine(r);
  EXPECT_EQ(line.find('\n'), std::string::npos);
  EXPECT_NE(line.find(R"("payload":{"x":1.5,"y":"é"})"), std::string::npos) << line;
  const auto j = nlohmann::json::parse(line);
  EXPECT_EQ(j.at("seq"), 42);
  EXPECT_EQ(j.at("time"), "2025-12-06T05:46:40.123Z");
  EXPECT_EQ(j.at("bag"), 7);
  EXPECT_EQ(j.at("hash"), r.hash);
  EXPECT_EQ(j.at("payload").dump(), r.payload);
}

TEST(AuditChain, UtcTimes) {
  EXPECT_EQ(formatUtcMs(0), "1970-01-01T00:00:00.000Z");
  EXPECT_EQ(formatUtcMs(951'782'400'999), "2000-02-29T00:00:00.999Z");
  EXPECT_EQ(formatUtcMs(kMaxTimeMs), "9999-12-31T23:59:59.999Z");
}

}  // namespace
}  // namespace unveil::screening

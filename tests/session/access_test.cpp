// Access without sockets: the tokens file and its hostile forms, Argon2id verification and its cache, tokens replaced
// while running, login ids and their expiry, the failure limiter, the file's atomic rewrite and the change records.
#include "session/access.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <random>

#include <nlohmann/json.hpp>

#include "session/token_file.h"

namespace unveil::session {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

std::string tokensJson(const std::vector<json>& entries) { return json{{"tokens", entries}}.dump(); }

json entryFor(const std::string& token, const std::string& user, const std::string& role) {
  return json{{"id", tokenId(token)}, {"user", user}, {"role", role}, {"hash", hashToken(token)}};
}

TEST(Access, RolesHaveNames) {
  for (const Role role : {Role::kScreener, Role::kSupervisor, Role::kAutomation, Role::kAdmin}) {
    EXPECT_EQ(parseRole(roleName(role)), role);
  }
  EXPECT_FALSE(parseRole("root"));
  EXPECT_FALSE(parseRole("Admin"));
  EXPECT_FALSE(parseRole(""));
}

TEST(Access, TokensAreRandomAndShapedToBeFound) {
  const std::string a = newToken(), b = newToken();
  EXPECT_NE(a, b);
  EXPECT_TRUE(a.starts_with("unveil_"));
  EXPECT_FALSE(tokenId(a).empty());
  EXPECT_NE(tokenId(a), tokenId(b));
  for (const char* bad : {"", "unveil_", "unveil_.x", "unveil_id.", "other_id.secret", "unveil_i d.secret",
                          "unveil_id.se/cret"}) {
    EXPECT_TRUE(tokenId(bad).empty()) << bad;
  }
  EXPECT_TRUE(tokenId("unveil_" + std::string(300, 'a') + ".b").empty());
}

TEST(Access, VerifiesTokensAgainstTheirHashOnly) {
  const std::string alice = newToken(), bob = newToken();
  const TokenStore store = TokenStore::fromJson(
      tokensJson({entryFor(alice, "alice", "screener"), entryFor(bob, "bob", "admin")}), "tokens.json");
  EXPECT_EQ(store.size(), 2u);
  EXPECT_EQ(store.verify(alice), (Identity{"alice", Role::kScreener, tokenId(alice)}));
  EXPECT_EQ(store.verify(bob), (Identity{"bob", Role::kAdmin, tokenId(bob)}));
  // A token with a known id but another secret, an unknown id, and text that is no token.
  std::string forged = alice;
  forged.back() = forged.back() == 'A' ? 'B' : 'A';
  EXPECT_FALSE(store.verify(forged));
  EXPECT_FALSE(store.verify(newToken()));
  EXPECT_FALSE(store.verify("Bearer nonsense"));
  EXPECT_FALSE(store.verify(std::string(100'000, 'x')));
}

TEST(Access, AVerifiedTokenIsKnownWithoutArgon2) {
  const std::string token = newToken();
  const TokenStore store = TokenStore::fromJson(tokensJson({entryFor(token, "carol", "automation")}), "t");
  EXPECT_FALSE(store.known(token));
  ASSERT_TRUE(store.verify(token));
  EXPECT_TRUE(store.known(token));
  std::string forged = token;
  forged.back() = forged.back() == 'A' ? 'B' : 'A';
  EXPECT_FALSE(store.verify(forged));
  EXPECT_TRUE(store.known(forged)) << "a failed token is remembered as refused";
  EXPECT_FALSE(store.verify(forged)) << "a failed token is not remembered as good";
}

TEST(Access, RefusesMalformedTokensFiles) {
  const std::string token = newToken();
  const json good = entryFor(token, "alice", "screener");
  auto with = [&](const std::string& key, const json& value) {
    json e = good;
    e[key] = value;
    return tokensJson({e});
  };
  auto without = [&](const std::string& key) {
    json e = good;
    e.erase(key);
    return tokensJson({e});
  };
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"not json", "not JSON"},
      {"[]", "expected"},
      {R"({"tokens": {}})", "expected"},
      {R"({"tokens": [], "extra": 1})", "expected"},
      {R"({"tokens": [42]})", "not an object"},
      {with("role", "root"), "role"},
      {with("user", "al ice"), "user"},
      {with("user", std::string(65, 'a')), "user"},
      {with("hash", "plaintext"), "hash"},
      {with("hash", "$argon2id$" + std::string(200, 'x')), "hash"},
      {with("id", "a/b"), "id"},
      {with("id", 7), "must be a string"},
      {with("extra", "x"), "unknown field"},
      {without("hash"), "missing 'hash'"},
      {without("id"), "missing 'id'"},
      {tokensJson({good, good}), "appears twice"},
      {std::string(TokenStore::kMaxFileBytes + 1, ' '), "larger than"},
  };
  for (const auto& [text, expected] : cases) {
    try {
      TokenStore::fromJson(text, "tokens.json");
      ADD_FAILURE() << "accepted: " << text.substr(0, 200);
    } catch (const AccessError& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("tokens.json"), std::string::npos) << e.what();
    }
  }
}

TEST(Access, LoginsExpireAndCanBeEnded) {
  LoginSessions logins(60s, 3);
  const auto now = LoginSessions::Clock::now();
  const Identity alice{"alice", Role::kSupervisor, "tokA"};
  const std::string id = logins.create(alice, now);
  EXPECT_GE(id.size(), 40u);
  const auto found = logins.find(id, now + 59s);
  ASSERT_TRUE(found);
  EXPECT_EQ(found->user, "alice");
  EXPECT_EQ(found->role, Role::kSupervisor);
  EXPECT_EQ(found->tokenId, "tokA");
  // The login is named by a digest of its id, never by the id (the cookie) itself.
  ASSERT_TRUE(found->login);
  EXPECT_EQ(found->login->digest, sha256Hex(id));
  EXPECT_EQ(found->login->digest.find(id), std::string::npos);
  EXPECT_EQ(found->login->expires, now + 60s);
  EXPECT_TRUE(logins.holds(found->login->digest, now + 59s));
  EXPECT_FALSE(logins.holds(id, now)) << "held by its digest only";
  EXPECT_FALSE(logins.holds(found->login->digest, now + 60s)) << "expired";
  EXPECT_FALSE(logins.find(id, now + 61s));
  const std::string again = logins.create(alice, now);
  EXPECT_NE(again, id);
  const auto removed = logins.remove(again, now);
  ASSERT_TRUE(removed) << "the identity whose login ended";
  EXPECT_EQ(removed->login->digest, sha256Hex(again));
  EXPECT_FALSE(logins.find(again, now));
  EXPECT_FALSE(logins.holds(sha256Hex(again), now));
  EXPECT_FALSE(logins.remove(again, now)) << "ended once";
  const std::string late = logins.create(alice, now);
  EXPECT_FALSE(logins.remove(late, now + 61s)) << "an expired login ends nothing more";
  EXPECT_FALSE(logins.find(late, now));
  EXPECT_FALSE(logins.find("", now));
  EXPECT_FALSE(logins.find(std::string(10'000, 'a'), now));
}

TEST(Access, LoginsAreBoundedOldestFirst) {
  LoginSessions logins(60s, 2);
  const auto now = LoginSessions::Clock::now();
  std::vector<Identity> pushedOut;
  const std::string first = logins.create({"a", Role::kScreener}, now, &pushedOut);
  const std::string second = logins.create({"b", Role::kScreener}, now + 1s, &pushedOut);
  EXPECT_TRUE(pushedOut.empty());
  const std::string third = logins.create({"c", Role::kScreener}, now + 2s, &pushedOut);
  EXPECT_FALSE(logins.find(first, now + 3s));
  EXPECT_TRUE(logins.find(second, now + 3s));
  EXPECT_TRUE(logins.find(third, now + 3s));
  ASSERT_EQ(pushedOut.size(), 1u) << "the login pushed out is told, so that its sessions can end";
  EXPECT_EQ(pushedOut[0].user, "a");
  ASSERT_TRUE(pushedOut[0].login);
  EXPECT_EQ(pushedOut[0].login->digest, sha256Hex(first));
}

TEST(Access, FailuresBlockAClientForTheWindowOnly) {
  FailureLimiter limiter(3, 60s);
  const auto now = FailureLimiter::Clock::now();
  for (int i = 0; i < 3; ++i) {
    EXPECT_FALSE(limiter.blocked("10.0.0.1", now));
    limiter.fail("10.0.0.1", now);
  }
  EXPECT_TRUE(limiter.blocked("10.0.0.1", now + 1s));
  EXPECT_FALSE(limiter.blocked("10.0.0.2", now + 1s)) << "another client is not affected";
  EXPECT_FALSE(limiter.blocked("10.0.0.1", now + 61s));
  limiter.fail("10.0.0.3", now);
  limiter.succeed("10.0.0.3");
  limiter.fail("10.0.0.3", now);
  limiter.fail("10.0.0.3", now);
  EXPECT_FALSE(limiter.blocked("10.0.0.3", now)) << "a success clears the count";
}

TEST(Access, UserNames) {
  EXPECT_TRUE(isValidUserName("alice"));
  EXPECT_TRUE(isValidUserName("a.b-c_d@example.org"));
  EXPECT_FALSE(isValidUserName(""));
  EXPECT_FALSE(isValidUserName("a b"));
  EXPECT_FALSE(isValidUserName("alice\n"));
  EXPECT_FALSE(isValidUserName(std::string(65, 'a')));
  EXPECT_FALSE(isValidUserName("\xc3\xa9"));
}

TEST(Access, ARefusedTokenIsRememberedSoThatItCostsOneHash) {
  const std::string token = newToken();
  const TokenStore store = TokenStore::fromJson(tokensJson({entryFor(token, "ada", "admin")}), "tokens.json");
  std::string forged = token;
  forged.back() = forged.back() == 'A' ? 'B' : 'A';
  EXPECT_FALSE(store.known(forged)) << "a wrong secret for a known id needs a hash the first time";
  EXPECT_FALSE(store.verify(forged));
  EXPECT_TRUE(store.known(forged)) << "the second time it is refused from memory";
  EXPECT_FALSE(store.verify(forged));
  EXPECT_TRUE(store.known("unveil_unknownid.secret")) << "an id the store does not hold is refused without a hash";
  EXPECT_TRUE(store.verify(token));
  EXPECT_TRUE(store.known(token));
}

TokenEntry entryOf(const std::string& token, const std::string& user, Role role, const std::string& note = {}) {
  return TokenEntry{tokenId(token), user, role, hashToken(token), note};
}

TEST(Access, AReplacedStoreForgetsWhatItVerifiedOfTokensThatWentOrChanged) {
  const std::string kept = newToken(), dropped = newToken(), promoted = newToken(), rotated = newToken();
  TokenStore store;
  const TokenEntry rotatedEntry = entryOf(rotated, "rae", Role::kScreener);
  TokenEntry keptEntry = entryOf(kept, "kim", Role::kScreener);
  TokenStore::Changes first = store.replace({keptEntry, entryOf(dropped, "dan", Role::kAdmin),
                                             entryOf(promoted, "pat", Role::kScreener), rotatedEntry});
  EXPECT_EQ(first.added.size(), 4u);
  for (const std::string& token : {kept, dropped, promoted, rotated}) ASSERT_TRUE(store.verify(token));
  for (const std::string& token : {kept, dropped, promoted, rotated}) EXPECT_TRUE(store.known(token));

  // The same ids, but: one gone, one promoted, one with a new secret's hash (same user and role), a note changed.
  const std::string newSecret = "unveil_" + tokenId(rotated) + ".anothersecretaltogether";
  TokenEntry rotatedAgain = rotatedEntry;
  rotatedAgain.hash = hashToken(newSecret);
  const TokenEntry newcomer = entryOf(newToken(), "nia", Role::kSupervisor);
  keptEntry.note = "night shift";
  const TokenStore::Changes changes =
      store.replace({keptEntry, TokenEntry{tokenId(promoted), "pat",
                     Role::kSupervisor, store.entry(tokenId(promoted))->hash, ""}, rotatedAgain, newcomer});
  ASSERT_EQ(changes.removed.size(), 1u);
  EXPECT_EQ(changes.removed[0].id, tokenId(dropped));
  ASSERT_EQ(changes.added.size(), 1u);
  EXPECT_EQ(changes.added[0].user, "nia");
  ASSERT_EQ(changes.changed.size(), 2u) << "a note alone is no change";
  EXPECT_EQ(store.entry(tokenId(kept))->note, "night shift");

  EXPECT_FALSE(store.verify(dropped)) << "a token removed is refused though it was verified before";
  EXPECT_TRUE(store.known(dropped)) << "and refused without a hash: its id names nothing";
  EXPECT_FALSE(store.known(promoted)) << "a changed entry is verified again";
  EXPECT_EQ(store.verify(promoted), (Identity{"pat", Role::kSupervisor, tokenId(promoted)}));
  EXPECT_FALSE(store.verify(rotated)) << "the old secret of an entry with a new hash";
  EXPECT_EQ(store.verify(newSecret), (Identity{"rae", Role::kScreener, tokenId(rotated)}));
  EXPECT_TRUE(store.known(kept)) << "an entry that did not change keeps its verification";
  EXPECT_TRUE(store.current(Identity{"kim", Role::kScreener, tokenId(kept)}));
  EXPECT_FALSE(store.current(Identity{"pat", Role::kScreener, tokenId(promoted)})) << "its role changed";
  EXPECT_FALSE(store.current(Identity{"dan", Role::kAdmin, tokenId(dropped)}));
  EXPECT_TRUE(store.current(Identity{"sue", Role::kSupervisor, ""})) << "signed in without a token";
}

TEST(Access, ATokenIdRefusedBeforeItWasAddedIsCheckedAgainOnceAdded) {
  const std::string token = newToken();
  std::string forged = token;
  forged.back() = forged.back() == 'A' ? 'B' : 'A';
  TokenStore store;
  store.replace({TokenEntry{tokenId(token), "old", Role::kScreener, hashToken(forged), ""}});
  EXPECT_FALSE(store.verify(token)) << "refused against the old hash, and remembered";
  store.replace({entryOf(token, "new", Role::kScreener)});
  EXPECT_FALSE(store.known(token));
  EXPECT_TRUE(store.verify(token));
}

TEST(Access, LoginsOfARevokedTokenEnd) {
  LoginSessions logins(60s, 10);
  const auto now = LoginSessions::Clock::now();
  const std::string a = logins.create({"sam", Role::kScreener, "tokA"}, now);
  const std::string b = logins.create({"sam", Role::kScreener, "tokA"}, now);
  const std::string c = logins.create({"sam", Role::kScreener, "tokB"}, now);
  const std::string proxy = logins.create({"sam", Role::kScreener, ""}, now);
  EXPECT_EQ(logins.removeToken("tokA"), 2u);
  EXPECT_FALSE(logins.find(a, now));
  EXPECT_FALSE(logins.find(b, now));
  EXPECT_TRUE(logins.find(c, now));
  EXPECT_EQ(logins.removeToken(""), 0u) << "an empty id names no token";
  EXPECT_TRUE(logins.find(proxy, now));
}

TEST(Access, SupervisorsManageScreenerTokensAdministratorsAny) {
  const Identity admin{"ada", Role::kAdmin, "a1"};
  const Identity supervisor{"sue", Role::kSupervisor, "s1"};
  const TokenEntry screener{"x1", "sam", Role::kScreener, "", ""};
  const TokenEntry automation{"x2", "scanner", Role::kAutomation, "", ""};
  const TokenEntry own{"s1", "sue", Role::kSupervisor, "", ""};
  EXPECT_TRUE(mayManageToken(admin, automation));
  EXPECT_TRUE(mayManageToken(supervisor, screener));
  EXPECT_FALSE(mayManageToken(supervisor, automation));
  EXPECT_TRUE(mayManageToken(supervisor, own));
  EXPECT_FALSE(mayManageToken(Identity{"sue", Role::kSupervisor, ""}, own)) << "not signed in with it";
  EXPECT_FALSE(mayManageToken(Identity{"sam", Role::kScreener, "x1"}, screener));
  EXPECT_TRUE(isValidTokenNote("night shift, gate B \xc3\xa9"));
  EXPECT_FALSE(isValidTokenNote("line\nbreak"));
  EXPECT_FALSE(isValidTokenNote(std::string(TokenEntry::kMaxNoteBytes + 1, 'n')));
}

std::filesystem::path scratchFolder(const std::string& name) {
  std::random_device random;
  const auto dir = std::filesystem::temp_directory_path() / ("unveil-" + name + "-" + std::to_string(random()));
  std::filesystem::create_directories(dir);
  return dir;
}

TEST(TokensFile, RewritesAtomicallyKeepingTheModeAndTellsVersionsApart) {
  const auto dir = scratchFolder("tokens-file");
  const TokensFile file(dir / "tokens.json");
  EXPECT_THROW(file.read(), AccessError) << "missing";
  EXPECT_FALSE(fileSignature(file.path()));
  const std::vector<TokenEntry> entries{entryOf(newToken(), "sam", Role::kScreener, "gate B"),
                                        entryOf(newToken(), "ada", Role::kAdmin)};
  const FileSignature first = file.write(entries);
  struct stat st {};
  ASSERT_EQ(::stat(file.path().c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u) << "a new file is its owner's only";
  const TokensFile::Contents read = file.read();
  EXPECT_EQ(read.entries, entries);
  EXPECT_EQ(read.signature, first);
  EXPECT_EQ(fileSignature(file.path()), first);
  // The text is the tokens file `unveil token new` writes and the server reads.
  std::ifstream in(file.path());
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(parseTokenEntries(text, "t"), entries);
  EXPECT_EQ(TokenStore::fromJson(text, "t").size(), 2u);

  ::chmod(file.path().c_str(), 0640);
  const FileSignature second = file.write({entries[1]});
  EXPECT_NE(second, first);
  ASSERT_EQ(::stat(file.path().c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0640u) << "the mode of the file it replaced";
  EXPECT_EQ(file.read().entries.size(), 1u);
  std::size_t others = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) others += e.path().filename() != "tokens.json";
  EXPECT_EQ(others, 0u) << "no temporary file is left beside it";
  { std::ofstream(file.path(), std::ios::app) << " trailing garbage"; }
  EXPECT_THROW(file.read(), AccessError);
  std::filesystem::remove_all(dir);
}

// An entry whose hash is never checked (the records do not look at it): no Argon2id time.
TokenEntry listedEntry(const std::string& token, const std::string& user, Role role, const std::string& note = {}) {
  return TokenEntry{tokenId(token), user, role, "$argon2id$v=19$m=65536,t=2,p=1$notchecked", note};
}

TEST(TokenChanges, RecordsSayWhatChangedAndNeverASecret) {
  const std::string token = newToken();
  TokenChange added;
  added.kind = TokenChange::Kind::kAdded;
  added.via = TokenChange::Via::kApi;
  added.changes.added = {listedEntry(token, "sam", Role::kScreener, "gate B")};
  const json a = tokenChangePayload(added);
  EXPECT_EQ(a, (json{{"via", "api"}, {"id", tokenId(token)}, {"user", "sam"}, {"role", "screener"}, {"note", "gate B"}}));
  EXPECT_EQ(tokenChangeActionName(added.kind), "access.token_added");

  TokenChange reloaded;
  reloaded.kind = TokenChange::Kind::kReloaded;
  reloaded.via = TokenChange::Via::kFile;
  for (int i = 0; i < 60; ++i) reloaded.changes.added.push_back(listedEntry(newToken(), "u" + std::to_string(i), Role::kScreener));
  TokenEntry before = listedEntry(token, "sam", Role::kScreener), after = before;
  after.role = Role::kSupervisor;
  reloaded.changes.changed = {{before, after}};
  reloaded.changes.removed = {listedEntry(newToken(), "gone", Role::kAdmin)};
  reloaded.tokens = 61;
  reloaded.loginsEnded = 2;
  const json r = tokenChangePayload(reloaded);
  EXPECT_EQ(tokenChangeActionName(reloaded.kind), "access.tokens_reloaded");
  EXPECT_EQ(r["addedCount"], 60);
  EXPECT_EQ(r["removedCount"], 1);
  EXPECT_EQ(r["changedCount"], 1);
  EXPECT_EQ(r["truncated"], true);
  EXPECT_EQ(r["added"].size() + r["removed"].size() + r["changed"].size(), kMaxTokensListedPerRecord);
  EXPECT_EQ(r["loginsEnded"], 2);
  EXPECT_EQ(reloaded.endedIds().size(), 2u) << "the removed and the changed";
  const std::string text = r.dump() + a.dump();
  EXPECT_EQ(text.find("argon2id"), std::string::npos) << "no hash in a record";
  EXPECT_EQ(text.find(token), std::string::npos) << "no token in a record";
  EXPECT_LE(r.dump().size(), 16u * 1024) << "within the store's payload bound";

  TokenChange failed;
  failed.kind = TokenChange::Kind::kReloadFailed;
  failed.reason = "tokens.json: not JSON \xff\n" + std::string(5000, 'x');
  const json f = tokenChangePayload(failed);
  const std::string reason = f["reason"];
  EXPECT_EQ(reason.rfind("tokens.json: not JSON \\xff\\x0axxx", 0), 0u) << reason;
  EXPECT_LE(reason.size(), 512u);
}

// A pool that runs nothing until the test says so.
struct ManualPool {
  std::vector<std::function<void()>> jobs;
  SecretChecks::Post post() {
    return [this](std::function<void()> job) { jobs.push_back(std::move(job)); };
  }
  void runAll() {
    auto now = std::move(jobs);
    jobs.clear();
    for (auto& job : now) job();
  }
};

TEST(SecretChecks, OneCheckPerTokenIdAndAFewPerSource) {
  ManualPool pool;
  SecretChecks checks(pool.post(), 4, 2);
  int answered = 0;
  const auto check = [] { return std::optional<Identity>(); };
  const auto done = [&](const std::optional<Identity>&) { ++answered; };
  EXPECT_EQ(checks.submit("10.0.0.1", "idA", "digest1", check, done), SecretChecks::Refusal::kNone);
  // Another secret for the same id waits for nobody: it is told to come back.
  EXPECT_EQ(checks.submit("10.0.0.2", "idA", "digest2", check, done), SecretChecks::Refusal::kCredentialBusy);
  EXPECT_EQ(checks.submit("10.0.0.1", "idB", "digest3", check, done), SecretChecks::Refusal::kNone);
  // A third from one address is one too many; another address still gets its check.
  EXPECT_EQ(checks.submit("10.0.0.1", "idC", "digest4", check, done), SecretChecks::Refusal::kSourceBusy);
  EXPECT_EQ(checks.submit("10.0.0.3", "idC", "digest4", check, done), SecretChecks::Refusal::kNone);
  EXPECT_EQ(checks.submit("10.0.0.4", "idD", "digest5", check, done), SecretChecks::Refusal::kNone);
  EXPECT_EQ(checks.submit("10.0.0.5", "idE", "digest6", check, done), SecretChecks::Refusal::kFull);
  EXPECT_EQ(checks.pending(), 4);
  EXPECT_EQ(pool.jobs.size(), 4u);
  EXPECT_EQ(answered, 0);
  pool.runAll();
  EXPECT_EQ(answered, 4);
  EXPECT_EQ(checks.pending(), 0);
  // Once answered, the id and the address are free again.
  EXPECT_EQ(checks.submit("10.0.0.2", "idA", "digest2", check, done), SecretChecks::Refusal::kNone);
  EXPECT_EQ(checks.submit("10.0.0.1", "idC", "digest7", check, done), SecretChecks::Refusal::kNone);
}

TEST(SecretChecks, TheSameTokenTwiceWaitsForOneCheck) {
  ManualPool pool;
  SecretChecks checks(pool.post(), 4, 1);
  int hashes = 0;
  std::vector<std::string> users;
  const auto check = [&] {
    ++hashes;
    return std::optional<Identity>(Identity{"ada", Role::kAdmin});
  };
  const auto done = [&](const std::optional<Identity>& identity) { users.push_back(identity ? identity->user : ""); };
  EXPECT_EQ(checks.submit("10.0.0.1", "idA", "same", check, done), SecretChecks::Refusal::kNone);
  // Same digest: joins, even from an address already at its limit.
  EXPECT_EQ(checks.submit("10.0.0.1", "idA", "same", check, done), SecretChecks::Refusal::kNone);
  EXPECT_EQ(checks.submit("10.0.0.9", "idA", "same", check, done), SecretChecks::Refusal::kNone);
  pool.runAll();
  EXPECT_EQ(hashes, 1);
  EXPECT_EQ(users, (std::vector<std::string>{"ada", "ada", "ada"}));
}

TEST(SecretChecks, ACheckThatThrowsAnswersRefused) {
  ManualPool pool;
  SecretChecks checks(pool.post());
  bool refused = false;
  checks.submit("10.0.0.1", "idA", "d", []() -> std::optional<Identity> { throw std::runtime_error("out of memory"); },
                [&](const std::optional<Identity>& identity) { refused = !identity; });
  pool.runAll();
  EXPECT_TRUE(refused);
  EXPECT_EQ(checks.pending(), 0);
}

}  // namespace
}  // namespace unveil::session

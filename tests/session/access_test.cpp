// Access without sockets: the tokens file and its hostile forms, Argon2id verification and its cache, login ids and
// their expiry, the failure limiter.
#include "session/access.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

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
  EXPECT_EQ(store.verify(alice), (Identity{"alice", Role::kScreener}));
  EXPECT_EQ(store.verify(bob), (Identity{"bob", Role::kAdmin}));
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
  const Identity alice{"alice", Role::kSupervisor};
  const std::string id = logins.create(alice, now);
  EXPECT_GE(id.size(), 40u);
  EXPECT_EQ(logins.find(id, now + 59s), alice);
  EXPECT_FALSE(logins.find(id, now + 61s));
  const std::string again = logins.create(alice, now);
  EXPECT_NE(again, id);
  logins.remove(again);
  EXPECT_FALSE(logins.find(again, now));
  EXPECT_FALSE(logins.find("", now));
  EXPECT_FALSE(logins.find(std::string(10'000, 'a'), now));
}

TEST(Access, LoginsAreBoundedOldestFirst) {
  LoginSessions logins(60s, 2);
  const auto now = LoginSessions::Clock::now();
  const std::string first = logins.create({"a", Role::kScreener}, now);
  const std::string second = logins.create({"b", Role::kScreener}, now + 1s);
  const std::string third = logins.create({"c", Role::kScreener}, now + 2s);
  EXPECT_FALSE(logins.find(first, now + 3s));
  EXPECT_TRUE(logins.find(second, now + 3s));
  EXPECT_TRUE(logins.find(third, now + 3s));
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

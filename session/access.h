// Who a caller is and what they may do: roles, API tokens verified with Argon2id, browser logins, and the count of
// failed attempts per client. No sockets: the transport extracts the credentials and asks here.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace unveil::session {

enum class Role : unsigned { kScreener = 1, kSupervisor = 2, kAutomation = 4, kAdmin = 8 };
using RoleSet = unsigned;  // a bit per Role
inline constexpr RoleSet roleBit(Role role) { return static_cast<RoleSet>(role); }
inline constexpr RoleSet kAnyRole = 15;
inline constexpr RoleSet kNoRole = 0;

std::string_view roleName(Role role);
// "screener", "supervisor", "automation", "admin"; empty for any other text.
std::optional<Role> parseRole(std::string_view name);

struct Identity {
  std::string user;
  Role role = Role::kScreener;
  bool operator==(const Identity&) const = default;
};

// Without authentication (--auth none) every caller is this one user with every right.
Identity anonymousIdentity();

// A malformed tokens file or setting; the message names the file, the line and the field.
class AccessError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// User names: 1 to kMaxUserNameBytes of A-Z a-z 0-9 . _ @ -, as they appear in the audit trail.
inline constexpr std::size_t kMaxUserNameBytes = 64;
bool isValidUserName(std::string_view name);

// API tokens as a server keeps them: a JSON file {"tokens": [{"id": "k3J9...", "user": "alice",
// "role": "screener", "hash": "$argon2id$..."}, ...]} with the Argon2id hash of each token, never the token. A
// token reads "unveil_ID.SECRET": its id names the one hash to check. It is verified with Argon2id the first time
// it is presented (one verification at a time, so that a flood of guesses costs one core and one hash's memory),
// then recognised by its SHA-256, kept in memory only. A refused token is remembered the same way (at most
// kMaxRememberedRefusals of them), so that presenting the same wrong token again costs no second hash.
class TokenStore {
 public:
  static constexpr std::size_t kMaxTokens = 10'000;
  static constexpr std::size_t kMaxFileBytes = 4u << 20;
  static constexpr std::size_t kMaxTokenBytes = 256;
  static constexpr std::string_view kTokenPrefix = "unveil_";
  static constexpr std::size_t kMaxRememberedRefusals = 10'000;

  TokenStore() = default;
  TokenStore(TokenStore&& other) noexcept : entries_(std::move(other.entries_)) {}
  TokenStore& operator=(TokenStore&& other) noexcept {
    entries_ = std::move(other.entries_);
    return *this;
  }
  // Throws AccessError.
  static TokenStore load(const std::filesystem::path& file);
  static TokenStore fromJson(std::string_view text, const std::string& what);

  std::optional<Identity> verify(std::string_view token) const;
  // Whether verify would answer from memory, without Argon2id (a token seen before, valid or refused, or one not
  // shaped like a token or naming no known id).
  bool known(std::string_view token) const;
  std::size_t size() const { return entries_.size(); }
  // Whether a token with this id is in the store.
  bool holds(std::string_view tokenId) const { return entries_.find(tokenId) != entries_.end(); }

 private:
  struct Entry {
    Identity identity;
    std::string hash;
  };
  std::map<std::string, Entry, std::less<>> entries_;  // by token id
  mutable std::mutex verifyMutex_;
  mutable std::mutex cacheMutex_;
  mutable std::map<std::string, Identity> verified_;  // SHA-256 of a token -> its identity
  mutable std::set<std::string> refused_;              // SHA-256 of tokens that failed verification
};

// A fresh token: "unveil_" + a random id (9 bytes) + "." + a random secret (32 bytes), in URL-safe base64.
std::string newToken();
// The id part of a token; empty when the text is not shaped like a token.
std::string tokenId(std::string_view token);
// The Argon2id string (libsodium's interactive limits) to put in the tokens file.
std::string hashToken(std::string_view token);

// Browser logins: random ids (the session cookie's value) for identities, each valid for a while.
class LoginSessions {
 public:
  using Clock = std::chrono::steady_clock;
  static constexpr std::size_t kDefaultMaxLogins = 10'000;
  static constexpr std::chrono::hours kDefaultLifetime{12};

  explicit LoginSessions(std::chrono::seconds lifetime = kDefaultLifetime, std::size_t maxLogins = kDefaultMaxLogins)
      : lifetime_(lifetime), maxLogins_(maxLogins) {}

  // A new id for the identity; the oldest login goes when there are maxLogins already.
  std::string create(const Identity& identity, Clock::time_point now);
  std::optional<Identity> find(std::string_view id, Clock::time_point now);
  void remove(std::string_view id);
  std::chrono::seconds lifetime() const { return lifetime_; }

 private:
  struct Login {
    Identity identity;
    Clock::time_point expires;
  };
  std::chrono::seconds lifetime_;
  std::size_t maxLogins_;
  std::mutex mutex_;
  std::map<std::string, Login, std::less<>> logins_;
};

// Failed authentication attempts per client (an address): beyond maxFailures within the window the client is
// refused until the window has passed, so that guessing tokens is slow and cannot load the CPU with Argon2id.
class FailureLimiter {
 public:
  using Clock = std::chrono::steady_clock;
  static constexpr int kDefaultMaxFailures = 10;
  static constexpr std::chrono::seconds kDefaultWindow{60};
  static constexpr std::size_t kMaxClients = 100'000;

  explicit FailureLimiter(int maxFailures = kDefaultMaxFailures, std::chrono::seconds window = kDefaultWindow)
      : maxFailures_(maxFailures), window_(window) {}

  bool blocked(const std::string& client, Clock::time_point now);
  void fail(const std::string& client, Clock::time_point now);
  void succeed(const std::string& client);

 private:
  struct Record {
    int failures = 0;
    Clock::time_point windowStart;
  };
  int maxFailures_;
  std::chrono::seconds window_;
  std::mutex mutex_;
  std::map<std::string, Record> records_;
};

// Admission to the Argon2id checks of tokens not verified before, which run on a pool of their own: at most
// maxPendingPerSource checks pending for one source address, one for one token id, and maxPending in all. A request
// presenting a token whose check is already pending waits for that check's answer instead of starting another. So a
// flood of wrong secrets, from one address or many, queues behind itself: it holds one check per token id it aims at,
// and neither the REST pool nor the I/O threads, nor a valid token's first check for long.
class SecretChecks {
 public:
  static constexpr int kDefaultMaxPending = 16;
  static constexpr int kDefaultMaxPendingPerSource = 2;
  using Done = std::function<void(const std::optional<Identity>&)>;
  using Check = std::function<std::optional<Identity>()>;
  // Hands a job to the pool that runs the checks.
  using Post = std::function<void(std::function<void()>)>;
  enum class Refusal { kNone, kSourceBusy, kCredentialBusy, kFull };

  explicit SecretChecks(Post post, int maxPending = kDefaultMaxPending,
                        int maxPendingPerSource = kDefaultMaxPendingPerSource);

  // Starts `check` for the token with this id and digest through `post`, or joins the pending check of the same
  // digest; `done` gets the answer on the pool's thread. kNone when started or joined; otherwise nothing runs and
  // `done` is never called.
  Refusal submit(const std::string& source, const std::string& tokenId, const std::string& digest, Check check,
                 Done done);
  int pending() const;

 private:
  struct Pending {
    std::string source;
    std::string tokenId;
    std::vector<Done> waiting;
  };
  void finish(const std::string& digest, const std::optional<Identity>& identity);

  Post post_;
  int maxPending_;
  int maxPendingPerSource_;
  mutable std::mutex mutex_;
  std::map<std::string, Pending, std::less<>> byDigest_;
  std::map<std::string, int, std::less<>> perSource_;
  std::map<std::string, int, std::less<>> perTokenId_;
};
std::string_view refusalMessage(SecretChecks::Refusal refusal);

// Lowercase hex SHA-256 of the bytes.
std::string sha256Hex(std::string_view bytes);

}  // namespace unveil::session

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
#include <shared_mutex>
#include <string>
#include <string_view>
#include <type_traits>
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

// Which browser login a caller came by. The login's id is its session cookie, a secret kept only in the browser;
// this names it by the SHA-256 of that id instead, which cannot be turned back into the cookie.
struct LoginRef {
  std::string digest;  // lowercase hex SHA-256 of the login's id
  std::chrono::steady_clock::time_point expires{};
  bool operator==(const LoginRef&) const = default;
};

struct Identity {
  std::string user;
  Role role = Role::kScreener;
  // The id of the API token the caller signed in with (by its Bearer header or through the login it made); empty
  // for a proxy's user and without authentication. Revoking that token ends what it signed in.
  std::string tokenId = {};
  // The login whose cookie the caller came with; empty for any other sign-in. Ending that login (a sign-out, its
  // expiry) ends what it signed in.
  std::optional<LoginRef> login = std::nullopt;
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

// One entry of the tokens file: the token's id, who it signs in and as what, its Argon2id hash, and a note.
struct TokenEntry {
  static constexpr std::size_t kMaxIdBytes = 64;
  static constexpr std::size_t kMaxNoteBytes = 200;
  std::string id;
  std::string user;
  Role role = Role::kScreener;
  std::string hash;  // "$argon2id$..."
  std::string note;  // empty: none
  Identity identity() const { return Identity{user, role, id}; }
  bool operator==(const TokenEntry&) const = default;
};

// A token's note: at most TokenEntry::kMaxNoteBytes, no control characters.
bool isValidTokenNote(std::string_view note);
// Who may add or revoke a token: an administrator any; a supervisor screeners' tokens, and their own.
bool mayManageToken(const Identity& by, const TokenEntry& entry);

// The entries of a tokens file's text, checked as the server checks them (throws AccessError naming `what`, the
// entry and the field), and the text of a file holding these entries.
std::vector<TokenEntry> parseTokenEntries(std::string_view text, const std::string& what);
std::string tokenEntriesJson(const std::vector<TokenEntry>& entries);

// API tokens as a server keeps them: a JSON file {"tokens": [{"id": "k3J9...", "user": "alice",
// "role": "screener", "hash": "$argon2id$..."}, ...]} with the Argon2id hash of each token, never the token. A
// token reads "unveil_ID.SECRET": its id names the one hash to check. It is verified with Argon2id the first time
// it is presented (one verification at a time, so that a flood of guesses costs one core and one hash's memory),
// then recognised by its SHA-256, kept in memory only. A refused token is remembered the same way (at most
// kMaxRememberedRefusals of them), so that presenting the same wrong token again costs no second hash. The entries
// may be replaced while the server runs (a reloaded file, the token API): what is remembered of an entry that
// went or changed is forgotten with it, so that a revoked token is refused from the next request on.
class TokenStore {
 public:
  static constexpr std::size_t kMaxTokens = 10'000;
  static constexpr std::size_t kMaxFileBytes = 4u << 20;
  static constexpr std::size_t kMaxTokenBytes = 256;
  static constexpr std::string_view kTokenPrefix = "unveil_";
  static constexpr std::size_t kMaxRememberedRefusals = 10'000;

  TokenStore() = default;
  TokenStore(TokenStore&& other) noexcept;
  TokenStore& operator=(TokenStore&& other) noexcept;
  // Throws AccessError.
  static TokenStore load(const std::filesystem::path& file);
  static TokenStore fromJson(std::string_view text, const std::string& what);

  // What replacing the entries changed, by token id. `changed`: the same id with another user, role or hash (a
  // note alone is no change), as it was and as it is.
  struct Changes {
    std::vector<TokenEntry> added;
    std::vector<TokenEntry> removed;
    std::vector<std::pair<TokenEntry, TokenEntry>> changed;
    bool empty() const { return added.empty() && removed.empty() && changed.empty(); }
  };
  Changes replace(std::vector<TokenEntry> entries);
  std::vector<TokenEntry> entries() const;
  std::optional<TokenEntry> entry(std::string_view tokenId) const;

  std::optional<Identity> verify(std::string_view token) const;
  // Whether verify would answer from memory, without Argon2id (a token seen before, valid or refused, or one not
  // shaped like a token or naming no known id).
  bool known(std::string_view token) const;
  std::size_t size() const;
  // Whether a token with this id is in the store.
  bool holds(std::string_view tokenId) const;
  // Whether the identity is one the store signs in now: its token is held for the same user and role (always true
  // for an identity signed in without a token).
  bool current(const Identity& identity) const;

 private:
  // Forgets the verified and refused tokens of these ids; cacheMutex_ held.
  void forget(const std::set<std::string>& ids) const;

  mutable std::shared_mutex entriesMutex_;
  std::map<std::string, TokenEntry, std::less<>> entries_;  // by token id
  mutable std::mutex verifyMutex_;
  mutable std::mutex cacheMutex_;                        // taken after entriesMutex_ when both are
  mutable std::map<std::string, Identity> verified_;    // SHA-256 of a token -> its identity (tokenId: its entry)
  mutable std::map<std::string, std::string> refused_;  // SHA-256 of tokens that failed verification -> their id
};

// A fresh token: "unveil_" + a random id (9 bytes) + "." + a random secret (32 bytes), in URL-safe base64.
std::string newToken();
// The id part of a token; empty when the text is not shaped like a token.
std::string tokenId(std::string_view token);
// The Argon2id string (libsodium's interactive limits) to put in the tokens file.
std::string hashToken(std::string_view token);

// Browser logins: random ids (the session cookie's value) for identities, each valid for a while. They are kept
// by the SHA-256 of their id (LoginRef::digest), never by the id itself.
class LoginSessions {
 public:
  using Clock = std::chrono::steady_clock;
  static_assert(std::is_same_v<Clock, decltype(LoginRef::expires)::clock>);
  static constexpr std::size_t kDefaultMaxLogins = 10'000;
  static constexpr std::chrono::hours kDefaultLifetime{12};

  explicit LoginSessions(std::chrono::seconds lifetime = kDefaultLifetime, std::size_t maxLogins = kDefaultMaxLogins)
      : lifetime_(lifetime), maxLogins_(maxLogins) {}

  // A new id for the identity; the oldest login goes when there are maxLogins already (into `pushedOut`, when
  // given, as find would have answered for it).
  std::string create(const Identity& identity, Clock::time_point now, std::vector<Identity>* pushedOut = nullptr);
  // The login's identity, its Identity::login naming the login.
  std::optional<Identity> find(std::string_view id, Clock::time_point now);
  // Ends the login; its identity as find answered it, or nullopt when there was none (or it had expired).
  std::optional<Identity> remove(std::string_view id, Clock::time_point now);
  // Whether the login of this digest is held and not expired.
  bool holds(std::string_view digest, Clock::time_point now) const;
  // Ends every login made with this token (Identity::tokenId); returns how many.
  std::size_t removeToken(std::string_view tokenId);
  std::chrono::seconds lifetime() const { return lifetime_; }

 private:
  std::chrono::seconds lifetime_;
  std::size_t maxLogins_;
  mutable std::mutex mutex_;
  std::map<std::string, Identity, std::less<>> logins_;  // by LoginRef::digest; each with its login set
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

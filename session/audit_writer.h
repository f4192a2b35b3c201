// The screening store's audit writer: session and sign-in records written in order by its own thread, the trail's
// verification at start, and the read-only state of a store that did not verify.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

#include <nlohmann/json.hpp>

#include "screening/screening_store.h"
#include "session/access.h"

namespace unveil::session {

// How a caller signed in, as the sign-in records name it.
enum class SignInMethod {
  kToken,   // Authorization: Bearer TOKEN
  kLogin,   // POST /api/v1/login with a token, answered with the session cookie
  kCookie,  // the session cookie of an earlier login
  kProxy,   // the trusted proxy's user header
};
std::string_view signInMethodName(SignInMethod method);  // "token", "login", "cookie", "proxy"

// One sign-in attempt, or one sign-out, as the transport saw it.
struct AccessEvent {
  // kSignOut: a login ended by POST /api/v1/logout with its cookie; always a success, with the identity the login
  // signed in, `source` and `sessionsClosed` (the sessions opened with that cookie), and no `claimed` or `reason`.
  enum class Kind { kSignIn, kSignOut };
  bool success = false;
  SignInMethod method = SignInMethod::kToken;
  // Success: the identity signed in. Failure: unset (the credential named nobody the server knows).
  std::optional<Identity> identity;
  // The token's id when the credential was a token (tokenId() of it; empty when it was not shaped like one), or
  // on a failure without a token the user name the credential claimed. Any bytes: they are escaped when recorded.
  std::string claimed;
  // The client's address (the peer, or the trusted proxy's client).
  std::string source;
  // Failure: why ("wrong secret", "unknown token", "locked out", "expired login"); any bytes, escaped.
  std::string reason;
  Kind kind = Kind::kSignIn;
  std::size_t sessionsClosed = 0;  // kSignOut
};

// What the verification at start found (ScreeningSettings::allowBrokenAudit).
struct AuditAtStart {
  bool verified = false;
  // The store is open read-only: it did not verify and allowBrokenAudit was given.
  bool readOnly = false;
  // The first bad record or row, when not verified.
  std::string reason;
  std::int64_t records = 0;
  std::int64_t headSeq = 0;
  std::string headHash;
  double seconds = 0;
};

class AuditWriter {
 public:
  // Records handed over before start() wait for the writer; verifyAtStart() decides whether the store is writable.
  AuditWriter(screening::ScreeningStore& store, bool allowBrokenAudit);
  ~AuditWriter();
  AuditWriter(const AuditWriter&) = delete;
  AuditWriter& operator=(const AuditWriter&) = delete;

  // Verifies the store's audit chain, its head and its tables (ScreeningStore::verifyAudit): a store that does not
  // verify is refused (throws StoreError kStoreCorrupt naming the first bad record or row), or with
  // allowBrokenAudit marked read-only, the first difference logged as an error.
  void verifyAtStart();
  const AuditAtStart& atStart() const { return atStart_; }
  bool readOnly() const { return atStart_.readOnly; }
  // Throws ApiError 503 store_read_only when the store is read-only.
  void requireWritable() const;

  // The writer thread. stop() lets it write every record handed over first, then joins it; the destructor calls it.
  void start();
  bool running() const { return thread_.joinable(); }
  void stop();

  // A record of the caller's own, written now (ApiError for the store's errors and a read-only store).
  void append(const Identity& caller, std::optional<screening::BagId> bag, const std::string& action,
              nlohmann::json payload);
  // The same, written in order by the writer thread, so that render workers and I/O threads never wait for a
  // commit; blocks only while ScreeningSettings::kMaxPendingAuditRecords wait already. A record the store refuses
  // is logged.
  void recordLater(const Identity& caller, screening::BagId bag, std::string action, nlohmann::json payload);
  // Returns once every record handed to recordLater or recordAccess before the call is written (or refused).
  void flush();
  // A sign-in success or failure as an access.sign_in record: payload outcome ("success" or "failure"), method,
  // source, user (the identity, on success), claimed (the token id or claimed name, when given), reason (on
  // failure). A success is recorded under the identity (its store role), a failure under the server itself (user
  // "unveil", role system). Never blocks and never throws: returns false when the record was not queued
  // (ScreeningSettings::kMaxPendingAccessRecords waiting, the writer stopping, a read-only store), in which case it
  // is counted (one access.dropped record says how many once none waits) and logged instead. A sign-out is an
  // access.sign_out record under the identity: payload source, user, role, sessionsClosed; queued the same way.
  bool recordAccess(const AccessEvent& event);

  // GET /api/v1/audit/head: the head as stored now (seq, hash, timeMs, time) and the start's verification.
  nlohmann::json head();
  // The store's part of GET /api/v1/health: {"verified": bool, "readOnly": bool}.
  nlohmann::json health() const;

 private:
  struct PendingRecord {
    screening::Actor actor;
    std::optional<screening::BagId> bag;
    std::string action;
    nlohmann::json payload;
    bool access = false;  // a sign-in record, counted in accessPending_
  };
  void write();

  screening::ScreeningStore& store_;
  const bool allowBrokenAudit_;
  AuditAtStart atStart_;

  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<PendingRecord> queue_;
  std::uint64_t queued_ = 0;
  std::uint64_t written_ = 0;
  bool stopping_ = false;
  std::size_t accessPending_ = 0;    // under mutex_
  std::uint64_t accessDropped_ = 0;  // under mutex_: not yet told in an access.dropped record
  // Sign-ins not recorded are logged once in this interval at most.
  static constexpr std::chrono::seconds kAccessDropLogInterval{10};
  std::mutex accessLogMutex_;
  std::chrono::steady_clock::time_point lastAccessDropLog_{};
  std::thread thread_;
};

}  // namespace unveil::session

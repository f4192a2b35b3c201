// The tokens file as the source of truth for the tokens a running server takes: its versions told apart without
// reading it, read whole, rewritten whole and atomically; and the audit records of the changes made to the tokens.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "session/access.h"

namespace unveil::session {

class ScreeningService;

// What tells one version of a file from another without reading it: a rewrite by rename is another inode, an edit
// in place another size or change time.
struct FileSignature {
  std::uint64_t device = 0;
  std::uint64_t inode = 0;
  std::uint64_t size = 0;
  std::int64_t modifiedNs = 0;
  std::int64_t changedNs = 0;
  bool operator==(const FileSignature&) const = default;
};
// Nullopt when the path names no file that can be examined.
std::optional<FileSignature> fileSignature(const std::filesystem::path& path);

class TokensFile {
 public:
  explicit TokensFile(std::filesystem::path path) : path_(std::move(path)) {}
  const std::filesystem::path& path() const { return path_; }

  struct Contents {
    std::vector<TokenEntry> entries;
    FileSignature signature;  // of the version read
  };
  // Throws AccessError: missing, unreadable, malformed (the message names the file, the entry and the field).
  Contents read() const;
  // The entries, written whole: a temporary file beside it (with the mode of the file it replaces, else owner read
  // and write only), synced, renamed over it, the folder synced; a reader sees the old file or the new one, never a
  // part. Returns the new version's signature. Throws AccessError.
  FileSignature write(const std::vector<TokenEntry>& entries) const;

 private:
  std::filesystem::path path_;
};

// A change of the tokens a running server takes, as its audit record tells it (never a token or a hash).
struct TokenChange {
  enum class Kind { kAdded, kRevoked, kReloaded, kReloadFailed };
  // What made it: the token API (by a caller), the file found changed, or SIGHUP.
  enum class Via { kApi, kFile, kSignal };
  Kind kind = Kind::kReloaded;
  Via via = Via::kFile;
  std::optional<Identity> by;  // kApi: the caller
  TokenStore::Changes changes;
  std::size_t tokens = 0;          // tokens the server takes after the change
  std::size_t loginsEnded = 0;     // browser logins of tokens removed or changed
  std::size_t sessionsClosed = 0;  // open WebSocket sessions of tokens removed or changed
  std::string reason;              // kReloadFailed: why the file was not taken
  // The ids whose sign-ins end: removed and changed.
  std::vector<std::string> endedIds() const;
};
std::string_view tokenChangeActionName(TokenChange::Kind kind);  // "access.token_added", ...
std::string_view tokenChangeViaName(TokenChange::Via via);       // "api", "file", "signal"

// At most this many tokens are listed in one record (added, removed and changed together); the counts are always
// whole, and "truncated" says when the lists are not.
inline constexpr std::size_t kMaxTokensListedPerRecord = 50;
nlohmann::json tokenChangePayload(const TokenChange& change);

// Appends the change's record to the audit trail: under the caller (the API) or under the server itself (user
// "unveil", role system). Returns false, with a log line, when it was not written (a read-only store, the store's
// error); never throws.
bool recordTokenChange(ScreeningService& screening, const TokenChange& change);

}  // namespace unveil::session

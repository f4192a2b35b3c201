// The tokens file on disk (signature, read, atomic rewrite) and the audit records of token changes.
#include "session/token_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <random>

#include <spdlog/spdlog.h>

#include "session/screening_service.h"
#include "session/screening_terms.h"

namespace unveil::session {

using nlohmann::json;

namespace {

// What a record keeps of a reason that may quote the file's bytes, as recordedText writes it: at most this many
// bytes.
constexpr std::size_t kMaxRecordedReasonBytes = 512;

FileSignature signatureOf(const struct stat& st) {
  return FileSignature{static_cast<std::uint64_t>(st.st_dev), static_cast<std::uint64_t>(st.st_ino),
                       static_cast<std::uint64_t>(st.st_size),
                       std::int64_t{st.st_mtim.tv_sec} * 1'000'000'000 + st.st_mtim.tv_nsec,
                       std::int64_t{st.st_ctim.tv_sec} * 1'000'000'000 + st.st_ctim.tv_nsec};
}

std::string systemError(const std::string& what) { return what + ": " + std::strerror(errno); }

// Closes the descriptor when it goes out of scope.
struct Descriptor {
  int fd = -1;
  ~Descriptor() {
    if (fd >= 0) ::close(fd);
  }
};

json listed(const TokenEntry& e) { return json{{"id", e.id}, {"user", e.user}, {"role", roleName(e.role)}}; }

}  // namespace

std::optional<FileSignature> fileSignature(const std::filesystem::path& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) return std::nullopt;
  return signatureOf(st);
}

TokensFile::Contents TokensFile::read() const {
  Descriptor file{::open(path_.c_str(), O_RDONLY | O_CLOEXEC | O_NOCTTY)};
  if (file.fd < 0) throw AccessError(systemError(path_.string() + ": cannot open the tokens file"));
  struct stat st {};
  if (::fstat(file.fd, &st) != 0) throw AccessError(systemError(path_.string() + ": cannot examine the tokens file"));
  if (!S_ISREG(st.st_mode)) throw AccessError(path_.string() + ": the tokens file is not a regular file");
  // The version read is the version the signature names: fstat of the open file, not a second look at the path.
  Contents contents;
  contents.signature = signatureOf(st);
  std::string text(TokenStore::kMaxFileBytes + 1, '\0');
  std::size_t length = 0;
  while (length < text.size()) {
    const ssize_t n = ::read(file.fd, text.data() + length, text.size() - length);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) throw AccessError(systemError(path_.string() + ": cannot read the tokens file"));
    if (n == 0) break;
    length += static_cast<std::size_t>(n);
  }
  text.resize(length);
  contents.entries = parseTokenEntries(text, path_.string());
  return contents;
}

FileSignature TokensFile::write(const std::vector<TokenEntry>& entries) const {
  const std::string text = tokenEntriesJson(entries);
  const std::filesystem::path folder = path_.has_parent_path() ? path_.parent_path() : std::filesystem::path(".");
  std::random_device random;
  const std::filesystem::path temporary =
      folder / ("." + path_.filename().string() + ".new-" + std::to_string(random()));
  mode_t mode = S_IRUSR | S_IWUSR;
  if (struct stat st {}; ::stat(path_.c_str(), &st) == 0) mode = st.st_mode & 07777;
  {
    Descriptor out{::open(temporary.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC | O_NOFOLLOW, S_IRUSR | S_IWUSR)};
    if (out.fd < 0) throw AccessError(systemError(temporary.string() + ": cannot create"));
    bool ok = ::fchmod(out.fd, mode) == 0;
    std::size_t written = 0;
    while (ok && written < text.size()) {
      const ssize_t n = ::write(out.fd, text.data() + written, text.size() - written);
      if (n < 0 && errno == EINTR) continue;
      ok = n > 0;
      if (ok) written += static_cast<std::size_t>(n);
    }
    ok = ok && ::fsync(out.fd) == 0;
    if (!ok) {
      const std::string error = systemError(temporary.string() + ": cannot write");
      ::unlink(temporary.c_str());
      throw AccessError(error);
    }
  }
  if (::rename(temporary.c_str(), path_.c_str()) != 0) {
    const std::string error = systemError(path_.string() + ": cannot replace the tokens file");
    ::unlink(temporary.c_str());
    throw AccessError(error);
  }
  // The rename lasts only once the folder is synced too.
  if (Descriptor dir{::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC)}; dir.fd >= 0) ::fsync(dir.fd);
  const auto signature = fileSignature(path_);
  if (!signature) throw AccessError(path_.string() + ": the tokens file is gone right after it was written");
  return *signature;
}

std::vector<std::string> TokenChange::endedIds() const {
  std::vector<std::string> ids;
  for (const TokenEntry& e : changes.removed) ids.push_back(e.id);
  for (const auto& [before, after] : changes.changed) ids.push_back(before.id);
  return ids;
}

std::string_view tokenChangeActionName(TokenChange::Kind kind) {
  switch (kind) {
    case TokenChange::Kind::kAdded: return "access.token_added";
    case TokenChange::Kind::kRevoked: return "access.token_revoked";
    case TokenChange::Kind::kReloaded: return "access.tokens_reloaded";
    case TokenChange::Kind::kReloadFailed: return "access.tokens_reload_failed";
  }
  return "access.tokens_reloaded";
}

std::string_view tokenChangeViaName(TokenChange::Via via) {
  switch (via) {
    case TokenChange::Via::kApi: return "api";
    case TokenChange::Via::kFile: return "file";
    case TokenChange::Via::kSignal: return "signal";
  }
  return "file";
}

json tokenChangePayload(const TokenChange& change) {
  json payload{{"via", tokenChangeViaName(change.via)}};
  const TokenStore::Changes& c = change.changes;
  switch (change.kind) {
    case TokenChange::Kind::kAdded:
      if (!c.added.empty()) {
        payload.update(listed(c.added.front()));
        if (!c.added.front().note.empty()) payload["note"] = c.added.front().note;
      }
      break;
    case TokenChange::Kind::kRevoked:
      if (!c.removed.empty()) payload.update(listed(c.removed.front()));
      payload["loginsEnded"] = change.loginsEnded;
      payload["sessionsClosed"] = change.sessionsClosed;
      break;
    case TokenChange::Kind::kReloaded: {
      std::size_t budget = kMaxTokensListedPerRecord;
      json added = json::array(), removed = json::array(), changed = json::array();
      for (const TokenEntry& e : c.added) {
        if (budget == 0) break;
        --budget;
        added.push_back(listed(e));
      }
      for (const TokenEntry& e : c.removed) {
        if (budget == 0) break;
        --budget;
        removed.push_back(listed(e));
      }
      for (const auto& [before, after] : c.changed) {
        if (budget == 0) break;
        --budget;
        json entry = listed(after);
        entry["was"] = json{{"user", before.user}, {"role", roleName(before.role)}};
        if (before.hash != after.hash) entry["newSecret"] = true;
        changed.push_back(std::move(entry));
      }
      payload["added"] = std::move(added);
      payload["removed"] = std::move(removed);
      payload["changed"] = std::move(changed);
      payload["addedCount"] = c.added.size();
      payload["removedCount"] = c.removed.size();
      payload["changedCount"] = c.changed.size();
      payload["truncated"] = c.added.size() + c.removed.size() + c.changed.size() > kMaxTokensListedPerRecord;
      payload["tokens"] = change.tokens;
      payload["loginsEnded"] = change.loginsEnded;
      payload["sessionsClosed"] = change.sessionsClosed;
      break;
    }
    case TokenChange::Kind::kReloadFailed:
      payload["reason"] = recordedText(change.reason, kMaxRecordedReasonBytes);
      payload["tokens"] = change.tokens;
      break;
  }
  return payload;
}

bool recordTokenChange(ScreeningService& screening, const TokenChange& change) {
  const std::string action(tokenChangeActionName(change.kind));
  try {
    if (screening.readOnly()) {
      spdlog::warn("audit: {} not recorded: the store is read-only", action);
      return false;
    }
    json payload = tokenChangePayload(change);
    if (change.by) {
      screening.appendAudit(*change.by, std::nullopt, action, std::move(payload));
    } else {
      screening.store().appendAudit(screening::AuditEntry{systemActor(), std::nullopt, action, std::move(payload)},
                                    screeningNowMs());
    }
    return true;
  } catch (const std::exception& e) {
    spdlog::error("audit: {} not recorded: {}", action, e.what());
    return false;
  }
}

}  // namespace unveil::session

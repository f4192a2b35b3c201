// Roles, the tokens file, Argon2id verification (libsodium), login ids and the failure limiter.
#include "session/access.h"

#include <sodium.h>

#include <algorithm>
#include <array>
#include <cstring>
#include <fstream>
#include <iterator>
#include <mutex>
#include <set>

#include <nlohmann/json.hpp>

namespace unveil::session {

namespace {

constexpr std::size_t kTokenIdBytes = 9;
constexpr std::size_t kTokenSecretBytes = 32;
constexpr std::size_t kLoginIdBytes = 32;

void requireSodium() {
  if (sodium_init() < 0) throw AccessError("libsodium could not be initialised");
}

std::string base64Url(const unsigned char* bytes, std::size_t n) {
  std::string out(sodium_base64_ENCODED_LEN(n, sodium_base64_VARIANT_URLSAFE_NO_PADDING), '\0');
  sodium_bin2base64(out.data(), out.size(), bytes, n, sodium_base64_VARIANT_URLSAFE_NO_PADDING);
  out.resize(std::strlen(out.c_str()));
  return out;
}

std::string randomBase64Url(std::size_t n) {
  requireSodium();
  std::vector<unsigned char> bytes(n);
  randombytes_buf(bytes.data(), bytes.size());
  return base64Url(bytes.data(), bytes.size());
}

bool isBase64UrlChar(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' || c == '_';
}

}  // namespace

std::string_view roleName(Role role) {
  switch (role) {
    case Role::kScreener: return "screener";
    case Role::kSupervisor: return "supervisor";
    case Role::kAutomation: return "automation";
    case Role::kAdmin: return "admin";
  }
  return "screener";
}

std::optional<Role> parseRole(std::string_view name) {
  for (const Role role : {Role::kScreener, Role::kSupervisor, Role::kAutomation, Role::kAdmin}) {
    if (roleName(role) == name) return role;
  }
  return std::nullopt;
}

Identity anonymousIdentity() { return Identity{"anonymous", Role::kAdmin}; }

bool isValidUserName(std::string_view name) {
  if (name.empty() || name.size() > kMaxUserNameBytes) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
           c == '@' || c == '-';
  });
}

bool isValidTokenNote(std::string_view note) {
  return note.size() <= TokenEntry::kMaxNoteBytes && std::none_of(note.begin(), note.end(), [](char ch) {
           const auto c = static_cast<unsigned char>(ch);
           return c < 0x20 || c == 0x7f;
         });
}

bool mayManageToken(const Identity& by, const TokenEntry& entry) {
  if (by.role == Role::kAdmin) return true;
  if (by.role != Role::kSupervisor) return false;
  return entry.role == Role::kScreener || (!by.tokenId.empty() && by.tokenId == entry.id);
}

std::string sha256Hex(std::string_view bytes) {
  requireSodium();
  std::array<unsigned char, crypto_hash_sha256_BYTES> digest{};
  crypto_hash_sha256(digest.data(), reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size());
  std::string hex(digest.size() * 2 + 1, '\0');
  sodium_bin2hex(hex.data(), hex.size(), digest.data(), digest.size());
  hex.pop_back();
  return hex;
}

std::string newToken() {
  return std::string(TokenStore::kTokenPrefix) + randomBase64Url(kTokenIdBytes) + "." +
         randomBase64Url(kTokenSecretBytes);
}

std::string tokenId(std::string_view token) {
  if (token.size() > TokenStore::kMaxTokenBytes || !token.starts_with(TokenStore::kTokenPrefix)) return {};
  const std::string_view rest = token.substr(TokenStore::kTokenPrefix.size());
  const std::size_t dot = rest.find('.');
  if (dot == std::string_view::npos || dot == 0 || dot + 1 == rest.size()) return {};
  const std::string_view id = rest.substr(0, dot);
  const std::string_view secret = rest.substr(dot + 1);
  if (!std::all_of(id.begin(), id.end(), isBase64UrlChar) || !std::all_of(secret.begin(), secret.end(), isBase64UrlChar)) {
    return {};
  }
  return std::string(id);
}

std::string hashToken(std::string_view token) {
  requireSodium();
  std::array<char, crypto_pwhash_STRBYTES> out{};
  if (crypto_pwhash_str_alg(out.data(), token.data(), token.size(), crypto_pwhash_OPSLIMIT_INTERACTIVE,
                            crypto_pwhash_MEMLIMIT_INTERACTIVE, crypto_pwhash_ALG_ARGON2ID13) != 0) {
    throw AccessError("Argon2id hashing failed (out of memory)");
  }
  return std::string(out.data());
}

std::vector<TokenEntry> parseTokenEntries(std::string_view text, const std::string& what) {
  if (text.size() > TokenStore::kMaxFileBytes) {
    throw AccessError(what + ": larger than " + std::to_string(TokenStore::kMaxFileBytes) + " bytes");
  }
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw AccessError(what + ": not JSON: " + e.what());
  }
  if (!j.is_object() || !j.contains("tokens") || !j["tokens"].is_array() || j.size() != 1) {
    throw AccessError(what + ": expected {\"tokens\": [...]}");
  }
  if (j["tokens"].size() > TokenStore::kMaxTokens) {
    throw AccessError(what + ": more than " + std::to_string(TokenStore::kMaxTokens) + " tokens");
  }
  std::vector<TokenEntry> entries;
  std::set<std::string, std::less<>> ids;
  std::size_t index = 0;
  for (const auto& entry : j["tokens"]) {
    const std::string where = what + ": tokens[" + std::to_string(index++) + "]";
    if (!entry.is_object()) throw AccessError(where + ": not an object");
    for (const auto& [key, value] : entry.items()) {
      if (key != "id" && key != "user" && key != "role" && key != "hash" && key != "note") {
        throw AccessError(where + ": unknown field '" + key + "' (allowed: id, user, role, hash, note)");
      }
      if (!value.is_string()) throw AccessError(where + "." + key + ": must be a string");
    }
    for (const char* key : {"id", "user", "role", "hash"}) {
      if (!entry.contains(key)) throw AccessError(where + ": missing '" + key + "'");
    }
    TokenEntry e;
    e.id = entry["id"].get<std::string>();
    e.user = entry["user"].get<std::string>();
    e.hash = entry["hash"].get<std::string>();
    if (entry.contains("note")) e.note = entry["note"].get<std::string>();
    if (e.id.empty() || e.id.size() > TokenEntry::kMaxIdBytes || !std::all_of(e.id.begin(), e.id.end(), isBase64UrlChar)) {
      throw AccessError(where + ".id: 1 to 64 URL-safe base64 characters");
    }
    if (!isValidUserName(e.user)) throw AccessError(where + ".user: 1 to 64 of A-Z a-z 0-9 . _ @ -");
    const auto role = parseRole(entry["role"].get<std::string>());
    if (!role) throw AccessError(where + ".role: one of screener, supervisor, automation, admin");
    e.role = *role;
    if (!e.hash.starts_with("$argon2id$") || e.hash.size() >= crypto_pwhash_STRBYTES) {
      throw AccessError(where + ".hash: an Argon2id string ($argon2id$...), as `unveil token new` writes");
    }
    if (!ids.insert(e.id).second) throw AccessError(where + ".id: '" + e.id + "' appears twice");
    entries.push_back(std::move(e));
  }
  return entries;
}

std::string tokenEntriesJson(const std::vector<TokenEntry>& entries) {
  nlohmann::json list = nlohmann::json::array();
  for (const TokenEntry& e : entries) {
    nlohmann::json entry{{"id", e.id}, {"user", e.user}, {"role", roleName(e.role)}, {"hash", e.hash}};
    if (!e.note.empty()) entry["note"] = e.note;
    list.push_back(std::move(entry));
  }
  return nlohmann::json{{"tokens", std::move(list)}}.dump(2) + "\n";
}

TokenStore::TokenStore(TokenStore&& other) noexcept {
  const std::unique_lock lock(other.entriesMutex_);
  entries_ = std::move(other.entries_);
}

TokenStore& TokenStore::operator=(TokenStore&& other) noexcept {
  if (this == &other) return *this;
  std::map<std::string, TokenEntry, std::less<>> entries;
  {
    const std::unique_lock lock(other.entriesMutex_);
    entries = std::move(other.entries_);
  }
  const std::unique_lock lock(entriesMutex_);
  entries_ = std::move(entries);
  const std::lock_guard cache(cacheMutex_);
  verified_.clear();
  refused_.clear();
  return *this;
}

TokenStore TokenStore::fromJson(std::string_view text, const std::string& what) {
  TokenStore store;
  store.replace(parseTokenEntries(text, what));
  return store;
}

TokenStore TokenStore::load(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw AccessError(file.string() + ": cannot open the tokens file");
  std::string text;
  text.resize(kMaxFileBytes + 1);
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  text.resize(static_cast<std::size_t>(in.gcount()));
  return fromJson(text, file.string());
}

TokenStore::Changes TokenStore::replace(std::vector<TokenEntry> entries) {
  std::map<std::string, TokenEntry, std::less<>> next;
  for (TokenEntry& e : entries) {
    const std::string id = e.id;
    next.insert_or_assign(id, std::move(e));
  }
  Changes changes;
  std::set<std::string> gone;
  const std::unique_lock lock(entriesMutex_);
  for (const auto& [id, before] : entries_) {
    const auto after = next.find(id);
    if (after == next.end()) {
      changes.removed.push_back(before);
      gone.insert(id);
    } else if (after->second.user != before.user || after->second.role != before.role ||
               after->second.hash != before.hash) {
      changes.changed.emplace_back(before, after->second);
      gone.insert(id);
    }
  }
  for (const auto& [id, after] : next) {
    if (entries_.find(id) == entries_.end()) changes.added.push_back(after);
  }
  entries_ = std::move(next);
  const std::lock_guard cache(cacheMutex_);
  // An id that is new may have been refused before (the file's hash written after a guess): forget that too.
  for (const TokenEntry& e : changes.added) gone.insert(e.id);
  forget(gone);
  return changes;
}

void TokenStore::forget(const std::set<std::string>& ids) const {
  if (ids.empty()) return;
  for (auto it = verified_.begin(); it != verified_.end();) {
    it = ids.count(it->second.tokenId) > 0 ? verified_.erase(it) : std::next(it);
  }
  for (auto it = refused_.begin(); it != refused_.end();) {
    it = ids.count(it->second) > 0 ? refused_.erase(it) : std::next(it);
  }
}

std::vector<TokenEntry> TokenStore::entries() const {
  const std::shared_lock lock(entriesMutex_);
  std::vector<TokenEntry> out;
  out.reserve(entries_.size());
  for (const auto& [id, e] : entries_) out.push_back(e);
  return out;
}

std::optional<TokenEntry> TokenStore::entry(std::string_view tokenId) const {
  const std::shared_lock lock(entriesMutex_);
  const auto it = entries_.find(tokenId);
  if (it == entries_.end()) return std::nullopt;
  return it->second;
}

std::size_t TokenStore::size() const {
  const std::shared_lock lock(entriesMutex_);
  return entries_.size();
}

bool TokenStore::holds(std::string_view tokenId) const {
  const std::shared_lock lock(entriesMutex_);
  return entries_.find(tokenId) != entries_.end();
}

bool TokenStore::current(const Identity& identity) const {
  if (identity.tokenId.empty()) return true;
  const std::shared_lock lock(entriesMutex_);
  const auto it = entries_.find(identity.tokenId);
  return it != entries_.end() && it->second.user == identity.user && it->second.role == identity.role;
}

std::optional<Identity> TokenStore::verify(std::string_view token) const {
  const std::string id = tokenId(token);
  if (id.empty()) return std::nullopt;
  std::string hash;
  std::string digest;
  {
    const std::shared_lock lock(entriesMutex_);
    const auto entry = entries_.find(id);
    if (entry == entries_.end()) return std::nullopt;
    hash = entry->second.hash;
    digest = sha256Hex(token);
    const std::lock_guard cache(cacheMutex_);
    if (const auto it = verified_.find(digest); it != verified_.end()) return it->second;
    if (refused_.count(digest) > 0) return std::nullopt;
  }
  bool valid = false;
  {
    const std::lock_guard lock(verifyMutex_);
    valid = crypto_pwhash_str_verify(hash.c_str(), token.data(), token.size()) == 0;
  }
  const std::shared_lock lock(entriesMutex_);
  const auto entry = entries_.find(id);
  // Revoked or replaced while the hash ran: the answer was for an entry that is gone, and is not remembered.
  if (entry == entries_.end() || entry->second.hash != hash) return std::nullopt;
  const std::lock_guard cache(cacheMutex_);
  if (!valid) {
    // Forgetting them all at once is fine: each costs one more hash when presented again.
    if (refused_.size() >= kMaxRememberedRefusals) refused_.clear();
    refused_.emplace(digest, id);
    return std::nullopt;
  }
  const Identity identity = entry->second.identity();
  verified_[digest] = identity;
  return identity;
}

bool TokenStore::known(std::string_view token) const {
  const std::string id = tokenId(token);
  if (id.empty()) return true;  // refused at once, without a hash
  const std::shared_lock lock(entriesMutex_);
  if (entries_.find(id) == entries_.end()) return true;
  const std::string digest = sha256Hex(token);
  const std::lock_guard cache(cacheMutex_);
  return verified_.count(digest) > 0 || refused_.count(digest) > 0;
}

std::string LoginSessions::create(const Identity& identity, Clock::time_point now, std::vector<Identity>* pushedOut) {
  std::string id = randomBase64Url(kLoginIdBytes);
  Identity signedIn = identity;
  signedIn.login = LoginRef{sha256Hex(id), now + lifetime_};
  const std::lock_guard lock(mutex_);
  for (auto it = logins_.begin(); it != logins_.end();) {
    it = it->second.login->expires <= now ? logins_.erase(it) : std::next(it);
  }
  while (logins_.size() >= maxLogins_ && !logins_.empty()) {
    const auto oldest = std::min_element(logins_.begin(), logins_.end(), [](const auto& a, const auto& b) {
      return a.second.login->expires < b.second.login->expires;
    });
    if (pushedOut != nullptr) pushedOut->push_back(std::move(oldest->second));
    logins_.erase(oldest);
  }
  const std::string digest = signedIn.login->digest;
  logins_.emplace(digest, std::move(signedIn));
  return id;
}

std::optional<Identity> LoginSessions::find(std::string_view id, Clock::time_point now) {
  const std::string digest = sha256Hex(id);
  const std::lock_guard lock(mutex_);
  const auto it = logins_.find(digest);
  if (it == logins_.end()) return std::nullopt;
  if (it->second.login->expires <= now) {
    logins_.erase(it);
    return std::nullopt;
  }
  return it->second;
}

std::optional<Identity> LoginSessions::remove(std::string_view id, Clock::time_point now) {
  const std::string digest = sha256Hex(id);
  const std::lock_guard lock(mutex_);
  const auto it = logins_.find(digest);
  if (it == logins_.end()) return std::nullopt;
  std::optional<Identity> out;
  if (it->second.login->expires > now) out = std::move(it->second);
  logins_.erase(it);
  return out;
}

bool LoginSessions::holds(std::string_view digest, Clock::time_point now) const {
  const std::lock_guard lock(mutex_);
  const auto it = logins_.find(digest);
  return it != logins_.end() && it->second.login->expires > now;
}

std::size_t LoginSessions::removeToken(std::string_view tokenId) {
  if (tokenId.empty()) return 0;
  const std::lock_guard lock(mutex_);
  std::size_t removed = 0;
  for (auto it = logins_.begin(); it != logins_.end();) {
    if (it->second.tokenId == tokenId) {
      it = logins_.erase(it);
      ++removed;
    } else {
      ++it;
    }
  }
  return removed;
}

bool FailureLimiter::blocked(const std::string& client, Clock::time_point now) {
  const std::lock_guard lock(mutex_);
  const auto it = records_.find(client);
  if (it == records_.end()) return false;
  if (now - it->second.windowStart >= window_) {
    records_.erase(it);
    return false;
  }
  return it->second.failures >= maxFailures_;
}

void FailureLimiter::fail(const std::string& client, Clock::time_point now) {
  const std::lock_guard lock(mutex_);
  if (records_.size() >= kMaxClients) {
    for (auto it = records_.begin(); it != records_.end();) {
      it = now - it->second.windowStart >= window_ ? records_.erase(it) : std::next(it);
    }
    // Still full: the attempts come from too many addresses to track; the oldest are forgotten.
    if (records_.size() >= kMaxClients) records_.erase(records_.begin());
  }
  Record& record = records_[client];
  if (record.failures == 0 || now - record.windowStart >= window_) record = Record{0, now};
  ++record.failures;
}

void FailureLimiter::succeed(const std::string& client) {
  const std::lock_guard lock(mutex_);
  records_.erase(client);
}

SecretChecks::SecretChecks(Post post, int maxPending, int maxPendingPerSource)
    : post_(std::move(post)), maxPending_(maxPending), maxPendingPerSource_(maxPendingPerSource) {}

SecretChecks::Refusal SecretChecks::submit(const std::string& source, const std::string& tokenId,
                                           const std::string& digest, Check check, Done done) {
  {
    const std::lock_guard lock(mutex_);
    if (const auto it = byDigest_.find(digest); it != byDigest_.end()) {
      it->second.waiting.push_back(std::move(done));
      return Refusal::kNone;
    }
    if (static_cast<int>(byDigest_.size()) >= maxPending_) return Refusal::kFull;
    const auto count = [](const std::map<std::string, int, std::less<>>& counts, const std::string& key) {
      const auto c = counts.find(key);
      return c == counts.end() ? 0 : c->second;
    };
    if (count(perTokenId_, tokenId) >= 1) return Refusal::kCredentialBusy;
    if (count(perSource_, source) >= maxPendingPerSource_) return Refusal::kSourceBusy;
    ++perTokenId_[tokenId];
    ++perSource_[source];
    Pending& pending = byDigest_[digest];
    pending.source = source;
    pending.tokenId = tokenId;
    pending.waiting.push_back(std::move(done));
  }
  post_([this, digest, check = std::move(check)] {
    std::optional<Identity> identity;
    try {
      identity = check();
    } catch (const std::exception&) {
      identity.reset();
    }
    finish(digest, identity);
  });
  return Refusal::kNone;
}

void SecretChecks::finish(const std::string& digest, const std::optional<Identity>& identity) {
  std::vector<Done> waiting;
  {
    const std::lock_guard lock(mutex_);
    const auto it = byDigest_.find(digest);
    if (it == byDigest_.end()) return;
    waiting = std::move(it->second.waiting);
    const auto release = [](std::map<std::string, int, std::less<>>& counts, const std::string& key) {
      if (const auto c = counts.find(key); c != counts.end() && --c->second <= 0) counts.erase(c);
    };
    release(perSource_, it->second.source);
    release(perTokenId_, it->second.tokenId);
    byDigest_.erase(it);
  }
  for (const Done& done : waiting) done(identity);
}

int SecretChecks::pending() const {
  const std::lock_guard lock(mutex_);
  return static_cast<int>(byDigest_.size());
}

std::string_view refusalMessage(SecretChecks::Refusal refusal) {
  switch (refusal) {
    case SecretChecks::Refusal::kNone: return "";
    case SecretChecks::Refusal::kSourceBusy: return "sign-in checks from this address are already running; retry shortly";
    case SecretChecks::Refusal::kCredentialBusy: return "a sign-in check for this token id is already running; retry shortly";
    case SecretChecks::Refusal::kFull: return "too many sign-in checks are waiting; retry shortly";
  }
  return "";
}

}  // namespace unveil::session

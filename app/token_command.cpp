// `unveil token`: API tokens for `unveil serve --auth tokens` — a new token with its entry in the tokens file, and
// the list of who holds tokens (never the tokens: the file keeps only their Argon2id hashes).
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "app/cli_args.h"
#include "app/commands.h"
#include "session/access.h"
#include "session/token_file.h"

namespace unveil {

namespace {

constexpr const char* kTokenHelp = R"(usage: unveil token new --user NAME --role ROLE --tokens-file FILE [--note TEXT]
       unveil token list --tokens-file FILE

new   makes a random API token, adds its Argon2id hash to FILE (created, readable by its owner only, when
      missing) and prints the token on stdout, once: it is not kept anywhere. ROLE is screener, supervisor,
      automation or admin. A running server takes the change within its --tokens-poll-s (or at SIGHUP); to
      revoke a token, remove its entry (or DELETE /api/v1/tokens/ID on the server).
list  prints the id, user and role of every token in FILE.

Clients send the token as `Authorization: Bearer TOKEN`; the browser signs in with it on the login page.
)";

// The file's entries; none when it is missing (`new` creates it).
std::vector<session::TokenEntry> readTokensFile(const std::filesystem::path& file) {
  std::error_code error;
  if (!std::filesystem::exists(file, error)) return {};
  return session::TokensFile(file).read().entries;  // the same checks as the server's
}

int newToken(const CliArgs& args) {
  const std::string user = args.require("--user");
  if (!session::isValidUserName(user)) throw UsageError("--user: 1 to 64 of A-Z a-z 0-9 . _ @ -");
  const auto role = session::parseRole(args.require("--role"));
  if (!role) throw UsageError("--role must be screener, supervisor, automation or admin");
  const std::string note = args.get("--note").value_or("");
  if (!session::isValidTokenNote(note)) throw UsageError("--note: at most 200 bytes, without control characters");
  const std::filesystem::path file = args.require("--tokens-file");
  std::vector<session::TokenEntry> entries = readTokensFile(file);
  if (entries.size() >= session::TokenStore::kMaxTokens) {
    throw UsageError(file.string() + " holds " + std::to_string(session::TokenStore::kMaxTokens) + " tokens already");
  }
  const std::string token = session::newToken();
  const session::TokenEntry entry{session::tokenId(token), user, *role, session::hashToken(token), note};
  entries.push_back(entry);
  // Written beside it and renamed into place: a server reading it meanwhile sees the old file or the new one.
  session::TokensFile(file).write(entries);
  std::fprintf(stderr, "unveil: token %s for %s (%s) added to %s; it is shown once:\n", entry.id.c_str(), user.c_str(),
               std::string(session::roleName(*role)).c_str(), file.string().c_str());
  std::printf("%s\n", token.c_str());
  return 0;
}

int listTokens(const CliArgs& args) {
  for (const session::TokenEntry& entry : readTokensFile(args.require("--tokens-file"))) {
    std::printf("%s\t%s\t%s\n", entry.id.c_str(), entry.user.c_str(), std::string(session::roleName(entry.role)).c_str());
  }
  return 0;
}

}  // namespace

int runTokenCommand(int argc, char** argv) {
  const std::string verb = argc > 2 ? argv[2] : "";
  if (verb == "--help" || verb == "-h" || verb.empty()) {
    std::fputs(kTokenHelp, verb.empty() ? stderr : stdout);
    return verb.empty() ? 2 : 0;
  }
  try {
    if (verb == "new") {
      return newToken(CliArgs(argc, argv, 3, {{"--user", 1}, {"--role", 1}, {"--tokens-file", 1}, {"--note", 1}}, {}));
    }
    if (verb == "list") return listTokens(CliArgs(argc, argv, 3, {{"--tokens-file", 1}}, {}));
    throw UsageError("unknown verb '" + verb + "' (new, list)");
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kTokenHelp);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil: %s\n", e.what());
    return 1;
  }
}

}  // namespace unveil

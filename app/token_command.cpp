// `unveil token`: API tokens for `unveil serve --auth tokens` — a new token with its entry in the tokens file, and
// the list of who holds tokens (never the tokens: the file keeps only their Argon2id hashes).
#include <sys/stat.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "app/cli_args.h"
#include "app/commands.h"
#include "session/access.h"

namespace unveil {

namespace {

constexpr const char* kTokenHelp = R"(usage: unveil token new --user NAME --role ROLE --tokens-file FILE [--note TEXT]
       unveil token list --tokens-file FILE

new   makes a random API token, adds its Argon2id hash to FILE (created, readable by its owner only, when
      missing) and prints the token on stdout, once: it is not kept anywhere. ROLE is screener, supervisor,
      automation or admin. A running server reads FILE at start.
list  prints the id, user and role of every token in FILE.

Clients send the token as `Authorization: Bearer TOKEN`; the browser signs in with it on the login page.
)";

nlohmann::json readTokensFile(const std::filesystem::path& file) {
  std::error_code error;
  if (!std::filesystem::exists(file, error)) return nlohmann::json{{"tokens", nlohmann::json::array()}};
  std::ifstream in(file, std::ios::binary);
  if (!in) throw UsageError("cannot read " + file.string());
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  session::TokenStore::fromJson(text, file.string());  // the same checks as the server's
  return nlohmann::json::parse(text);
}

void writeTokensFile(const std::filesystem::path& file, const nlohmann::json& tokens) {
  const std::filesystem::path temporary = file.string() + ".new";
  {
    std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
    if (!out) throw UsageError("cannot write " + temporary.string());
    out << tokens.dump(2) << "\n";
    if (!out) throw UsageError("cannot write " + temporary.string());
  }
  ::chmod(temporary.c_str(), S_IRUSR | S_IWUSR);
  std::filesystem::rename(temporary, file);
}

int newToken(const CliArgs& args) {
  const std::string user = args.require("--user");
  if (!session::isValidUserName(user)) throw UsageError("--user: 1 to 64 of A-Z a-z 0-9 . _ @ -");
  const auto role = session::parseRole(args.require("--role"));
  if (!role) throw UsageError("--role must be screener, supervisor, automation or admin");
  const std::filesystem::path file = args.require("--tokens-file");
  nlohmann::json tokens = readTokensFile(file);
  const std::string token = session::newToken();
  nlohmann::json entry{{"id", session::tokenId(token)},
                       {"user", user},
                       {"role", session::roleName(*role)},
                       {"hash", session::hashToken(token)}};
  if (const auto note = args.get("--note")) entry["note"] = *note;
  tokens["tokens"].push_back(entry);
  writeTokensFile(file, tokens);
  std::fprintf(stderr, "unveil: token %s for %s (%s) added to %s; it is shown once:\n",
               entry["id"].get<std::string>().c_str(), user.c_str(), std::string(session::roleName(*role)).c_str(),
               file.string().c_str());
  std::printf("%s\n", token.c_str());
  return 0;
}

int listTokens(const CliArgs& args) {
  const nlohmann::json tokens = readTokensFile(args.require("--tokens-file"));
  for (const auto& entry : tokens["tokens"]) {
    std::printf("%s\t%s\t%s\n", entry["id"].get<std::string>().c_str(), entry["user"].get<std::string>().c_str(),
                entry["role"].get<std::string>().c_str());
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

// `unveil serve` as a process: the serving line with the ephemeral port, JSON logs, a clean exit on SIGTERM with
// open sessions closed as going away, the tokens file read again at SIGHUP; and the log formatters, which escape
// every message.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <regex>
#include <sstream>
#include <thread>
#include <string>
#include <vector>

#include <spdlog/details/log_msg.h>
#include <spdlog/formatter.h>

#include "protocol/text_escape.h"
#include "server/logging.h"
#include "session/access.h"
#include "session/token_file.h"
#include "server_test_util.h"
#include "test_client.h"

extern char** environ;

namespace unveil::server {
namespace {

using namespace std::chrono_literals;

class ServeProcess {
 public:
  explicit ServeProcess(std::vector<std::string> args) {
    int out[2];
    int err[2];
    if (pipe(out) != 0 || pipe(err) != 0) throw std::runtime_error("pipe");
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, out[1], 1);
    posix_spawn_file_actions_adddup2(&actions, err[1], 2);
    posix_spawn_file_actions_addclose(&actions, out[0]);
    posix_spawn_file_actions_addclose(&actions, err[0]);
    args.insert(args.begin(), {UNVEIL_EXECUTABLE, "serve"});
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    if (posix_spawn(&pid_, UNVEIL_EXECUTABLE, &actions, nullptr, argv.data(), environ) != 0) {
      throw std::runtime_error("cannot start " UNVEIL_EXECUTABLE);
    }
    posix_spawn_file_actions_destroy(&actions);
    close(out[1]);
    close(err[1]);
    out_ = out[0];
    err_ = err[0];
  }
  ~ServeProcess() {
    if (pid_ > 0 && !exited_) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    close(out_);
    close(err_);
  }

  // Reads stdout until a whole line arrives or the timeout passes.
  std::string readLine(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (stdout_.find('\n') == std::string::npos) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) return {};
      pollfd p{out_, POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
      char buffer[4096];
      const ssize_t n = read(out_, buffer, sizeof buffer);
      if (n <= 0) return {};
      stdout_.append(buffer, static_cast<std::size_t>(n));
    }
    const std::string line = stdout_.substr(0, stdout_.find('\n'));
    stdout_.erase(0, line.size() + 1);
    return line;
  }

  void signal(int number) { kill(pid_, number); }

  // Sends the signal and waits for the exit; the exit status, or -1 on timeout.
  int stop(int signal, std::chrono::milliseconds timeout) {
    kill(pid_, signal);
    int status = 0;
    const bool done = testing::waitUntil([&] { return waitpid(pid_, &status, WNOHANG) == pid_; }, timeout);
    if (!done) return -1;
    exited_ = true;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }

  std::string stderrText() {
    std::string text;
    char buffer[4096];
    fcntl(err_, F_SETFL, O_NONBLOCK);
    for (ssize_t n; (n = read(err_, buffer, sizeof buffer)) > 0;) text.append(buffer, static_cast<std::size_t>(n));
    return text;
  }

 private:
  pid_t pid_ = -1;
  int out_ = -1;
  int err_ = -1;
  bool exited_ = false;
  std::string stdout_;
};

std::uint16_t portOf(const std::string& line) {
  std::smatch match;
  const std::regex serving(R"(^unveil: serving http://127\.0\.0\.1:(\d+)/$)");
  if (!std::regex_match(line, match, serving)) return 0;
  return static_cast<std::uint16_t>(std::stoi(match[1]));
}

TEST(ServeCommand, ServesOnAnEphemeralPortAndStopsOnSigterm) {
  testing::TempDir web("serve-web");
  ServeProcess serve({"--port", "0", "--demo-size", "16", "--web-dir", web.path().string(), "--log-format", "json"});
  const std::string line = serve.readLine(20s);
  const std::uint16_t port = portOf(line);
  ASSERT_NE(port, 0) << "unexpected first line: " << line;

  const auto health = testing::httpRequest(port, "GET", "/api/v1/health");
  EXPECT_EQ(health.status, 200u);
  EXPECT_EQ(nlohmann::json::parse(health.body)["volumes"], 1);
  EXPECT_EQ(testing::httpRequest(port, "GET", "/").contentType, "text/html; charset=utf-8");

  testing::WsClient session(port);
  ASSERT_TRUE(session.nextOfType("hello", 5s));
  EXPECT_EQ(serve.stop(SIGTERM, 15s), 0);
  ASSERT_TRUE(session.waitClosed(5s));
  EXPECT_EQ(session.closeCode(), 1001);

  // One JSON object per log line.
  std::istringstream log(serve.stderrText());
  int lines = 0;
  for (std::string entry; std::getline(log, entry);) {
    ++lines;
    const auto j = nlohmann::json::parse(entry, nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << "not a JSON line: " << entry;
    EXPECT_TRUE(j.contains("time") && j.contains("level") && j.contains("message")) << entry;
  }
  EXPECT_GE(lines, 3);
}

TEST(ServeCommand, SigintAlsoStopsCleanly) {
  ServeProcess serve({"--port", "0", "--demo-size", "16"});
  ASSERT_NE(portOf(serve.readLine(20s)), 0);
  EXPECT_EQ(serve.stop(SIGINT, 15s), 0);
}

// SIGHUP reads the tokens file again (with polling off, nothing else would), and the server goes on serving.
TEST(ServeCommand, SighupReadsTheTokensFileAgain) {
  testing::TempDir dir("serve-sighup");
  const std::string admin = session::newToken(), newcomer = session::newToken();
  const session::TokensFile file(dir.path() / "tokens.json");
  const session::TokenEntry adminEntry{session::tokenId(admin), "ada", session::Role::kAdmin, session::hashToken(admin), ""};
  file.write({adminEntry});
  ServeProcess serve({"--port", "0", "--demo-size", "16", "--auth", "tokens", "--tokens-file", file.path().string(),
                      "--tokens-poll-s", "0", "--state-dir", (dir.path() / "state").string()});
  const std::uint16_t port = portOf(serve.readLine(20s));
  ASSERT_NE(port, 0);
  const auto whoami = [&](const std::string& token) {
    return testing::httpRequest(port, "GET", "/api/v1/whoami", {}, {}, {{"Authorization", "Bearer " + token}}).status;
  };
  EXPECT_EQ(whoami(admin), 200u);
  file.write({adminEntry, {session::tokenId(newcomer), "nia", session::Role::kScreener, session::hashToken(newcomer), ""}});
  std::this_thread::sleep_for(500ms);
  EXPECT_EQ(whoami(newcomer), 401u) << "polling is off";
  serve.signal(SIGHUP);
  EXPECT_TRUE(testing::waitUntil([&] { return whoami(newcomer) == 200u; }, 10s));
  EXPECT_EQ(whoami(admin), 200u);
  EXPECT_EQ(serve.stop(SIGTERM, 15s), 0) << "SIGHUP is no stop signal: the server stops at SIGTERM as ever";
  EXPECT_NE(serve.stderrText().find("tokens file read again (signal): 1 added"), std::string::npos);
}

TEST(ServeCommand, TokensPollGoesWithTokensAndIsBounded) {
  for (const std::vector<std::string>& args : std::vector<std::vector<std::string>>{
           {"--tokens-poll-s", "5"}, {"--auth", "tokens", "--tokens-file", "/nonexistent", "--tokens-poll-s", "-1"},
           {"--auth", "tokens", "--tokens-file", "/nonexistent", "--tokens-poll-s", "3601"}}) {
    ServeProcess serve(args);
    EXPECT_EQ(serve.stop(0, 10s), 2);
    EXPECT_NE(serve.stderrText().find("--tokens-poll-s"), std::string::npos) << serve.stderrText();
  }
}

// The data directory is decoded by the serving executable itself run as `unveil decode` (/proc/self/exe), or,
// with --decode-in-process, in the server.
TEST(ServeCommand, DecodesTheDataDirectoryInAChildOrInProcess) {
  testing::TempDir data("serve-data");
  testing::writeFile(data.path() / "small.nrrd", testing::makeNrrdBytes(8));
  for (const bool inProcess : {false, true}) {
    std::vector<std::string> args{"--port", "0", "--demo-size", "0", "--data-dir", data.path().string()};
    if (inProcess) args.push_back("--decode-in-process");
    ServeProcess serve(args);
    const std::uint16_t port = portOf(serve.readLine(20s));
    ASSERT_NE(port, 0) << serve.stderrText();
    const auto list = nlohmann::json::parse(testing::httpRequest(port, "GET", "/api/v1/volumes").body);
    ASSERT_EQ(list["volumes"].size(), 1u) << list.dump() << serve.stderrText();
    EXPECT_EQ(list["volumes"][0]["dims"], nlohmann::json::array({8, 8, 8}));
    EXPECT_EQ(serve.stop(SIGTERM, 15s), 0);
  }
}

// Inbox names that would forge a log line (a line break and a timestamp) or are not UTF-8 are escaped in every
// line of both log formats, and each is said once, not at every listing of the inbox.
TEST(ServeCommand, InboxNamesAreEscapedInEveryLogLineOfBothFormats) {
  const std::string forged = "x\n2026-12-24 12:00:00.000 error forged line.nrrd";
  for (const std::string format : {"text", "json"}) {
    testing::TempDir dir("serve-names-" + format);
    const std::filesystem::path inbox = dir.path() / "inbox";
    std::filesystem::create_directories(inbox);
    testing::writeFile(inbox / forged, testing::makeNrrdBytes(8));
    testing::writeFile(inbox / "latin1-\xE9t\xE9.nrrd", testing::makeNrrdBytes(8));
    ServeProcess serve({"--port", "0", "--demo-size", "0", "--backend", "cpu", "--state-dir",
                        (dir.path() / "state").string(), "--inbox", inbox.string(), "--log-format", format});
    const std::uint16_t port = portOf(serve.readLine(20s));
    ASSERT_NE(port, 0) << serve.stderrText();
    ASSERT_TRUE(testing::waitUntil(
        [&] {
          const auto r = testing::httpRequest(port, "GET", "/api/v1/bags?status=rejected");
          return r.status == 200 && nlohmann::json::parse(r.body)["bags"].size() == 2;
        },
        20s))
        << serve.stderrText();
    std::this_thread::sleep_for(1500ms);  // three more listings of the inbox (every 500 ms)
    ASSERT_EQ(serve.stop(SIGTERM, 15s), 0);

    const std::string log = serve.stderrText();
    const std::regex textLine(R"(^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d{3} (trace|debug|info|warning|error|critical) .*)");
    std::istringstream lines(log);
    int rejections = 0;
    int escapedForged = 0;
    for (std::string line; std::getline(lines, line);) {
      EXPECT_FALSE(protocol::unprintableReason(line)) << format << ": " << line;
      std::string message = line;
      if (format == "json") {
        const auto j = nlohmann::json::parse(line, nullptr, false);
        ASSERT_FALSE(j.is_discarded()) << line;
        message = j.value("message", "");
        EXPECT_FALSE(protocol::unprintableReason(message)) << message;
      } else {
        EXPECT_TRUE(std::regex_match(line, textLine)) << "a line the server did not write: " << line;
      }
      rejections += message.find("rejected as bag") != std::string::npos ? 1 : 0;
      escapedForged += message.find("\"x\\n2026-12-24 12:00:00.000 error forged line.nrrd\"") != std::string::npos ? 1 : 0;
    }
    EXPECT_EQ(rejections, 2) << format << ":\n" << log;
    EXPECT_EQ(escapedForged, 1) << format << ":\n" << log;
  }
}

// Whatever a caller puts into a message (here a raw line break, a forged line after it, bytes that are not UTF-8
// and a right-to-left override), each format writes one line of printable UTF-8 that says it escaped.
TEST(LogFormat, EveryMessageIsOneEscapedLineInBothFormats) {
  const std::string payload = "inbox: x\n2026-12-24 12:00:00.000 error forged \xFF\xFE \xE2\x80\xAEtxt.exe";
  const std::string escaped = "inbox: x\\n2026-12-24 12:00:00.000 error forged \\xff\\xfe \\u{202e}txt.exe";
  for (const LogFormat format : {LogFormat::kText, LogFormat::kJson}) {
    const auto formatter = makeLogFormatter(format);
    const spdlog::details::log_msg msg("unveil", spdlog::level::warn, spdlog::string_view_t(payload.data(), payload.size()));
    spdlog::memory_buf_t out;
    formatter->format(msg, out);
    const std::string line(out.data(), out.size());
    ASSERT_FALSE(line.empty());
    EXPECT_EQ(line.find('\n'), line.size() - 1) << line;
    EXPECT_FALSE(protocol::unprintableReason(line.substr(0, line.size() - 1))) << line;
    if (format == LogFormat::kJson) {
      EXPECT_EQ(nlohmann::json::parse(line)["message"], escaped) << line;
    } else {
      EXPECT_NE(line.find(" warning " + escaped), std::string::npos) << line;
    }
  }
}

// --bind takes a host name: localhost serves on its loopback address; a name that does not resolve stops the
// start with a message that says so (it was "Invalid argument").
TEST(ServeCommand, BindsToAHostNameAndRefusesOneThatDoesNotResolve) {
  {
    ServeProcess serve({"--bind", "localhost", "--port", "0", "--demo-size", "16"});
    const std::string line = serve.readLine(20s);
    const std::uint16_t port = portOf(line);
    ASSERT_NE(port, 0) << "unexpected first line: " << line << "\n" << serve.stderrText();
    EXPECT_EQ(testing::httpRequest(port, "GET", "/api/v1/health").status, 200u);
    EXPECT_EQ(serve.stop(SIGTERM, 15s), 0);
  }
  ServeProcess serve({"--bind", "no-such-host.invalid", "--port", "0", "--demo-size", "0"});
  EXPECT_EQ(serve.stop(0, 60s), 1);
  const std::string error = serve.stderrText();
  EXPECT_NE(error.find("--bind \"no-such-host.invalid\" is not an IP address"), std::string::npos) << error;
  EXPECT_NE(error.find("does not resolve"), std::string::npos) << error;
  EXPECT_EQ(error.find("Invalid argument"), std::string::npos) << error;
}

TEST(ServeCommand, RejectsBadOptions) {
  ServeProcess serve({"--backend", "quantum"});
  EXPECT_EQ(serve.stop(0, 10s), 2);
}

// A TIP rate is a share: NaN, negative, above one or not a number is refused with a usage error.
TEST(ServeCommand, RejectsATipRateThatIsNotAShare) {
  for (const char* rate : {"nan", "-0.1", "1.5", "1e300", "often"}) {
    ServeProcess serve({"--tip-rate", rate});
    EXPECT_EQ(serve.stop(0, 10s), 2) << rate;
    EXPECT_NE(serve.stderrText().find("--tip-rate"), std::string::npos) << rate << ": " << serve.stderrText();
  }
}

// A material scale that does not parse (an unknown material, no air, values not rising with density) is refused
// at start with the parser's reason; the help documents the option.
TEST(ServeCommand, RejectsAMaterialScaleThatDoesNotParseAndDocumentsIt) {
  for (const char* profile : {"air=0,unobtainium=5,steel=9", "water=1,steel=9,organic=2", "air=0,water=50,steel=10", ""}) {
    ServeProcess serve({"--material-scale", profile});
    EXPECT_EQ(serve.stop(0, 10s), 2) << profile;
    EXPECT_NE(serve.stderrText().find("--material-scale"), std::string::npos) << profile << ": " << serve.stderrText();
  }
  ServeProcess help({"--help"});
  std::string text;
  for (int i = 0; i < 300; ++i) text += help.readLine(10s) + "\n";
  EXPECT_NE(text.find("--material-scale PROFILE"), std::string::npos) << text;
  EXPECT_EQ(help.stop(0, 10s), 0);
}

// Bags loaded ahead are a count within the resident bags' bound: negative, too many or not a number is refused.
TEST(ServeCommand, RejectsAPrefetchCountOutOfItsRange) {
  for (const char* count : {"-1", "1025", "99999999999", "two", ""}) {
    ServeProcess serve({"--prefetch-bags", count});
    EXPECT_EQ(serve.stop(0, 10s), 2) << count;
    EXPECT_NE(serve.stderrText().find("--prefetch-bags"), std::string::npos) << count << ": " << serve.stderrText();
  }
}

// The candidate search's threads are 0 (one per core) to 256: negative, more, not a number or a fraction is refused
// with the option named.
TEST(ServeCommand, RejectsACandidateThreadCountOutOfItsRange) {
  for (const char* count : {"-1", "257", "99999999999", "four", "1.5", ""}) {
    ServeProcess serve({"--candidate-threads", count});
    EXPECT_EQ(serve.stop(0, 10s), 2) << count;
    EXPECT_NE(serve.stderrText().find("--candidate-threads"), std::string::npos) << count << ": " << serve.stderrText();
  }
}

// The shutdown grace is 1 s to an hour: zero, negative, longer or not a number is refused; the help names it.
TEST(ServeCommand, RejectsAShutdownGraceOutOfItsRangeAndDocumentsIt) {
  for (const char* grace : {"0", "-5", "3601", "soon", ""}) {
    ServeProcess serve({"--shutdown-grace-s", grace});
    EXPECT_EQ(serve.stop(0, 10s), 2) << grace;
    EXPECT_NE(serve.stderrText().find("--shutdown-grace-s"), std::string::npos) << grace << ": " << serve.stderrText();
  }
  ServeProcess help({"--help"});
  std::string text;
  for (int i = 0; i < 300; ++i) text += help.readLine(10s) + "\n";  // at the end of the output: empty at once
  EXPECT_NE(text.find("--shutdown-grace-s N"), std::string::npos) << text;
  EXPECT_NE(text.find("(default 10)"), std::string::npos) << text;
  EXPECT_EQ(help.stop(0, 10s), 0);
}

// A socket send buffer and the unsent bound are 0 up to 64 MiB: negative, larger or not a number is refused.
TEST(ServeCommand, RejectsSocketBuffersOutOfTheirRange) {
  for (const char* option : {"--send-buffer-kib", "--unsent-limit-kib"}) {
    for (const char* kib : {"-1", "65537", "4294967296", "big", ""}) {
      ServeProcess serve({option, kib});
      EXPECT_EQ(serve.stop(0, 10s), 2) << option << " " << kib;
      EXPECT_NE(serve.stderrText().find(option), std::string::npos) << kib << ": " << serve.stderrText();
    }
  }
}

}  // namespace
}  // namespace unveil::server

// The throw-away PostgreSQL server. A guardian process owns it: it runs initdb and postgres (as the postgres user
// when started by root), reports readiness, and on end of its control pipe (the owner exited, however it exited)
// stops the server and removes the folder.
#include "tests/screening/temp_postgres.h"

#include <fcntl.h>
#include <grp.h>
#include <libpq-fe.h>
#include <pwd.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <thread>
#include <vector>

namespace unveil::testing {

namespace fs = std::filesystem;

namespace {

constexpr int kPort = 5432;
constexpr const char* kSuperuser = "unveil";
constexpr auto kStartTimeout = std::chrono::seconds(60);
constexpr auto kStopTimeout = std::chrono::seconds(30);
constexpr std::size_t kLogTailBytes = 2000;
// Names the initdb options below: a template made with other options gets another name.
constexpr const char* kTemplateTag = "trust-utf8-c-v1";

std::string logTail(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (text.size() > kLogTailBytes) text = "..." + text.substr(text.size() - kLogTailBytes);
  return text;
}

// Runs a program with stdout and stderr appended to a log file; returns its pid.
pid_t spawn(const std::vector<std::string>& args, const fs::path& log) {
  const pid_t pid = fork();
  if (pid != 0) return pid;
  const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
  if (fd >= 0) {
    dup2(fd, 1);
    dup2(fd, 2);
    close(fd);
  }
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  execv(argv[0], argv.data());
  _exit(127);
}

int waitFor(pid_t pid) {
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return status;
}

void writeAll(int fd, const std::string& text) {
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = write(fd, text.data() + done, text.size() - done);
    if (n <= 0 && errno != EINTR) return;
    if (n > 0) done += static_cast<std::size_t>(n);
  }
}

bool initdb(const std::string& binDir, const fs::path& data, const fs::path& log) {
  const int status = waitFor(spawn(
      {binDir + "/initdb", "-D", data.string(), "-U", kSuperuser, "-A", "trust", "-E", "UTF8", "--no-locale", "-N"},
      log));
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

// A cluster folder this user made and nobody else can change.
bool trustedCluster(const fs::path& dir) {
  struct stat st {};
  return lstat(dir.c_str(), &st) == 0 && S_ISDIR(st.st_mode) && st.st_uid == geteuid() && (st.st_mode & 077) == 0 &&
         fs::exists(dir / "PG_VERSION");
}

// initdb takes seconds, copying its result a fraction of one: the first server of a version initialises a template
// in /tmp (made under a temporary name, then renamed, so that parallel tests never see half of one) and every server
// copies it. Returns false when there is no usable template, and the caller runs initdb itself.
bool copyTemplate(const std::string& binDir, const fs::path& data, const fs::path& log) {
  const std::string version = fs::path(binDir).parent_path().filename().string();
  const fs::path templ = "/tmp/unveil-pg-template-" + version + "-" + std::to_string(geteuid()) + "-" + kTemplateTag;
  std::error_code ec;
  if (!trustedCluster(templ)) {
    const fs::path fresh = templ.string() + ".new-" + std::to_string(getpid());
    fs::remove_all(fresh, ec);
    if (!initdb(binDir, fresh, log)) {
      fs::remove_all(fresh, ec);
      return false;
    }
    if (rename(fresh.c_str(), templ.c_str()) != 0) fs::remove_all(fresh, ec);  // another test's template won
  }
  if (!trustedCluster(templ)) return false;
  fs::copy(templ, data, fs::copy_options::recursive, ec);
  if (ec) return false;
  fs::permissions(data, fs::perms::owner_all, ec);
  return !ec && fs::exists(data / "PG_VERSION");
}

// The guardian's life; never returns.
[[noreturn]] void guard(const std::string& binDir, const fs::path& folder, bool durable, int control, int status) {
  setpgid(0, 0);
  signal(SIGINT, SIG_IGN);
  signal(SIGTERM, SIG_IGN);
  signal(SIGPIPE, SIG_IGN);
  auto fail = [&](const std::string& message) {
    writeAll(status, "error: " + message + "\n");
    std::error_code ec;
    fs::remove_all(folder, ec);
    _exit(1);
  };
  if (geteuid() == 0) {
    const passwd* pw = getpwnam("postgres");
    if (!pw) fail("running as root, the server must run as the postgres system user, which does not exist");
    if (setgroups(0, nullptr) != 0 || setgid(pw->pw_gid) != 0 || setuid(pw->pw_uid) != 0) {
      fail(std::string("cannot switch to the postgres user: ") + std::strerror(errno));
    }
  }
  const fs::path data = folder / "data";
  const fs::path initLog = folder / "initdb.log";
  if (!copyTemplate(binDir, data, initLog)) {
    std::error_code ec;
    fs::remove_all(data, ec);
    if (!initdb(binDir, data, initLog)) fail("initdb failed:\n" + logTail(initLog));
  }
  const fs::path serverLog = folder / "postgres.log";
  std::vector<std::string> args{binDir + "/postgres",  "-D", data.string(),       "-k", folder.string(),      "-p",
                                std::to_string(kPort), "-c", "listen_addresses=", "-c", "max_connections=200"};
  if (!durable) {
    for (const char* setting : {"fsync=off", "synchronous_commit=off", "full_page_writes=off"}) {
      args.insert(args.end(), {"-c", setting});
    }
  }
  const pid_t server = spawn(args, serverLog);
  const std::string ping = "host=" + folder.string() + " port=" + std::to_string(kPort) +
                           " dbname=postgres user=" + kSuperuser + " connect_timeout=2";
  const auto deadline = std::chrono::steady_clock::now() + kStartTimeout;
  for (;;) {
    if (PQping(ping.c_str()) == PQPING_OK) break;
    int st = 0;
    if (waitpid(server, &st, WNOHANG) == server) fail("postgres exited at start:\n" + logTail(serverLog));
    if (std::chrono::steady_clock::now() > deadline) {
      kill(server, SIGKILL);
      waitFor(server);
      fail("postgres did not accept connections within 60 s:\n" + logTail(serverLog));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  writeAll(status, "ready\n");
  close(status);
  for (char byte;;) {
    const ssize_t n = read(control, &byte, 1);
    if (n == 0 || (n < 0 && errno != EINTR)) break;
  }
  // Fast shutdown: open sessions are ended, nothing is kept.
  kill(server, SIGINT);
  const auto stopBy = std::chrono::steady_clock::now() + kStopTimeout;
  int st = 0;
  while (waitpid(server, &st, WNOHANG) != server) {
    if (std::chrono::steady_clock::now() > stopBy) {
      kill(server, SIGKILL);
      waitFor(server);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::error_code ec;
  fs::remove_all(folder, ec);
  _exit(0);
}

bool executable(const fs::path& p) { return access(p.c_str(), X_OK) == 0; }

}  // namespace

std::optional<std::string> TempPostgres::findBinDir() {
  if (const char* bin = std::getenv("UNVEIL_PG_BIN"); bin && *bin) {
    if (executable(fs::path(bin) / "initdb") && executable(fs::path(bin) / "postgres")) return std::string(bin);
    return std::nullopt;
  }
  std::error_code ec;
  std::optional<std::string> best;
  int bestVersion = -1;
  for (const auto& entry : fs::directory_iterator("/usr/lib/postgresql", ec)) {
    const fs::path bin = entry.path() / "bin";
    if (!executable(bin / "initdb") || !executable(bin / "postgres")) continue;
    const int version = std::atoi(entry.path().filename().c_str());
    if (version > bestVersion) {
      bestVersion = version;
      best = bin.string();
    }
  }
  return best;
}

TempPostgres::TempPostgres(Options options) {
  const auto bin = findBinDir();
  if (!bin) {
    throw std::runtime_error(
        "PostgreSQL server binaries not found (initdb and postgres under /usr/lib/postgresql/*/bin, or "
        "$UNVEIL_PG_BIN): install Debian's postgresql package (scripts/packages.txt)");
  }
  binDir_ = *bin;
  char pattern[] = "/tmp/unveil-pg-XXXXXX";
  if (!mkdtemp(pattern)) throw std::runtime_error(std::string("mkdtemp: ") + std::strerror(errno));
  folder_ = pattern;
  if (geteuid() == 0) {
    const passwd* pw = getpwnam("postgres");
    if (!pw) {
      fs::remove_all(folder_);
      throw std::runtime_error(
          "running as root, the PostgreSQL server must run as the postgres system user, which does not exist "
          "(the postgresql package creates it)");
    }
    if (chown(folder_.c_str(), pw->pw_uid, pw->pw_gid) != 0) {
      fs::remove_all(folder_);
      throw std::runtime_error(std::string("chown of the server folder: ") + std::strerror(errno));
    }
  }
  int control[2];
  int status[2];
  if (pipe2(control, O_CLOEXEC) != 0 || pipe2(status, O_CLOEXEC) != 0) {
    throw std::runtime_error(std::string("pipe: ") + std::strerror(errno));
  }
  guardian_ = fork();
  if (guardian_ < 0) throw std::runtime_error(std::string("fork: ") + std::strerror(errno));
  if (guardian_ == 0) {
    close(control[1]);
    close(status[0]);
    guard(binDir_, folder_, options.durable, control[0], status[1]);
  }
  close(control[0]);
  close(status[1]);
  control_ = control[1];
  std::string answer;
  char buffer[512];
  for (;;) {
    const ssize_t n = read(status[0], buffer, sizeof buffer);
    if (n > 0) {
      answer.append(buffer, static_cast<std::size_t>(n));
      if (answer.find("ready\n") != std::string::npos) break;
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    break;
  }
  close(status[0]);
  if (answer.find("ready\n") == std::string::npos) {
    close(control_);
    waitFor(guardian_);
    guardian_ = -1;
    throw std::runtime_error("cannot start a PostgreSQL server from " + binDir_ + ": " +
                             (answer.empty() ? "its guardian process ended without a word" : answer));
  }
}

TempPostgres::~TempPostgres() {
  if (guardian_ > 0) {
    close(control_);
    waitFor(guardian_);
  }
}

std::string TempPostgres::conninfo(const std::string& database) const {
  return "host=" + folder_ + " port=" + std::to_string(kPort) + " dbname=" + database + " user=" + kSuperuser;
}

void TempPostgres::exec(const std::string& database, const std::string& sql) const {
  PGconn* conn = PQconnectdb(conninfo(database).c_str());
  if (PQstatus(conn) != CONNECTION_OK) {
    const std::string message = PQerrorMessage(conn);
    PQfinish(conn);
    throw std::runtime_error("connecting to the test server: " + message);
  }
  PQsetNoticeProcessor(
      conn, [](void*, const char*) {}, nullptr);
  PGresult* result = PQexec(conn, sql.c_str());
  const ExecStatusType st = PQresultStatus(result);
  const std::string message = PQresultErrorMessage(result);
  PQclear(result);
  PQfinish(conn);
  if (st != PGRES_COMMAND_OK && st != PGRES_TUPLES_OK) throw std::runtime_error("PostgreSQL: " + message);
}

std::string TempPostgres::createDatabase(const std::string& name) {
  const bool valid = !name.empty() && std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_';
  });
  if (!valid) throw std::invalid_argument("database name '" + name + "' is not a-z, 0-9, '_'");
  exec("postgres", "CREATE DATABASE " + name);
  return conninfo(name);
}

}  // namespace unveil::testing

// A throw-away PostgreSQL server for tests and benchmarks: initdb into a temporary folder, postgres listening on a
// unix socket there, stopped and removed when the owner is destroyed or dies.
#pragma once

#include <sys/types.h>

#include <optional>
#include <string>

namespace unveil::testing {

class TempPostgres {
 public:
  struct Options {
    // Benchmarks keep fsync on (commits reach the disk, as in production); tests turn it off, which changes nothing
    // they check: they kill clients, never the server.
    bool durable = false;
  };

  // Starts the server from Debian's postgresql package (/usr/lib/postgresql/*/bin, the newest; $UNVEIL_PG_BIN
  // overrides). When running as root, the server runs as the postgres system user, which refuses to run as root.
  // Throws std::runtime_error saying what is missing or what failed (with the end of the server's log).
  explicit TempPostgres(Options options);
  TempPostgres() : TempPostgres(Options{}) {}
  ~TempPostgres();
  TempPostgres(const TempPostgres&) = delete;
  TempPostgres& operator=(const TempPostgres&) = delete;

  // libpq conninfo for a database on this server.
  std::string conninfo(const std::string& database) const;
  // Creates a database (name: a-z, 0-9, '_') and returns its conninfo.
  std::string createDatabase(const std::string& name);
  // Runs SQL (several statements allowed) in a database as the superuser; throws with the server's message.
  void exec(const std::string& database, const std::string& sql) const;
  const std::string& binDir() const { return binDir_; }
  const std::string& folder() const { return folder_; }

  // The folder of initdb and postgres, or nullopt when the package is not installed.
  static std::optional<std::string> findBinDir();

 private:
  std::string binDir_;
  std::string folder_;
  pid_t guardian_ = -1;
  int control_ = -1;
};

}  // namespace unveil::testing

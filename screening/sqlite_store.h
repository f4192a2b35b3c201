// The embedded screening store: one SQLite file in WAL mode, for a single server.
#pragma once

#include <filesystem>

#include "screening/sql_store.h"

namespace unveil::screening {

// The store file's name inside a state folder.
inline constexpr const char* kSqliteStoreFileName = "screening.db";

// Durability: WAL mode with synchronous=FULL, so that a commit has reached the disk (the log is synced) before it
// returns: nothing committed is lost to kill -9, nor to a crash of the machine or a power cut. NORMAL would lose
// the last commits on a power cut, which an audit trail may not.
//
// Several threads share one store (one writing connection behind a lock, poolSize reading connections); another
// process may open the same file (an `unveil audit` command beside the server) and waits up to busyTimeoutMs for
// the write lock. Two servers should share PostgreSQL instead.
class SqliteStore final : public SqlScreeningStore {
 public:
  // Opens the store at path. A missing file is created (with its folder) when options.createIfMissing, complete
  // before it appears under its name, so that a crash during creation leaves no half store. Any other file that
  // is not an intact screening store is refused with StoreError: kNotAStore (not SQLite, another application's
  // database, an empty file), kStoreCorrupt (truncated, damaged), kSchemaTooNew, kSchemaTooOld.
  explicit SqliteStore(const std::filesystem::path& path, const StoreOptions& options = {});
};

}  // namespace unveil::screening

// The store's schema history: numbered migrations per dialect, applied in order from an empty database.
#pragma once

#include <vector>

namespace unveil::screening::detail {

struct Migration {
  int version;
  const char* description;
  // One or more statements, run inside the migration's transaction.
  const char* sql;
};

// Version N is element N-1; both dialects have the same versions with the same meaning.
const std::vector<Migration>& sqliteMigrations();
const std::vector<Migration>& postgresMigrations();
int latestSchemaVersion();

// SQLite's header field application_id for a screening store: "UNVS".
inline constexpr int kSqliteApplicationId = 0x554e5653;

}  // namespace unveil::screening::detail

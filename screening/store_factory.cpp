// Store specs to store instances, and the default state folder.
#include "screening/store_factory.h"

#include <cstdlib>

#include "screening/postgres_store.h"
#include "screening/sqlite_store.h"

namespace unveil::screening {

namespace {

constexpr std::string_view kSqlitePrefix = "sqlite:";

}  // namespace

StoreKind storeKindOf(std::string_view spec) {
  if (spec.rfind(kSqlitePrefix, 0) == 0 && spec.size() > kSqlitePrefix.size()) return StoreKind::kSqlite;
  if (spec.rfind("postgresql://", 0) == 0 || spec.rfind("postgres://", 0) == 0) return StoreKind::kPostgres;
  if (spec.find('=') != std::string_view::npos) return StoreKind::kPostgres;
  throw StoreError(StoreErrorCode::kInvalidInput,
                   "a store is named sqlite:PATH, a postgresql:// URL or a libpq conninfo (\"host=... dbname=...\")");
}

std::unique_ptr<ScreeningStore> openStore(std::string_view spec, const StoreOptions& options) {
  if (storeKindOf(spec) == StoreKind::kSqlite) {
    return std::make_unique<SqliteStore>(std::filesystem::path(spec.substr(kSqlitePrefix.size())), options);
  }
  return std::make_unique<PostgresStore>(std::string(spec), options);
}

std::filesystem::path defaultStateDir() {
  const char* state = std::getenv("XDG_STATE_HOME");
  if (state && *state == '/') return std::filesystem::path(state) / "unveil";
  const char* home = std::getenv("HOME");
  if (!home || !*home) {
    throw StoreError(StoreErrorCode::kInvalidInput, "neither XDG_STATE_HOME nor HOME is set: name the state folder");
  }
  return std::filesystem::path(home) / ".local" / "state" / "unveil";
}

std::string sqliteSpecForStateDir(const std::filesystem::path& stateDir) {
  return std::string(kSqlitePrefix) + (stateDir / kSqliteStoreFileName).string();
}

}  // namespace unveil::screening

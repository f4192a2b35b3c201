// Opening a screening store from its configuration text, and where the default store lives.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

#include "screening/screening_store.h"

namespace unveil::screening {

enum class StoreKind { kSqlite, kPostgres };

// "sqlite:PATH" is SQLite; "postgresql://..." or "postgres://..." URLs and libpq conninfo text
// ("host=... dbname=...", recognised by its '=') are PostgreSQL. Anything else is a kInvalidInput StoreError
// (which does not repeat the text: it may hold a password).
StoreKind storeKindOf(std::string_view spec);

// Opens SqliteStore or PostgresStore as the spec says; errors as their constructors.
std::unique_ptr<ScreeningStore> openStore(std::string_view spec, const StoreOptions& options = {});

// $XDG_STATE_HOME/unveil when set, else $HOME/.local/state/unveil.
std::filesystem::path defaultStateDir();
// "sqlite:DIR/screening.db".
std::string sqliteSpecForStateDir(const std::filesystem::path& stateDir);

}  // namespace unveil::screening

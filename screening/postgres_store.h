// The shared screening store: PostgreSQL through libpq, for several servers behind one load balancer.
#pragma once

#include <string>

#include "screening/sql_store.h"

namespace unveil::screening {

// Every server opens the same database. Claims lock the chosen bag with FOR NO KEY UPDATE SKIP LOCKED, so two
// servers never hand one bag to two screeners; each user's claims are serialised by an advisory lock, so no user
// holds two bags; every audit append locks the one head row, so the chain stays one strict sequence. Transactions
// that meet a deadlock, a serialisation failure or a broken connection before their commit are run again.
class PostgresStore final : public SqlScreeningStore {
 public:
  // conninfo: libpq's "host=... port=... dbname=... user=..." or a postgresql:// URL. The schema is created in an
  // empty database (options.createIfMissing) and migrated (options.migrate) under an advisory lock, so servers
  // starting together do it once. A database with other tables and no schema_version is refused (kNotAStore).
  explicit PostgresStore(const std::string& conninfo, const StoreOptions& options = {});
};

}  // namespace unveil::screening

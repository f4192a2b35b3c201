// `unveil audit verify` and `unveil audit export`: the screening store's audit chain checked, or written as JSON lines.
#include <unistd.h>

#include <cctype>
#include <charconv>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <string>

#include "app/cli_args.h"
#include "app/commands.h"
#include "app/store_args.h"
#include "screening/audit_chain.h"
#include "screening/store_factory.h"

namespace unveil {

namespace {

constexpr const char* kAuditHelp = R"(usage: unveil audit verify [--state-dir DIR | --store SPEC]
       unveil audit export [--state-dir DIR | --store SPEC] [--bag ID] [--user U] [--from T] [--to T] --out FILE|-

verify checks the whole audit chain of the screening store: every record's hash over its canonical form, every
link to the record before, and the stored head (so that records deleted from the end are found too). It prints the
number of records and the head's hash (keep that line somewhere else: it anchors the chain), or the first bad
record and why. export writes the records matching the filters, in order, one JSON object per line.
docs/screening-store.md documents the records and their hash.

  --state-dir DIR  the server's state folder, whose DIR/screening.db is the store (default: $XDG_STATE_HOME/unveil,
                   else ~/.local/state/unveil)
  --store SPEC     the store itself: sqlite:PATH, a postgresql:// URL or a libpq conninfo ("host=... dbname=...")
  --bag ID         export: only records of this bag
  --user U         export: only records of this user
  --from T         export: only records at or after T
  --to T           export: only records before T
                   T is UTC: 2026-12-14, 2026-12-14T09:30:00Z, 2026-12-14T09:30:00.250Z, or milliseconds since 1970
  --out FILE|-     export: the JSON-lines file (written whole, then renamed into place), or - for standard output

The store is opened as it is: never created, never migrated. Exit status: 0 when the chain verifies (or the export
is written), 1 when it does not or the store cannot be read, 2 on bad options.
)";

screening::TimeMs parseTime(const std::string& option, const std::string& text) {
  const auto ms = screening::parseUtcMs(text);
  if (!ms) {
    throw UsageError(option + ": '" + text +
                     "' is not a UTC time (2026-12-14, 2026-12-14T09:30:00Z, 2026-12-14T09:30:00.250Z or milliseconds)");
  }
  return *ms;
}

int runVerify(const CliArgs& args) {
  const auto store = openStoreFromArgs(args);
  const screening::AuditVerification v = store->verifyAudit();
  if (v.ok) {
    std::printf("audit chain verified: %lld records, head seq %lld, hash %s (%s)\n", static_cast<long long>(v.records),
                static_cast<long long>(v.headSeq), v.headHash.c_str(), store->describe().c_str());
    return 0;
  }
  std::printf("audit chain BROKEN at record %lld: %s\n", static_cast<long long>(v.badSeq.value_or(0)),
              v.reason.c_str());
  if (v.badSeq) {
    screening::AuditFilter at;
    at.afterSeq = *v.badSeq - 1;
    at.limit = 1;
    const auto records = store->listAudit(at);
    if (!records.empty() && records[0].seq == *v.badSeq) {
      std::printf("record as stored: %s\n", screening::auditRecordJsonLine(records[0]).c_str());
    }
  }
  std::printf("%lld records verified before it (%s)\n", static_cast<long long>(v.records), store->describe().c_str());
  return 1;
}

int runExport(const CliArgs& args) {
  screening::AuditFilter filter;
  if (const auto bag = args.get("--bag")) {
    std::int64_t id = 0;
    const auto [end, ec] = std::from_chars(bag->data(), bag->data() + bag->size(), id);
    if (bag->empty() || ec != std::errc() || end != bag->data() + bag->size() || id < 1) {
      throw UsageError("--bag: '" + *bag + "' is not a bag id");
    }
    filter.bagId = id;
  }
  if (const auto user = args.get("--user")) filter.user = *user;
  if (const auto from = args.get("--from")) filter.fromMs = parseTime("--from", *from);
  if (const auto to = args.get("--to")) filter.toMs = parseTime("--to", *to);
  const std::string out = args.require("--out");
  const auto store = openStoreFromArgs(args);
  std::int64_t count = 0;
  if (out == "-") {
    count = screening::exportAuditJsonLines(*store, filter, std::cout);
    std::cout.flush();
  } else {
    const std::filesystem::path target(out);
    const std::filesystem::path temp = target.string() + ".part-" + std::to_string(::getpid());
    try {
      std::ofstream file(temp, std::ios::binary | std::ios::trunc);
      if (!file) throw std::runtime_error("cannot write " + temp.string());
      count = screening::exportAuditJsonLines(*store, filter, file);
      file.close();
      if (!file) throw std::runtime_error("writing " + temp.string() + " failed");
      std::filesystem::rename(temp, target);
    } catch (...) {
      std::error_code ec;
      std::filesystem::remove(temp, ec);
      throw;
    }
  }
  std::fprintf(stderr, "audit export: %lld records to %s\n", static_cast<long long>(count),
               out == "-" ? "standard output" : out.c_str());
  return 0;
}

}  // namespace

int runAuditCommand(int argc, char** argv) {
  const std::string sub = argc > 2 ? argv[2] : "";
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kAuditHelp, stdout);
      return 0;
    }
  }
  try {
    if (sub == "verify") {
      return runVerify(CliArgs(argc, argv, 3, {{"--state-dir", 1}, {"--store", 1}}, {}));
    }
    if (sub == "export") {
      return runExport(CliArgs(
          argc, argv, 3,
          {{"--state-dir", 1}, {"--store", 1}, {"--bag", 1}, {"--user", 1}, {"--from", 1}, {"--to", 1}, {"--out", 1}},
          {}));
    }
    throw UsageError(sub.empty() ? "audit needs a subcommand: verify or export"
                                 : "unknown audit subcommand '" + sub + "' (verify or export)");
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kAuditHelp);
    return 2;
  } catch (const screening::StoreError& e) {
    // Refusals name the store themselves (a refused spec is not repeated: it may hold a password).
    if (e.code() == screening::StoreErrorCode::kInvalidInput) {
      std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kAuditHelp);
      return 2;
    }
    std::fprintf(stderr, "unveil audit: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil audit: %s\n", e.what());
    return 1;
  }
}

}  // namespace unveil

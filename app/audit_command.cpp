// `unveil audit verify|head|export`: the screening store's chain and tables checked, its head printed, its records
// written as JSON lines.
#include <unistd.h>

#include <cctype>
#include <charconv>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "app/cli_args.h"
#include "app/commands.h"
#include "app/store_args.h"
#include "screening/audit_chain.h"
#include "screening/store_factory.h"

namespace unveil {

namespace {

constexpr const char* kAuditHelp = R"(usage: unveil audit verify [--state-dir DIR | --store SPEC] [--kept-head SEQ:HASH]
       unveil audit head [--state-dir DIR | --store SPEC] [--json]
       unveil audit export [--state-dir DIR | --store SPEC] [--bag ID] [--user U] [--from T] [--to T] --out FILE|-

verify checks the whole audit chain of the screening store: every record's hash over its canonical form, every
link to the record before, and the stored head (so that records deleted from the end are found too); then every
row of bags, decisions and marks against the chain's records of its bag (a changed verdict, mark or final verdict,
a deleted or added row). It prints the number of records and the head's hash, or the first bad record or the
first row that differs (table, row, column, the value in the table and the value the chain holds).
head prints the head (seq, hash, time of the last record) without verifying: publish it (a ticket, a log the
database's owner cannot change), and a later verify --kept-head SEQ:HASH tells whether the chain still holds that
record with that hash, which a rewrite of the whole chain cannot keep. export writes the records matching the
filters, in order, one JSON object per line. docs/screening-store.md documents the records and their hash.

  --state-dir DIR  the server's state folder, whose DIR/screening.db is the store (default: $XDG_STATE_HOME/unveil,
                   else ~/.local/state/unveil)
  --store SPEC     the store itself: sqlite:PATH, a postgresql:// URL or a libpq conninfo ("host=... dbname=...")
  --kept-head S:H  verify: a head printed before (seq S, hash H: 64 hex digits) that the chain must still hold
  --json           head: one JSON object (seq, hash, timeMs, time) instead of the line
  --bag ID         export: only records of this bag
  --user U         export: only records of this user
  --from T         export: only records at or after T
  --to T           export: only records before T
                   T is UTC: 2026-12-14, 2026-12-14T09:30:00Z, 2026-12-14T09:30:00.250Z, or milliseconds since 1970
  --out FILE|-     export: the JSON-lines file (written whole, then renamed into place), or - for standard output

The store is opened as it is: never created, never migrated. Exit status: 0 when the chain and the tables verify
(or the head is printed, or the export is written), 1 when they do not or the store cannot be read, 2 on bad
options.
)";

screening::TimeMs parseTime(const std::string& option, const std::string& text) {
  const auto ms = screening::parseUtcMs(text);
  if (!ms) {
    throw UsageError(option + ": '" + text +
                     "' is not a UTC time (2026-12-14, 2026-12-14T09:30:00Z, 2026-12-14T09:30:00.250Z or milliseconds)");
  }
  return *ms;
}

// SEQ:HASH as `audit head` prints it.
std::pair<std::int64_t, std::string> parseKeptHead(const std::string& text) {
  const auto colon = text.find(':');
  std::int64_t seq = 0;
  const char* begin = text.data();
  const char* end = colon == std::string::npos ? nullptr : text.data() + colon;
  const std::string hash = colon == std::string::npos ? std::string() : text.substr(colon + 1);
  const bool hex = hash.size() == 64 && hash.find_first_not_of("0123456789abcdef") == std::string::npos;
  if (!end || std::from_chars(begin, end, seq).ptr != end || seq < 1 || !hex) {
    throw UsageError("--kept-head: '" + text + "' is not SEQ:HASH (a record number, a colon, 64 lowercase hex digits)");
  }
  return {seq, hash};
}

void printRecord(screening::ScreeningStore& store, std::int64_t seq) {
  screening::AuditFilter at;
  at.afterSeq = seq - 1;
  at.limit = 1;
  const auto records = store.listAudit(at);
  if (!records.empty() && records[0].seq == seq) {
    std::printf("record as stored: %s\n", screening::auditRecordJsonLine(records[0]).c_str());
  }
}

int runVerify(const CliArgs& args) {
  std::optional<std::pair<std::int64_t, std::string>> kept;
  if (const auto text = args.get("--kept-head")) kept = parseKeptHead(*text);
  const auto store = openStoreFromArgs(args);
  const screening::AuditVerification v = store->verifyAudit();
  if (v.ok) {
    std::printf("audit chain verified: %lld records, head seq %lld, hash %s (%s)\n", static_cast<long long>(v.records),
                static_cast<long long>(v.headSeq), v.headHash.c_str(), store->describe().c_str());
    std::printf("tables verified: %lld bags, %lld decisions, %lld marks as the chain says\n",
                static_cast<long long>(v.bags), static_cast<long long>(v.decisions), static_cast<long long>(v.marks));
    if (!kept) return 0;
    screening::AuditFilter at;
    at.afterSeq = kept->first - 1;
    at.limit = 1;
    const auto records = store->listAudit(at);
    if (kept->first > v.headSeq || records.empty() || records[0].seq != kept->first) {
      std::printf("kept head NOT FOUND: the chain ends at record %lld, before the kept head's record %lld: the "
                  "chain was cut back or rewritten\n",
                  static_cast<long long>(v.headSeq), static_cast<long long>(kept->first));
      return 1;
    }
    if (records[0].hash != kept->second) {
      std::printf("kept head DIFFERS: record %lld's hash is %s, the kept head's %s: the chain was rewritten\n",
                  static_cast<long long>(kept->first), records[0].hash.c_str(), kept->second.c_str());
      return 1;
    }
    std::printf("kept head found: record %lld has hash %s\n", static_cast<long long>(kept->first),
                kept->second.c_str());
    return 0;
  }
  if (v.difference) {
    const screening::RowDifference& d = *v.difference;
    std::printf("audit chain verified: %lld records, head seq %lld, hash %s (%s)\n", static_cast<long long>(v.records),
                static_cast<long long>(v.headSeq), v.headHash.c_str(), store->describe().c_str());
    std::printf("tables DIFFER from the chain at %s row %s, column %s\n", d.table.c_str(), d.row.c_str(),
                d.column.c_str());
    std::printf("  in the table: %s\n  in the chain: %s%s\n", d.tableValue.c_str(), d.chainValue.c_str(),
                d.seq ? (" (record " + std::to_string(*d.seq) + ")").c_str() : "");
    std::printf("%s\n", v.reason.c_str());
    if (d.seq) printRecord(*store, *d.seq);
    std::printf("%lld bags, %lld decisions, %lld marks compared before it\n", static_cast<long long>(v.bags),
                static_cast<long long>(v.decisions), static_cast<long long>(v.marks));
    return 1;
  }
  if (!v.badSeq) {
    std::printf("audit tables BROKEN: %s (%s)\n", v.reason.c_str(), store->describe().c_str());
    return 1;
  }
  std::printf("audit chain BROKEN at record %lld: %s\n", static_cast<long long>(v.badSeq.value_or(0)),
              v.reason.c_str());
  printRecord(*store, *v.badSeq);
  std::printf("%lld records verified before it (%s)\n", static_cast<long long>(v.records), store->describe().c_str());
  return 1;
}

int runHead(const CliArgs& args) {
  const auto store = openStoreFromArgs(args);
  const screening::AuditHead head = store->auditHead();
  if (args.has("--json")) {
    nlohmann::json j{{"seq", head.seq}, {"hash", head.hash}, {"timeMs", nullptr}, {"time", nullptr}};
    if (head.timeMs) {
      j["timeMs"] = *head.timeMs;
      j["time"] = screening::formatUtcMs(*head.timeMs);
    }
    std::printf("%s\n", j.dump().c_str());
    return 0;
  }
  std::printf("audit head %lld:%s (last record %s; %s)\n", static_cast<long long>(head.seq), head.hash.c_str(),
              head.timeMs ? screening::formatUtcMs(*head.timeMs).c_str() : "none", store->describe().c_str());
  return 0;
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
      return runVerify(CliArgs(argc, argv, 3, {{"--state-dir", 1}, {"--store", 1}, {"--kept-head", 1}}, {}));
    }
    if (sub == "head") return runHead(CliArgs(argc, argv, 3, {{"--state-dir", 1}, {"--store", 1}}, {"--json"}));
    if (sub == "export") {
      return runExport(CliArgs(
          argc, argv, 3,
          {{"--state-dir", 1}, {"--store", 1}, {"--bag", 1}, {"--user", 1}, {"--from", 1}, {"--to", 1}, {"--out", 1}},
          {}));
    }
    throw UsageError(sub.empty() ? "audit needs a subcommand: verify, head or export"
                                 : "unknown audit subcommand '" + sub + "' (verify, head or export)");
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

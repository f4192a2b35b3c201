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

bool readNumber(const std::string& text, std::size_t& pos, std::size_t digits, int& value) {
  if (pos + digits > text.size()) return false;
  value = 0;
  for (std::size_t i = 0; i < digits; ++i) {
    const char c = text[pos + i];
    if (!std::isdigit(static_cast<unsigned char>(c))) return false;
    value = value * 10 + (c - '0');
  }
  pos += digits;
  return true;
}

bool expect(const std::string& text, std::size_t& pos, char c) {
  if (pos >= text.size() || text[pos] != c) return false;
  ++pos;
  return true;
}

screening::TimeMs parseTime(const std::string& option, const std::string& text) {
  const UsageError bad(
      option + ": '" + text +
      "' is not a UTC time (2026-12-14, 2026-12-14T09:30:00Z, 2026-12-14T09:30:00.250Z or milliseconds)");
  if (!text.empty() && text.find_first_not_of("0123456789") == std::string::npos) {
    std::int64_t ms = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), ms);
    if (ec != std::errc() || end != text.data() + text.size() || ms > screening::kMaxTimeMs) throw bad;
    return ms;
  }
  std::size_t pos = 0;
  int year = 0, month = 0, day = 0, hour = 0, minute = 0, second = 0, milli = 0;
  if (!readNumber(text, pos, 4, year) || !expect(text, pos, '-') || !readNumber(text, pos, 2, month) ||
      !expect(text, pos, '-') || !readNumber(text, pos, 2, day)) {
    throw bad;
  }
  if (pos < text.size()) {
    if (!expect(text, pos, 'T') || !readNumber(text, pos, 2, hour) || !expect(text, pos, ':') ||
        !readNumber(text, pos, 2, minute) || !expect(text, pos, ':') || !readNumber(text, pos, 2, second)) {
      throw bad;
    }
    if (pos < text.size() && text[pos] == '.') {
      ++pos;
      if (!readNumber(text, pos, 3, milli)) throw bad;
    }
    if (!expect(text, pos, 'Z') || pos != text.size()) throw bad;
  }
  static constexpr int kDaysInMonth[] = {31, 29, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  const bool leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
  if (year < 1970 || month < 1 || month > 12 || day < 1 || day > kDaysInMonth[month - 1] ||
      (month == 2 && day == 29 && !leap) || hour > 23 || minute > 59 || second > 59) {
    throw bad;
  }
  std::tm tm{};
  tm.tm_year = year - 1900;
  tm.tm_mon = month - 1;
  tm.tm_mday = day;
  tm.tm_hour = hour;
  tm.tm_min = minute;
  tm.tm_sec = second;
  return static_cast<screening::TimeMs>(timegm(&tm)) * 1000 + milli;
}

std::unique_ptr<screening::ScreeningStore> openFromArgs(const CliArgs& args) {
  if (args.has("--state-dir") && args.has("--store")) throw UsageError("give --state-dir or --store, not both");
  std::string spec;
  if (const auto store = args.get("--store")) {
    spec = *store;
  } else {
    const std::filesystem::path dir =
        args.get("--state-dir") ? std::filesystem::path(*args.get("--state-dir")) : screening::defaultStateDir();
    spec = screening::sqliteSpecForStateDir(dir);
  }
  screening::StoreOptions options;
  options.createIfMissing = false;
  options.migrate = false;
  options.poolSize = 1;
  return screening::openStore(spec, options);
}

int runVerify(const CliArgs& args) {
  const auto store = openFromArgs(args);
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
  const auto store = openFromArgs(args);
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

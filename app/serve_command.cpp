// `unveil serve`: the HTTP + WebSocket server, until SIGINT or SIGTERM (SIGHUP reads the tokens file again).
#include <pthread.h>
#include <signal.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <thread>

#include <spdlog/spdlog.h>

#include "app/cli_args.h"
#include "app/commands.h"
#include "app/scenarios.h"
#include "protocol/screening_vocabulary.h"
#include "render/io/volume_loader.h"
#include "render/tip/material_calibration.h"
#include "screening/store_factory.h"
#include "session/lens_path_service.h"
#include "session/services.h"
#include "server/logging.h"
#include "server/server.h"
#include "session/bag_candidates.h"

namespace unveil {

namespace {

constexpr const char* kServeHelp = R"(usage: unveil serve [options]

Serves the REST API (/api/v1/...), WebSocket sessions (/api/v1/session) and the web client on one port.
See protocol/PROTOCOL.md.

  --bind ADDR          address or host name to listen on (default 127.0.0.1); a name (localhost) is resolved
                       at start to its first IPv4 address, else its first IPv6 one
  --port N             port (default 8080; 0 picks a free one, printed at start)
  --io-threads N       threads for network I/O (default 2); they never render
  --backend NAME       auto | cpu | cuda (default auto: CUDA when a device is present)
  --gpus LIST          CUDA devices: all, or indices such as 0,1 (default all); each volume is made resident
                       on every listed GPU it fits on, each session placed on the one with the fewest sessions
  --gpu N              the same as --gpus N
  --workers-per-gpu N  render workers per GPU, each with its own CUDA stream, sharing the GPU's volumes
                       (default 8; more keep the card busy while others do their CPU-side work)
  --cpu-threads N      threads of the CPU backend (default: all cores)
  --lens-path-workers N threads that choose the lens's automatic path beside the render workers, shared by all
                       sessions: a frame shows the path in use while the one for its eye is found (default: a
                       quarter of the cores, at least 1; 0: in the frame, on the render worker)
  --demo-size N        edge of the built-in demo bag "demo-bag" in voxels (default 256; 0: no demo)
  --data-dir DIR       load every volume file found here; REST may load more from it
  --scenario NAME      serve a scenario volume (baggage, streamlines, aircraft) under id NAME, built on the
                       first start and then loaded from the cache; repeatable (see unveil scenario --help)
  --scenario-cache DIR where scenario volumes are kept (default ~/.cache/unveil/scenarios)
  --scenario-grid N    voxels per axis of scenario volumes (default: each scenario's own size)
  --web-dir DIR        static files of the web client (default: the source tree's web/, else ./web)
  --log-format F       text | json (one JSON object per line)
  --log-level L        trace | debug | info | warn | error (default info)
  --max-sessions N     open WebSocket sessions (default 64)
  --max-upload-mb N    largest volume upload (default 512)
  --write-stall-ms N   close a client whose write does not complete in this time (default 10000)
  --send-buffer-kib N  kernel send buffer of each session's socket, KiB, 0 for the system's (default 0)
  --unsent-limit-kib N frames the kernel may hold unsent for a session, KiB, 0 for no bound (default 128): a
                       client that stops reading gets no more frames rendered once this much waits
  --idle-timeout-s N   close a session that sends nothing, not even pongs (default 60)
  --shutdown-grace-s N at SIGTERM or SIGINT, intake, prefetch and decodes stop at once, running requests (a
                       decision) finish and sessions close as going away; the server exits within N seconds
                       (default 10), with status 1 if work was still running then or at a second signal

Bounded work (PROTOCOL.md section 6 lists what a client gets beyond each):
  --max-sessions-per-client N  sessions one user (or address, unsigned) may hold open (default 16)
  --max-rest-per-client N      REST renders, picks and loads one user (or address) may have waiting or running
                               (default 4)
  --max-render-msamples N      work bound of one REST render, millions of samples (default 68719, 2^36)
  --max-frame-msamples N       work bound of one session frame, millions of samples (default 17179, 2^34)
  --rest-band-msamples N       REST renders are cut into bands of this work, each one worker turn after any
                               waiting session frame (default 67, 2^26)
  --render-deadline-s N        a REST render still running after this is stopped: 503 (default 120)
  --frame-deadline-s N         a session frame still running after this is stopped (default 30)
  --stuck-worker-s N           /api/v1/health answers 503 while a worker is in one turn longer (default 180)
  --max-volume-memory SIZE     host memory for all volumes and loads together, bytes with an optional K, M, G
                               or T suffix (default 60 % of the machine's memory); a load beyond: 507

Decoding (uploads, REST loads and the data directory; see render/io/README.md):
  --decode-in-process  decode volume files in the server itself (debugging); by default each file is decoded
                       by a child process (unveil decode) under the limits below, without network, reading its
                       input only; a crash, hang or limit hit there is an invalid_volume error
  --decode-timeout-s N wall-clock time a decode may take before its process is killed (default 180)
  --decode-cpu-s N     CPU time of a decode (RLIMIT_CPU, default 120)
  --decode-margin-mb N address space of a decode beyond the volume's memory (RLIMIT_AS, default 1024)

Screening (README "Screening", docs/screening-store.md):
  --state-dir DIR      the server's state: the store DIR/screening.db and uploaded scans in DIR/bags (default
                       $XDG_STATE_HOME/unveil, else ~/.local/state/unveil)
  --store SPEC         the store instead: sqlite:PATH, a postgresql:// URL or a libpq conninfo (several servers
                       on one PostgreSQL share the queue; give them one shared --state-dir for uploads)
  --inbox DIR          take every scan that appears in DIR once it stops growing (names starting with '.' are
                       left alone); a scan that does not load is kept as a rejected bag, never retried, and
                       so is one whose name is not printable UTF-8 of at most 200 bytes (under its escaped name)
  --lease-s N          how long a screener holds a bag without renewing it (default 120)
  --max-resident-bags N bags whose volume stays loaded at once (default 8); decided bags leave at once
  --prefetch-bags N    the first N queued level-1 bags are loaded before anyone asks, into free room only
                       (default 2; 0: off), with the CPU's tables of their default view, so that the next
                       bag opens without waiting for its scan
  --tip-rate R         threat image projection: the share of level-1 assignments that get a threat (default 0, off)
  --tip-seed N         seed of those draws, for a drill that can be repeated (default 0: from the clock)
  --material-scale PROFILE  the values of the threats' materials in scans that carry no calibration of their
                       own (an operator's NRRD, raw, NIfTI...): air=V,organic=V,water=V,aluminium=V,steel=V
                       in the scans' own units (docs/tip.md); without it such scans are screened without TIP.
                       Packed bags and DICOM/DICOS CT (Hounsfield units) keep their own calibration
  --report-wait-s N    a scanner's Threat Detection Report that comes without its scan waits this long for it,
                       then is given up with a report.unmatched record (default 600)
  --upload-max-files N an upload of several files (a zip, or multipart/form-data) holds at most N entries
                       (default 4096)
  --upload-max-expanded-mb N  ... and its files at most N MB once written (default 2048)
  --allow-copies       screen a scan again whose bytes are a bag's already (drills with the same bags); by
                       default such a copy is refused, naming the bag: kept as rejected from the inbox, 409 on
                       upload
  --allow-broken-audit a store whose audit chain or tables do not verify at start is opened read-only (nothing
                       screened or recorded, the first difference logged, /api/v1/health says so) instead of
                       refused

Assisted screening (docs/assist.md, PROTOCOL.md 5.2): every volume with a material calibration (its own, or
--material-scale's) has its threat-like objects found once as it loads, on a thread of its own, for lens.candidates:
  --candidate-budget-ms N  the search of one volume stops after N ms and keeps what it found (default 2000, 10 to
                       600000); a session waits for a search at most twice this plus 250 ms
  --candidate-weights W    the score's weights: "built-in" (the default, fitted on the bench's bags), "hand-chosen"
                       (docs/assist.md), or a file, JSON as `unveil assist fit` writes it (./built-in for a file
                       of that name)
  --candidate-alarm-score S candidates scoring at least S (0 to 1) are offered as machine alarms (default 0.5)
  --candidate-threads N   threads of one volume's search, labelling and measuring its regions (default 0: one per
                       core where each has enough voxels; 1 to 256: that many); the candidates are the same
  --machine-alarms     in screening, a bag's candidates at or above the alarm score are alarms of the bag, answered
                       like a scanner's before it is decided, and GET /api/v1/bags/{id}/tdr?type=machine exports
                       them (PROTOCOL.md 6.10; default off: the candidates are the tour's only)

Access (docs in the README's deployment section):
  --auth MODE          none | tokens | proxy. Bound to anything but loopback the server refuses to start
                       without tokens or proxy, unless told --auth none explicitly
  --tokens-file FILE   --auth tokens: API tokens with their Argon2id hashes (unveil token new writes entries);
                       REST takes Authorization: Bearer TOKEN, the browser POST /api/v1/login's cookie. The
                       file is read again when it changes (and at SIGHUP); POST and DELETE /api/v1/tokens
                       rewrite it. A token removed is refused at once, its logins and sessions ended
  --tokens-poll-s N    how often the tokens file is looked at for changes (default 2; 0: only at SIGHUP)
  --trusted-proxy LIST --auth proxy: addresses or networks (10.0.0.0/8,::1) whose user header is believed
  --user-header NAME   --auth proxy: the header with the user name (default X-Forwarded-User)
  --role-header NAME   --auth proxy: the header with the role (default X-Forwarded-Role; absent: screener)
  --login-hours N      how long a browser login lasts (default 12)
  --max-auth-failures N  failed sign-ins with one token id from one address before that token id is refused
                       there for the window (default 10)
  --auth-failure-window-s S  that window (default 60)
  --public-host LIST   host names the server answers to (IP addresses and localhost always); other Host
                       headers are refused, against DNS rebinding
  --allowed-origin LIST origins besides the server's own that may open sessions and change state
  --cors-origin LIST   origins granted CORS on the REST API (default: none, CORS off)
  --tls-cert FILE      serve HTTPS and WSS with this PEM certificate chain...
  --tls-key FILE       ...and this PEM private key
)";

std::vector<std::string> commaList(const std::string& text) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find(',', start), text.size());
    if (end > start) out.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  return out;
}

// "512M", "8G", "1073741824": bytes, with an optional binary suffix.
std::uint64_t parseByteSize(const std::string& name, const std::string& text) {
  std::size_t digits = 0;
  while (digits < text.size() && text[digits] >= '0' && text[digits] <= '9') ++digits;
  const std::string suffix = text.substr(digits);
  int shift = 0;
  if (suffix == "K" || suffix == "k") shift = 10;
  else if (suffix == "M" || suffix == "m") shift = 20;
  else if (suffix == "G" || suffix == "g") shift = 30;
  else if (suffix == "T" || suffix == "t") shift = 40;
  else if (!suffix.empty()) throw UsageError(name + " takes bytes with an optional K, M, G or T suffix");
  if (digits == 0 || digits > 15) throw UsageError(name + " takes bytes with an optional K, M, G or T suffix");
  const std::uint64_t value = std::stoull(text.substr(0, digits));
  if (value == 0 || value > (std::uint64_t{1} << (60 - shift))) throw UsageError(name + " is out of range");
  return value << shift;
}

void readWorkOptions(const CliArgs& args, server::ServerLimits& limits) {
  constexpr int kMillion = 1'000'000;
  auto msamples = [&](const char* name, std::uint64_t fallback) {
    const int m = args.getInt(name, static_cast<int>(fallback / kMillion), 1, 1'000'000'000);
    return static_cast<std::uint64_t>(m) * kMillion;
  };
  auto seconds = [&](const char* name, std::chrono::milliseconds fallback) {
    return std::chrono::milliseconds(
        std::int64_t{1000} * args.getInt(name, static_cast<int>(fallback.count() / 1000), 1, 86'400));
  };
  limits.maxSessionsPerClient = args.getInt("--max-sessions-per-client", limits.maxSessionsPerClient, 1, 100000);
  limits.maxRestQueuedPerClient = args.getInt("--max-rest-per-client", limits.maxRestQueuedPerClient, 1, 100000);
  limits.restRender.maxSamples = msamples("--max-render-msamples", limits.restRender.maxSamples);
  limits.sessionFrame.maxSamples = msamples("--max-frame-msamples", limits.sessionFrame.maxSamples);
  limits.restBandSamples = msamples("--rest-band-msamples", limits.restBandSamples);
  limits.restRender.deadline = seconds("--render-deadline-s", limits.restRender.deadline);
  limits.sessionFrame.deadline = seconds("--frame-deadline-s", limits.sessionFrame.deadline);
  limits.stuckWorkerAfter = seconds("--stuck-worker-s", limits.stuckWorkerAfter);
  if (const auto size = args.get("--max-volume-memory")) {
    limits.maxVolumeMemoryBytes = parseByteSize("--max-volume-memory", *size);
  }
}

void readAccessOptions(const CliArgs& args, server::ServerConfig& config) {
  server::AccessConfig& access = config.access;
  if (const auto mode = args.get("--auth")) {
    access.modeExplicit = true;
    if (*mode == "none") {
      access.mode = server::AuthMode::kNone;
    } else if (*mode == "tokens") {
      access.mode = server::AuthMode::kTokens;
    } else if (*mode == "proxy") {
      access.mode = server::AuthMode::kProxy;
    } else {
      throw UsageError("--auth must be none, tokens or proxy");
    }
  }
  if (const auto file = args.get("--tokens-file")) {
    if (access.mode != server::AuthMode::kTokens) throw UsageError("--tokens-file goes with --auth tokens");
    access.tokensFile = *file;
  }
  if (access.mode == server::AuthMode::kTokens && access.tokensFile.empty()) {
    throw UsageError("--auth tokens needs --tokens-file");
  }
  if (args.get("--tokens-poll-s") && access.mode != server::AuthMode::kTokens) {
    throw UsageError("--tokens-poll-s goes with --auth tokens");
  }
  access.tokensPoll = std::chrono::seconds(
      args.getInt("--tokens-poll-s", static_cast<int>(server::AccessConfig::kDefaultTokensPoll.count()), 0,
                  static_cast<int>(server::AccessConfig::kMaxTokensPoll.count())));
  for (const char* option : {"--trusted-proxy", "--user-header", "--role-header"}) {
    if (args.get(option) && access.mode != server::AuthMode::kProxy) {
      throw UsageError(std::string(option) + " goes with --auth proxy");
    }
  }
  try {
    for (const auto& entry : commaList(args.get("--trusted-proxy").value_or(""))) {
      access.trustedProxies.push_back(server::parseNetwork(entry));
    }
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("--trusted-proxy: ") + e.what());
  }
  if (access.mode == server::AuthMode::kProxy && access.trustedProxies.empty()) {
    throw UsageError("--auth proxy needs --trusted-proxy");
  }
  access.userHeader = args.get("--user-header").value_or(access.userHeader);
  access.roleHeader = args.get("--role-header").value_or(access.roleHeader);
  access.loginLifetime = std::chrono::hours(args.getInt("--login-hours", 12, 1, 24 * 30));
  access.maxAuthFailures =
      args.getInt("--max-auth-failures", session::FailureLimiter::kDefaultMaxFailures, 1, 1'000'000);
  access.authFailureWindow = std::chrono::seconds(args.getInt(
      "--auth-failure-window-s", static_cast<int>(session::FailureLimiter::kDefaultWindow.count()), 1, 86'400));
  access.publicHosts = commaList(args.get("--public-host").value_or(""));
  access.allowedOrigins = commaList(args.get("--allowed-origin").value_or(""));
  access.corsOrigins = commaList(args.get("--cors-origin").value_or(""));
  config.tlsCertificate = args.get("--tls-cert").value_or("");
  config.tlsKey = args.get("--tls-key").value_or("");
  if (config.tlsCertificate.empty() != config.tlsKey.empty()) throw UsageError("give --tls-cert and --tls-key together");
}

void readScreeningOptions(const CliArgs& args, server::ServerConfig& config) {
  session::ScreeningSettings& screening = config.screening;
  std::filesystem::path stateDir;
  try {
    stateDir = args.get("--state-dir") ? std::filesystem::path(*args.get("--state-dir")) : screening::defaultStateDir();
  } catch (const screening::StoreError& e) {
    throw UsageError(std::string("--state-dir: ") + e.what());
  }
  screening.storeSpec = args.get("--store").value_or(screening::sqliteSpecForStateDir(stateDir));
  screening.uploadDir = stateDir / "bags";
  if (const auto inbox = args.get("--inbox")) {
    std::error_code error;
    if (!std::filesystem::is_directory(*inbox, error)) throw UsageError("--inbox " + *inbox + " is not a folder");
    screening.inboxDir = *inbox;
  }
  screening.leaseMs = std::int64_t{1000} * args.getInt("--lease-s",
                                                       static_cast<int>(session::ScreeningSettings::kDefaultLeaseMs / 1000),
                                                       static_cast<int>(protocol::kMinLeaseS),
                                                       static_cast<int>(protocol::kMaxLeaseS));
  screening.maxResidentBags = args.getInt("--max-resident-bags", session::ScreeningSettings::kDefaultMaxResidentBags, 1,
                                          session::ScreeningSettings::kMaxResidentBags);
  screening.prefetchBags = args.getInt("--prefetch-bags", session::ScreeningSettings::kDefaultPrefetchBags, 0,
                                       session::ScreeningSettings::kMaxResidentBags);
  if (const auto rate = args.get("--tip-rate")) {
    screening.tipRate = args.toDouble("--tip-rate", *rate);
    if (!(screening.tipRate >= 0 && screening.tipRate <= 1)) throw UsageError("--tip-rate must lie in [0, 1]");
  }
  screening.tipSeed = static_cast<std::uint32_t>(args.getInt("--tip-seed", 0, 0, 2147483647));
  if (const auto profile = args.get("--material-scale")) {
    try {
      parseMaterialScale(*profile);
    } catch (const TipError& e) {
      throw UsageError(e.what());
    }
    screening.tipMaterialScale = *profile;
  }
  screening.reportWaitMs =
      std::int64_t{1000} * args.getInt("--report-wait-s",
                                       static_cast<int>(session::ScreeningSettings::kDefaultReportWaitMs / 1000), 1, 86'400);
  screening.uploadArchive.maxFiles = static_cast<std::size_t>(
      args.getInt("--upload-max-files", static_cast<int>(UploadArchiveLimits::kDefaultMaxFiles), 1, 65'535));
  screening.uploadArchive.maxExpandedBytes =
      static_cast<std::uint64_t>(args.getInt("--upload-max-expanded-mb",
                                             static_cast<int>(UploadArchiveLimits::kDefaultMaxExpandedBytes >> 20), 1,
                                             1 << 20))
      << 20;
  screening.allowBrokenAudit = args.has("--allow-broken-audit");
  screening.allowCopies = args.has("--allow-copies");
}

void readCandidateOptions(const CliArgs& args, server::ServerConfig& config) {
  session::CandidateCacheSettings& candidates = config.candidates;
  candidates.machineAlarms = args.has("--machine-alarms");
  candidates.search.threads = args.getInt("--candidate-threads", 0, 0, CandidateSettings::kMaxThreads);
  candidates.search.budgetMs =
      args.getInt("--candidate-budget-ms", static_cast<int>(CandidateSettings::kDefaultBudgetMs),
                  static_cast<int>(session::CandidateCacheSettings::kMinBudgetMs),
                  static_cast<int>(session::CandidateCacheSettings::kMaxBudgetMs));
  if (const auto score = args.get("--candidate-alarm-score")) {
    candidates.search.alarmScore = static_cast<float>(args.toDouble("--candidate-alarm-score", *score));
    if (!(candidates.search.alarmScore >= 0.f && candidates.search.alarmScore <= 1.f)) {
      throw UsageError("--candidate-alarm-score must lie in [0, 1]");
    }
  }
  if (const auto file = args.get("--candidate-weights")) {
    try {
      candidates.search.weights = session::candidateWeightsSetting(*file);
    } catch (const std::runtime_error& e) {
      throw UsageError(e.what());
    }
    candidates.weightsSource = *file;
  }
}

// Bounds the shutdown from the stop signal on: when the server has not stopped within the grace, or at a second
// SIGTERM or SIGINT, the process ends there (status 1), so that an orchestrator never has to kill it. What was
// committed is in the store; what was running is lost as it would be by a kill.
class ShutdownWatchdog {
 public:
  static constexpr int kExitUnfinished = 1;
  ShutdownWatchdog(std::chrono::seconds grace, const sigset_t& signals)
      : grace_(grace), signals_(signals), thread_([this] { watch(); }) {}
  ~ShutdownWatchdog() {
    done_ = true;
    thread_.join();
  }
  ShutdownWatchdog(const ShutdownWatchdog&) = delete;
  ShutdownWatchdog& operator=(const ShutdownWatchdog&) = delete;

 private:
  void watch() {
    const auto deadline = std::chrono::steady_clock::now() + grace_;
    while (!done_) {
      if (std::chrono::steady_clock::now() >= deadline) {
        spdlog::error("shutdown did not finish within --shutdown-grace-s {} s; exiting with work unfinished",
                      grace_.count());
        std::_Exit(kExitUnfinished);
      }
      // The stop signals stay blocked in every thread: a second one is taken here.
      timespec step{0, 50'000'000};
      const int again = sigtimedwait(&signals_, nullptr, &step);
      if (again == SIGINT || again == SIGTERM) {
        spdlog::error("{} again during the shutdown; exiting now", again == SIGINT ? "SIGINT" : "SIGTERM");
        std::_Exit(kExitUnfinished);
      }
    }
  }

  const std::chrono::seconds grace_;
  const sigset_t signals_;
  std::atomic<bool> done_{false};
  std::thread thread_;
};

std::filesystem::path defaultWebDir() {
  std::error_code error;
  const std::filesystem::path source = std::filesystem::path(UNVEIL_SOURCE_DIR) / "web";
  if (std::filesystem::is_directory(source, error)) return source;
  return "web";
}

}  // namespace

int runServeCommand(int argc, char** argv) {
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kServeHelp, stdout);
      return 0;
    }
  }
  server::ServerConfig config;
  std::vector<ScenarioVolume> scenarios;
  try {
    const CliArgs args(argc, argv, 2,
                       {{"--bind", 1}, {"--port", 1}, {"--io-threads", 1}, {"--backend", 1}, {"--gpu", 1}, {"--gpus", 1},
                        {"--workers-per-gpu", 1}, {"--lens-path-workers", 1},
                        {"--cpu-threads", 1}, {"--demo-size", 1}, {"--data-dir", 1}, {"--web-dir", 1},
                        {"--log-format", 1}, {"--log-level", 1}, {"--max-sessions", 1}, {"--max-upload-mb", 1},
                        {"--write-stall-ms", 1}, {"--send-buffer-kib", 1}, {"--unsent-limit-kib", 1},
                        {"--idle-timeout-s", 1}, {"--scenario", 1},
                        {"--scenario-cache", 1}, {"--scenario-grid", 1}, {"--auth", 1}, {"--tokens-file", 1}, {"--tokens-poll-s", 1},
                        {"--trusted-proxy", 1}, {"--user-header", 1}, {"--role-header", 1}, {"--login-hours", 1},
                        {"--max-auth-failures", 1}, {"--auth-failure-window-s", 1},
                        {"--public-host", 1}, {"--allowed-origin", 1}, {"--cors-origin", 1}, {"--tls-cert", 1},
                        {"--tls-key", 1}, {"--max-sessions-per-client", 1}, {"--max-rest-per-client", 1},
                        {"--max-render-msamples", 1}, {"--max-frame-msamples", 1}, {"--rest-band-msamples", 1},
                        {"--render-deadline-s", 1}, {"--frame-deadline-s", 1}, {"--stuck-worker-s", 1},
                        {"--max-volume-memory", 1}, {"--decode-timeout-s", 1}, {"--decode-cpu-s", 1},
                        {"--decode-margin-mb", 1}, {"--state-dir", 1}, {"--store", 1}, {"--inbox", 1},
                        {"--lease-s", 1}, {"--max-resident-bags", 1}, {"--prefetch-bags", 1}, {"--tip-rate", 1}, {"--tip-seed", 1}, {"--material-scale", 1},
                        {"--report-wait-s", 1}, {"--upload-max-files", 1}, {"--upload-max-expanded-mb", 1},
                        {"--shutdown-grace-s", 1}, {"--candidate-budget-ms", 1}, {"--candidate-weights", 1},
                        {"--candidate-alarm-score", 1}, {"--candidate-threads", 1}},
                       {"--decode-in-process", "--allow-broken-audit", "--allow-copies", "--machine-alarms"});
    config.bindAddress = args.get("--bind").value_or(config.bindAddress);
    config.port = static_cast<std::uint16_t>(args.getInt("--port", server::ServerConfig::kDefaultPort, 0, 65535));
    config.ioThreads = args.getInt("--io-threads", config.ioThreads, 1, 256);
    config.shutdownGrace = std::chrono::seconds(args.getInt(
        "--shutdown-grace-s", static_cast<int>(server::ServerConfig::kDefaultShutdownGrace.count()), 1, 3600));
    session::BackendSelection& backends = config.backends;
    backends.backend = args.get("--backend").value_or("auto");
    if (backends.backend != "auto" && backends.backend != "cpu" && backends.backend != "cuda") {
      throw UsageError("--backend must be auto, cpu or cuda");
    }
    if (args.get("--gpu") && args.get("--gpus")) throw UsageError("give --gpus or --gpu, not both");
    if (args.get("--gpu")) backends.gpus = std::to_string(args.getInt("--gpu", 0, 0, 255));
    if (args.get("--gpus")) backends.gpus = *args.get("--gpus");
    backends.workersPerGpu = args.getInt("--workers-per-gpu", session::BackendSelection::kDefaultWorkersPerGpu, 1,
                                         session::BackendSelection::kMaxWorkersPerGpu);
    backends.cpuThreads = args.getInt("--cpu-threads", 0, 0, 1024);
    if (args.get("--lens-path-workers")) {
      config.timing.lensPathWorkers =
          args.getInt("--lens-path-workers", 0, 0, session::LensPathServiceLimits::kMaxWorkers);
    }
    const int demoSize = args.getInt("--demo-size", server::ServerConfig::kDefaultDemoSize, 0, 1024);
    if (demoSize != 0 && demoSize < 16) throw UsageError("--demo-size must be 0 or in [16, 1024]");
    config.demoSize = demoSize;
    if (const auto dir = args.get("--data-dir")) config.dataDir = *dir;
    config.webDir = args.get("--web-dir").has_value() ? std::filesystem::path(*args.get("--web-dir")) : defaultWebDir();
    const std::string logFormat = args.get("--log-format").value_or("text");
    if (logFormat != "text" && logFormat != "json") throw UsageError("--log-format must be text or json");
    const std::string logLevel = args.get("--log-level").value_or("info");
    server::setupLogging(logFormat == "json" ? server::LogFormat::kJson : server::LogFormat::kText, logLevel);
    config.limits.maxSessions = args.getInt("--max-sessions", config.limits.maxSessions, 1, 100000);
    config.limits.maxUploadBytes =
        static_cast<std::uint64_t>(args.getInt("--max-upload-mb", 512, 1, 1 << 20)) << 20;
    config.limits.writeStallTimeout = std::chrono::milliseconds(
        args.getInt("--write-stall-ms", static_cast<int>(config.limits.writeStallTimeout.count()), 10, 3'600'000));
    config.limits.idleTimeout =
        std::chrono::seconds(args.getInt("--idle-timeout-s", 60, 1, 86'400));
    config.limits.socketSendBufferBytes =
        args.getInt("--send-buffer-kib", config.limits.socketSendBufferBytes / 1024, 0, 64 * 1024) * 1024;
    config.limits.socketUnsentLimitBytes =
        args.getInt("--unsent-limit-kib", config.limits.socketUnsentLimitBytes / 1024, 0, 64 * 1024) * 1024;
    readWorkOptions(args, config.limits);
    readAccessOptions(args, config);
    DecodeSettings& decode = config.limits.decode;
    decode.inProcess = args.has("--decode-in-process");
    decode.deadline = std::chrono::seconds(args.getInt(
        "--decode-timeout-s",
        static_cast<int>(std::chrono::duration_cast<std::chrono::seconds>(DecodeSettings::kDefaultDeadline).count()), 1,
        86'400));
    decode.cpuSeconds = args.getInt("--decode-cpu-s", DecodeSettings::kDefaultCpuSeconds, 1, 86'400);
    decode.addressSpaceMarginBytes =
        static_cast<std::uint64_t>(args.getInt("--decode-margin-mb",
                                               static_cast<int>(DecodeSettings::kDefaultAddressSpaceMarginBytes >> 20),
                                               64, 1 << 20))
        << 20;
    readScreeningOptions(args, config);
    readCandidateOptions(args, config);
    // Built (or found in the cache) before the port is bound, so a bad name fails without serving anything.
    ScenarioOptions scenarioOptions;
    scenarioOptions.cacheDir = args.get("--scenario-cache").value_or(defaultScenarioCacheDir().string());
    scenarioOptions.dataDir = defaultScenarioDataDir();
    scenarioOptions.gridEdge = args.getInt("--scenario-grid", 0, kMinScenarioGridEdge, kMaxScenarioGridEdge);
    scenarioOptions.log = [](const std::string& line) { spdlog::info("scenario: {}", line); };
    for (const std::string& name : args.all("--scenario")) scenarios.push_back(prepareScenario(name, scenarioOptions));
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kServeHelp);
    return 2;
  } catch (const ScenarioError& e) {
    std::fprintf(stderr, "unveil: --scenario: %s\n", e.what());
    return 2;
  }

  // Signals are taken by this thread alone (sigwait below): every thread the server starts inherits the mask.
  sigset_t stopSignals;
  sigemptyset(&stopSignals);
  sigaddset(&stopSignals, SIGINT);
  sigaddset(&stopSignals, SIGTERM);
  sigset_t waited = stopSignals;
  sigaddset(&waited, SIGHUP);  // the tokens file read again
  pthread_sigmask(SIG_BLOCK, &waited, nullptr);
  signal(SIGPIPE, SIG_IGN);

  try {
    server::Server server(config);
    server.start();
    for (const ScenarioVolume& scenario : scenarios) {
      Volume volume = loadVolume(scenario.volumePath);
      volume.name = scenario.name;
      server.services().registerVolume(scenario.name, std::move(volume), false);
      spdlog::info("scenario {}: {} ({})", scenario.name, scenario.volumePath.string(), scenario.note);
    }
    std::printf("unveil: serving %s\n", server.url().c_str());
    std::fflush(stdout);
    int signalNumber = 0;
    while (sigwait(&waited, &signalNumber) == 0 && signalNumber == SIGHUP) {
      spdlog::info("received SIGHUP");
      server.reloadTokens();
    }
    spdlog::info("received {}; stopping within {} s", signalNumber == SIGINT ? "SIGINT" : "SIGTERM",
                 config.shutdownGrace.count());
    const ShutdownWatchdog watchdog(config.shutdownGrace, stopSignals);
    server.stop();
  } catch (const screening::StoreError& e) {
    // Never recreated or repaired here: the operator decides what happens to a store that does not open.
    spdlog::error("screening store: {}", e.what());
    std::fprintf(stderr, "unveil: cannot open the screening store (%s): %s\n",
                 std::string(screening::toString(e.code())).c_str(), e.what());
    return 1;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    std::fprintf(stderr, "unveil: %s\n", e.what());
    return 1;
  }
  return 0;
}

}  // namespace unveil

// The inbox's listings and the uploads: each scan decoded once to know that it loads, then added to the store as
// a queued bag, or as a rejected one with the loader's reason; scanners' reports matched to their scans' bags.
#include "session/screening_intake.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <random>
#include <vector>

#include <spdlog/spdlog.h>

#include "protocol/errors.h"
#include "protocol/json_guard.h"
#include "protocol/screening_messages.h"
#include "protocol/text_escape.h"
#include "render/io/decode_process.h"
#include "render/io/volume_loader.h"
#include "screening/validation.h"
#include "session/api_services.h"
#include "session/scan_content.h"
#include "session/screening_conversion.h"
#include "session/screening_terms.h"
#include "session/services.h"

namespace unveil::session {

namespace fs = std::filesystem;
namespace ec = protocol::error_code;
using nlohmann::json;
using screening::StoreError;
using screening::StoreErrorCode;

namespace {

// Why an inbox name cannot be a bag's file, or nullopt when it can.
std::optional<std::string> inboxNameProblem(const std::string& name) {
  if (auto reason = protocol::unprintableReason(name)) return reason;
  if (name.size() > ScreeningSettings::kMaxInboxNameBytes) {
    return "is " + std::to_string(name.size()) + " bytes long, more than " +
           std::to_string(ScreeningSettings::kMaxInboxNameBytes);
  }
  return std::nullopt;
}

// The path a bag with an unusable name is kept under: the inbox and the escaped name. Escaping is one-to-one, so
// two such files never share a bag; a file whose real name is another's escaped name is taken for that bag.
std::string storedPathOfUnusableName(const fs::path& root, const std::string& name) {
  std::string escaped = protocol::escapeBytes(name);
  if (escaped.size() > ScreeningSettings::kMaxEscapedInboxNameBytes) {
    std::size_t cut = ScreeningSettings::kMaxEscapedInboxNameBytes;
    while (cut > 0 && (static_cast<unsigned char>(escaped[cut]) & 0xC0) == 0x80) --cut;
    escaped.resize(cut);
  }
  return (root / escaped).string();
}

// The scan's content hash; nullopt, said in the log, when its files cannot be read (the scan is then taken without
// one, and its loader says whether it loads).
std::optional<std::string> contentOf(const std::vector<fs::path>& files, std::string_view what) {
  try {
    return scanContentSha256(files);
  } catch (const std::exception& e) {
    spdlog::warn("{}: no content hash: {}", protocol::quoteBytes(what), e.what());
    return std::nullopt;
  }
}

// Reports alone in the inbox are left for a later listing: too many wait for their scans already.
struct ReportsNotTakenYet {};

const screening::Actor& inboxActor() {
  static const screening::Actor actor{"inbox", screening::Role::kSystem};
  return actor;
}

// A loader's message names the server's file, which means nothing to the client.
std::string withoutPath(std::string message, const fs::path& path, std::string_view replacement) {
  for (std::size_t at; (at = message.find(path.string())) != std::string::npos;) {
    message.replace(at, path.string().size(), replacement);
  }
  return message;
}

// The single-file formats POST /api/v1/bags takes beside uploadFormats(): a DICOS or DICOM file (kept as a folder
// of one file), and a zip of them.
struct FolderFormat {
  std::string_view name;
  std::string_view fileName;  // the file's name in its folder; empty: an archive
};
constexpr FolderFormat kFolderFormats[] = {{"dicos", "scan.dcs"}, {"dicom", "scan.dcm"}, {"zip", ""}};

std::string randomHex(std::size_t bytes) {
  static thread_local std::mt19937_64 random{std::random_device{}()};
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  for (std::size_t i = 0; i < bytes; ++i) {
    const auto b = static_cast<unsigned>(random() & 0xFF);
    out += kHex[b >> 4];
    out += kHex[b & 15];
  }
  return out;
}

}  // namespace

ScreeningIntake::ScreeningIntake(const ScreeningSettings& settings, screening::ScreeningStore& store, Services& services,
                                 ScannerReports& reports, std::function<void()> uploadQueued)
    : settings_(settings), store_(store), services_(services), reports_(reports), uploadQueued_(std::move(uploadQueued)) {
  std::error_code error;
  if (!settings_.uploadDir.empty()) {
    fs::create_directories(settings_.uploadDir, error);
    if (error) {
      throw StoreError(StoreErrorCode::kUnavailable,
                       "cannot create the upload folder " + settings_.uploadDir.string() + ": " + error.message());
    }
  }
  if (!settings_.inboxDir.empty()) {
    inboxRoot_ = fs::canonical(settings_.inboxDir, error);
    if (error || !fs::is_directory(inboxRoot_, error)) {
      throw StoreError(StoreErrorCode::kInvalidInput, "the inbox " + settings_.inboxDir.string() + " is not a folder");
    }
    if (inboxRoot_.native().size() > ScreeningSettings::kMaxInboxRootBytes) {
      throw StoreError(StoreErrorCode::kInvalidInput,
                       "the inbox's path is " + std::to_string(inboxRoot_.native().size()) + " bytes long; at most " +
                           std::to_string(ScreeningSettings::kMaxInboxRootBytes) + " leave room for its files' names");
    }
  }
}

std::optional<ScreeningIntake::InboxFile> ScreeningIntake::seriesFolderState(const fs::path& folder) const {
  std::error_code error;
  fs::directory_iterator it(folder, fs::directory_options::skip_permission_denied, error);
  if (error) return std::nullopt;
  InboxFile state{0, fs::file_time_type::min(), 1};
  std::size_t files = 0;
  bool slices = false;
  for (const fs::directory_iterator end; it != end; it.increment(error)) {
    if (error || ++files > ScreeningSettings::kMaxInboxEntriesPerScan) return std::nullopt;
    const fs::path& p = it->path();
    if (p.filename().string().starts_with(".")) return std::nullopt;  // a slice still being written
    if (!it->is_regular_file(error) || it->is_symlink(error)) continue;
    if (!slices) {
      // Probed until one slice is found: the probe opens the file, and the inbox is listed every poll.
      const VolumeFormat* format = findVolumeFormat(p);
      slices = format != nullptr && (format->name == "dicom" || format->name == "dicos");
    }
    // Count and sizes together: a slice added or grown changes the state.
    state.size += it->file_size(error) + 1;
    state.time = std::max(state.time, it->last_write_time(error));
    if (error) return std::nullopt;
  }
  if (!slices) return std::nullopt;
  return state;
}

int ScreeningIntake::scanInbox() {
  if (inboxRoot_.empty()) return 0;
  std::lock_guard lock(inboxMutex_);
  std::error_code error;
  fs::directory_iterator it(inboxRoot_, fs::directory_options::skip_permission_denied, error);
  if (error) {
    spdlog::warn("inbox {}: {}", inboxRoot_.string(), error.message());
    return 0;
  }
  ++inboxListings_;
  std::map<std::string, InboxFile> seen;
  std::vector<fs::path> ready;
  std::size_t entries = 0;
  for (const fs::directory_iterator end; it != end; it.increment(error)) {
    if (error) break;
    if (++entries > ScreeningSettings::kMaxInboxEntriesPerScan) {
      spdlog::warn("inbox {}: more than {} entries; the rest waits for a later listing", inboxRoot_.string(),
                   ScreeningSettings::kMaxInboxEntriesPerScan);
      break;
    }
    const fs::path& p = it->path();
    // Names starting with a dot are files being written under a temporary name (rename them into place).
    if (p.filename().string().starts_with(".")) continue;
    std::optional<InboxFile> state;
    if (it->is_directory(error) && !it->is_symlink(error)) {
      // A folder of DICOM or DICOS slices is one scan.
      state = seriesFolderState(p);
    } else if (it->is_regular_file(error) && findVolumeFormat(p) != nullptr && !isSidecarOfRaw(p) &&
               !(it->is_symlink(error) && !isWithinConfinement(p, inboxRoot_))) {
      state = InboxFile{it->file_size(error), it->last_write_time(error), 1};
      if (error) state.reset();
    }
    if (!state) continue;
    const std::string key = p.string();
    if (inboxTaken_.count(key) != 0) {
      seen[key] = InboxFile{};
      continue;
    }
    InboxFile now = *state;
    if (const auto previous = inboxSeen_.find(key);
        previous != inboxSeen_.end() && previous->second.size == now.size && previous->second.time == now.time) {
      now.stableScans = previous->second.stableScans + 1;
    }
    if (now.stableScans >= settings_.inboxStableScans) ready.push_back(p);
    seen[key] = now;
  }
  // Files that left the inbox are forgotten; one put back under the same name is a bag already in the store.
  for (auto taken = inboxTaken_.begin(); taken != inboxTaken_.end();) {
    taken = seen.count(taken->first) == 0 ? inboxTaken_.erase(taken) : std::next(taken);
  }
  int added = 0;
  for (const fs::path& p : ready) {
    // A name is bytes: only printable UTF-8 of a bounded length is a bag's path and goes into a log line as it is.
    const std::string key = p.string();
    const std::string name = p.filename().native();
    const std::optional<std::string> problem = inboxNameProblem(name);
    const std::string stored = problem ? storedPathOfUnusableName(inboxRoot_, name) : key;
    try {
      if (!store_.findBagByPath(stored)) {
        if (problem) {
          rejectName(p, stored, *problem);
          ++added;
        } else if (intake(p)) {
          ++added;
        }
      }
      inboxTaken_[key] = true;
      seen.erase(key);
    } catch (const StoreError& e) {
      if (e.code() == StoreErrorCode::kInvalidInput) {
        // The store refuses this file's record for good: said once, not tried again while the file stays.
        spdlog::warn("inbox: {} not taken: {}", protocol::quoteBytes(name), e.what());
        inboxTaken_[key] = true;
        seen.erase(key);
      } else {
        // Not taken: the next listing tries again (the store may be back by then).
        spdlog::warn("inbox: {}: {}", protocol::quoteBytes(name), e.what());
      }
    } catch (const DecodeCancelled&) {
      return added;  // the server stops: the file is taken by the next start
    } catch (const VolumeMemoryError& e) {
      // Not taken either: the memory of the volumes being screened is freed as bags are decided.
      spdlog::warn("inbox: {} not taken yet, {}", protocol::quoteBytes(name), e.what());
    } catch (const ApiError& e) {
      // Its bag was added and then rejected (its reports could not be recorded): taken, said once.
      spdlog::warn("inbox: {}: {}", protocol::quoteBytes(name), e.what());
      inboxTaken_[key] = true;
      seen.erase(key);
    } catch (const ReportsNotTakenYet&) {
      spdlog::warn("inbox: {} not taken yet: {} reports wait for their scans already", protocol::quoteBytes(name),
                   ScreeningSettings::kMaxWaitingReports);
    }
  }
  for (auto& [key, file] : seen) {
    if (inboxTaken_.count(key) == 0) inboxSeen_[key] = file;
  }
  for (auto s = inboxSeen_.begin(); s != inboxSeen_.end();) {
    s = seen.count(s->first) == 0 ? inboxSeen_.erase(s) : std::next(s);
  }
  return added;
}

void ScreeningIntake::attachReports(const screening::Bag& bag, const DicosScanGeometry& scan,
                                    const std::vector<fs::path>& reports, const fs::path& confineTo,
                                    const screening::Actor& actor) {
  try {
    reports_.scanAdded(bag, scan, reports, confineTo, actor);
  } catch (const StoreError& e) {
    // The bag is queued, its scanner's reports are not recorded: screened without its alarms it would mislead, so
    // it is rejected, saying why (the scan sent again is taken afresh).
    const std::string reason = rejectReason(std::string("its scanner's report could not be recorded: ") + e.what());
    try {
      store_.rejectBag(bag.id, reason, systemActor(), screeningNowMs());
    } catch (const StoreError& again) {
      spdlog::error("bag {}: {}; rejecting it failed too: {}", bag.id, reason, again.what());
    }
    throw ApiError(503, ec::kBusy, "bag " + std::to_string(bag.id) + " was rejected: " + reason);
  }
}

bool ScreeningIntake::intakeReports(const std::vector<fs::path>& reports) {
  for (const fs::path& report : reports) {
    try {
      const ScannerReports::Receipt receipt = reports_.reportArrived(report, inboxRoot_, inboxActor(), std::nullopt);
      if (receipt.arrival == ScannerReports::Arrival::kFull) return false;
    } catch (const VolumeError& e) {
      reports_.giveUp(report, ReportIdentity{}, inboxActor(), withoutPath(e.what(), report, report.filename().string()));
    }
  }
  return true;
}

bool ScreeningIntake::intake(const fs::path& path) {
  // A scanner's report on its own is no bag: it waits for (or attaches to) the bag of its scan.
  std::error_code error;
  const bool folder = fs::is_directory(path, error);
  ScannerReports::FolderFiles files;
  if (folder) {
    files = ScannerReports::sortFolder(path);
    if (files.images.empty() && !files.reports.empty()) {
      if (!intakeReports(files.reports)) throw ReportsNotTakenYet{};
      return false;
    }
  } else if (ScannerReports::isReport(path)) {
    if (!intakeReports({path})) throw ReportsNotTakenYet{};
    return false;
  }
  const VolumeFormat* format = findVolumeFormat(path);
  screening::NewBag bag;
  bag.source = screening::BagSource::kInbox;
  bag.filePath = path.string();
  bag.format = format != nullptr ? format->name : "unknown";
  // A byte-identical copy of a scan in the store, under another name, is kept as rejected naming the bag it copies,
  // before it costs a decode.
  if (!settings_.allowCopies) {
    bag.contentSha256 = contentOf(folder ? files.images : std::vector<fs::path>{path}, path.filename().native());
  }
  if (bag.contentSha256) {
    if (const auto earlier = store_.findBagByContent(*bag.contentSha256)) {
      const std::string copied = rejectReason(screening::duplicateScanMessage(*earlier));
      const screening::Bag added = store_.addRejectedBag(bag, copied, inboxActor(), screeningNowMs());
      spdlog::warn("inbox: {} rejected as bag {}: {}", protocol::quoteBytes(path.filename().native()), added.id, copied);
      return true;
    }
  }
  std::string reason;
  std::optional<DicosScanGeometry> scan;
  try {
    // Decoded once (in the decode child, like every file the server is given) to know that it loads; the volume
    // is dropped until a screener takes the bag.
    std::shared_ptr<VolumeMemory::Reservation> reservation;
    const Volume volume = services_.decodeFile(path, inboxRoot_, reservation);
    if (volume.provenance.format == "dicos") scan = dicosScanGeometry(volume);
  } catch (const VolumeMemoryError&) {
    throw;  // the file may be fine, the server is full: the scan tries it again later
  } catch (const DecodeCancelled&) {
    throw;  // the server stops; the file says nothing
  } catch (const std::exception& e) {
    reason = rejectReason(e.what());
  }
  if (scan) bag.metadata.extra = json{{"dicos", dicosScanJson(*scan)}};
  if (reason.empty()) {
    const screening::Bag added = store_.addBag(bag, inboxActor(), screeningNowMs());
    spdlog::info("inbox: {} queued as bag {}", protocol::quoteBytes(path.filename().native()), added.id);
    if (scan) attachReports(added, *scan, files.reports, inboxRoot_, inboxActor());
  } else {
    const screening::Bag added = store_.addRejectedBag(bag, reason, inboxActor(), screeningNowMs());
    spdlog::warn("inbox: {} rejected as bag {}: {}", protocol::quoteBytes(path.filename().native()), added.id, reason);
  }
  return true;
}

void ScreeningIntake::rejectName(const fs::path& path, const std::string& storedPath, const std::string& problem) {
  const VolumeFormat* format = findVolumeFormat(path);
  screening::NewBag bag;
  bag.source = screening::BagSource::kInbox;
  bag.filePath = storedPath;
  bag.format = format != nullptr ? format->name : "unknown";
  const std::string reason = rejectReason(
      "the file name " + protocol::quoteBytes(path.filename().native()) + " " + problem +
      "; rename it to printable UTF-8 of at most " + std::to_string(ScreeningSettings::kMaxInboxNameBytes) +
      " bytes to have it screened");
  const screening::Bag added = store_.addRejectedBag(bag, reason, inboxActor(), screeningNowMs());
  spdlog::warn("inbox: rejected as bag {}: {}", added.id, reason);
}

std::string ScreeningIntake::uploadFormatNames() {
  std::string names;
  for (const auto& u : uploadFormats()) names += (names.empty() ? "" : ", ") + std::string(u.name);
  for (const auto& f : kFolderFormats) names += ", " + std::string(f.name);
  return names;
}

UploadReply ScreeningIntake::uploadBag(std::string_view bytes, const std::string& format,
                                       const screening::BagMetadata& metadata, const Identity& caller) {
  const auto& formats = uploadFormats();
  const auto it = std::find_if(formats.begin(), formats.end(), [&](const UploadFormat& u) { return u.name == format; });
  const auto folderFormat = std::find_if(std::begin(kFolderFormats), std::end(kFolderFormats),
                                         [&](const FolderFormat& f) { return f.name == format; });
  if (it == formats.end() && folderFormat == std::end(kFolderFormats)) {
    throw ApiError(415, ec::kUnsupportedMediaType,
                   "unknown upload format " + protocol::quoteForMessage(format) + "; taken: " + uploadFormatNames() +
                       ", or DICOM and DICOS files as multipart/form-data",
                   "format");
  }
  if (bytes.size() > services_.limits().maxUploadBytes) {
    throw ApiError(413, ec::kTooLarge, "upload exceeds " + std::to_string(services_.limits().maxUploadBytes) + " bytes");
  }
  if (bytes.empty()) throw ApiError(400, ec::kInvalidVolume, "the upload is empty");
  if (stopped_) throw ApiError(503, ec::kBusy, "the server is shutting down; upload the scan again shortly");
  if (folderFormat != std::end(kFolderFormats)) {
    const std::string fileName(folderFormat->fileName);
    if (fileName.empty() && !looksLikeZip(bytes)) {
      throw ApiError(400, "invalid_upload", "the upload is not a zip archive (format zip)");
    }
    return uploadFolder(
        [&](const fs::path& folder) {
          if (fileName.empty()) {
            (void)extractZip(bytes, folder, settings_.uploadArchive);
          } else {
            (void)writeUploadedFiles({UploadedFile{fileName, bytes}}, folder, settings_.uploadArchive);
          }
        },
        metadata, caller);
  }
  const fs::path path = settings_.uploadDir / ("upload-" + std::to_string(screeningNowMs()) + "-" + randomHex(8) +
                                               std::string(it->extension));
  screening::NewBag bag;
  bag.source = screening::BagSource::kUpload;
  bag.filePath = path.string();
  bag.format = std::string(it->name);
  bag.metadata = metadata;
  // What the store would refuse (a scanner name too long, a control character in the flight) is refused before
  // a byte of the scan is written.
  try {
    screening::detail::checkNewBag(bag);
  } catch (const StoreError& e) {
    throwApiError(e);
  }
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0640);
  if (fd < 0) throw ApiError(500, ec::kInternal, std::string("cannot store the upload: ") + std::strerror(errno));
  if (!writeAll(fd, bytes)) {
    const int writeError = errno;
    ::close(fd);
    std::error_code error;
    fs::remove(path, error);
    throw ApiError(500, ec::kInternal, std::string("cannot store the upload: ") + std::strerror(writeError));
  }
  // The bag's scan must survive a crash once the bag is in the store.
  const bool synced = ::fsync(fd) == 0;
  ::close(fd);
  if (!synced) throw ApiError(500, ec::kInternal, "cannot store the upload: " + std::string(std::strerror(errno)));
  return addUploaded(path, std::move(bag), caller, {}, bytes.size());
}

UploadReply ScreeningIntake::uploadBagFiles(const std::vector<UploadedFile>& files, const screening::BagMetadata& metadata,
                                            const Identity& caller) {
  std::size_t bytes = 0;
  for (const UploadedFile& f : files) bytes += f.bytes.size();
  if (bytes > services_.limits().maxUploadBytes) {
    throw ApiError(413, ec::kTooLarge, "upload exceeds " + std::to_string(services_.limits().maxUploadBytes) + " bytes");
  }
  if (stopped_) throw ApiError(503, ec::kBusy, "the server is shutting down; upload the scan again shortly");
  return uploadFolder([&](const fs::path& folder) { (void)writeUploadedFiles(files, folder, settings_.uploadArchive); },
                      metadata, caller);
}

UploadReply ScreeningIntake::uploadFolder(const std::function<void(const fs::path&)>& write,
                                          const screening::BagMetadata& metadata, const Identity& caller) {
  const fs::path folder = settings_.uploadDir / ("upload-" + std::to_string(screeningNowMs()) + "-" + randomHex(8));
  screening::NewBag bag;
  bag.source = screening::BagSource::kUpload;
  bag.filePath = folder.string();
  bag.format = "dicos";
  bag.metadata = metadata;
  try {
    screening::detail::checkNewBag(bag);
  } catch (const StoreError& e) {
    throwApiError(e);
  }
  if (::mkdir(folder.c_str(), 0750) != 0) {
    throw ApiError(500, ec::kInternal, std::string("cannot store the upload: ") + std::strerror(errno));
  }
  auto removeFolder = [&] {
    std::error_code error;
    fs::remove_all(folder, error);
  };
  try {
    write(folder);
  } catch (const UploadArchiveError& e) {
    removeFolder();
    throw ApiError(400, "invalid_upload", std::string("the upload is refused: ") + e.what());
  }
  const ScannerReports::FolderFiles files = ScannerReports::sortFolder(folder);
  const screening::Actor actor = storeActor(caller);
  if (files.images.empty()) {
    if (files.reports.empty()) {
      removeFolder();
      throw ApiError(400, "invalid_upload", "the upload holds no DICOM or DICOS file");
    }
    // Reports without their scan: each attaches to the bag of its scan, or waits for it.
    protocol::ReportReceiptReply reply;
    const std::optional<fs::path> owned = files.reports.size() == 1 ? std::optional(folder) : std::nullopt;
    bool waiting = false;
    for (const fs::path& report : files.reports) {
      ScannerReports::Receipt receipt;
      try {
        receipt = reports_.reportArrived(report, folder, actor, owned);
      } catch (const VolumeError& e) {
        if (!waiting) removeFolder();
        throw ApiError(400, ec::kInvalidVolume,
                       "not a readable threat detection report: " + withoutPath(e.what(), folder, "upload"));
      }
      if (receipt.arrival == ScannerReports::Arrival::kFull) {
        if (!waiting) removeFolder();
        throw ApiError(503, ec::kBusy,
                       std::to_string(ScreeningSettings::kMaxWaitingReports) +
                           " reports wait for their scans already; send the scan, or this report again later");
      }
      waiting = waiting || receipt.arrival == ScannerReports::Arrival::kWaiting;
      reply.reports.push_back(receipt.message);
    }
    spdlog::info("upload by {}: {} report(s) without a scan", caller.user, files.reports.size());
    return UploadReply{202, protocol::toJson(reply)};
  }
  const VolumeFormat* loader = findVolumeFormat(folder);
  if (loader == nullptr || (loader->name != "dicos" && loader->name != "dicom")) {
    removeFolder();
    throw ApiError(415, ec::kUnsupportedMediaType,
                   "an upload of several files (a zip, or multipart/form-data) holds DICOM or DICOS files; for other "
                   "formats send the one file with ?format=");
  }
  bag.format = loader->name;
  std::size_t bytes = 0;
  std::error_code error;
  for (const fs::path& f : files.images) bytes += static_cast<std::size_t>(fs::file_size(f, error));
  return addUploaded(folder, std::move(bag), caller, files.reports, bytes);
}

UploadReply ScreeningIntake::addUploaded(const fs::path& path, screening::NewBag bag, const Identity& caller,
                                         const std::vector<fs::path>& reports, std::size_t bytes) {
  std::string reason;
  std::optional<DicosScanGeometry> scan;
  auto removeScan = [&] {
    std::error_code error;
    fs::remove_all(path, error);
  };
  // A byte-identical copy of a bag's scan is refused (409, naming the bag) and not kept.
  if (!settings_.allowCopies) {
    std::error_code folderError;
    bag.contentSha256 = contentOf(
        fs::is_directory(path, folderError) ? ScannerReports::sortFolder(path).images : std::vector<fs::path>{path},
        "upload");
  }
  if (bag.contentSha256) {
    std::optional<screening::Bag> earlier;
    try {
      earlier = store_.findBagByContent(*bag.contentSha256);
    } catch (const StoreError& e) {
      removeScan();
      throwApiError(e);
    }
    if (earlier) {
      removeScan();
      throw ApiError(409, screening::toString(StoreErrorCode::kDuplicateBag), screening::duplicateScanMessage(*earlier));
    }
  }
  try {
    std::shared_ptr<VolumeMemory::Reservation> reservation;
    const Volume volume = services_.decodeFile(path, path, reservation);
    if (volume.provenance.format == "dicos") scan = dicosScanGeometry(volume);
  } catch (const VolumeMemoryError&) {
    removeScan();
    throw ApiError(507, ec::kBusy, "the server has no memory left to check the scan (--max-volume-memory); retry later");
  } catch (const DecodeCancelled&) {
    removeScan();
    throw ApiError(503, ec::kBusy, "the server is shutting down; upload the scan again shortly");
  } catch (const std::exception& e) {
    reason = rejectReason(withoutPath(e.what(), path, "upload"));
  }
  if (scan) {
    if (!bag.metadata.extra.is_object()) bag.metadata.extra = json::object();
    bag.metadata.extra["dicos"] = dicosScanJson(*scan);
  }
  const screening::Actor actor = storeActor(caller);
  try {
    if (!reason.empty()) {
      const screening::Bag rejected = store_.addRejectedBag(bag, reason, actor, screeningNowMs());
      throw ApiError(400, ec::kInvalidVolume,
                     "the scan does not load (kept as rejected bag " + std::to_string(rejected.id) + "): " + reason);
    }
    const screening::Bag added = store_.addBag(bag, actor, screeningNowMs());
    spdlog::info("upload by {}: bag {} ({} bytes)", caller.user, added.id, bytes);
    if (scan) attachReports(added, *scan, reports, path, actor);
    if (uploadQueued_) uploadQueued_();
    return UploadReply{201, protocol::toJson(toMessage(added))};
  } catch (const StoreError& e) {
    // Refused, the bag is not in the store, and its scan goes too. Only where the store cannot tell whether the
    // write happened (it went away during the commit, or failed otherwise) is the file kept: the bag may exist.
    if (e.code() != StoreErrorCode::kUnavailable && e.code() != StoreErrorCode::kBackend) removeScan();
    throwApiError(e);
  }
}

}  // namespace unveil::session

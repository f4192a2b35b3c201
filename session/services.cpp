// REST services: volume listing and loading (confined to the data directory, decoded in a child process), one-off
// renders through the frame pipeline and picks that take their turn on the render workers, health and metrics.
#include "session/services.h"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>

#include <spdlog/spdlog.h>

#include "protocol/json_guard.h"
#include "protocol/session_messages.h"
#include "protocol/view_json.h"
#include "render/frame.h"
#include "render/io/decode_process.h"
#include "render/io/volume_loader.h"
#include "session/bag_candidates.h"
#include "session/frame_pipeline.h"
#include "session/lens_select.h"
#include "session/view_conversion.h"

namespace unveil::session {

namespace fs = std::filesystem;
namespace ec = protocol::error_code;
using nlohmann::json;

namespace {

// The frame whose tables prepareTables builds: any size gives the same tables.
constexpr int kPrepareTablesWidthPx = 64;
constexpr int kPrepareTablesHeightPx = 48;

constexpr int kMaxScanDepth = 4;
constexpr int kMaxScanFiles = 10'000;

std::string lowercaseExtension(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

json vec3(Vec3f v) { return json::array({v.x, v.y, v.z}); }
json vec3i(Vec3i v) { return json::array({v.x, v.y, v.z}); }

// Deletes the upload's temporary file whatever happens to the load.
class TempFile {
 public:
  TempFile(std::string_view bytes, std::string_view extension) {
    std::string pattern = (fs::temp_directory_path() / "unveil-upload-XXXXXX").string() + std::string(extension);
    const int fd = mkstemps(pattern.data(), static_cast<int>(extension.size()));
    if (fd < 0) throw ApiError(500, ec::kInternal, std::string("cannot create a temporary file: ") + std::strerror(errno));
    path_ = pattern;
    if (!writeAll(fd, bytes)) {
      const int error = errno;
      ::close(fd);
      throw ApiError(500, ec::kInternal, std::string("cannot write the upload: ") + std::strerror(error));
    }
    ::close(fd);
  }
  ~TempFile() {
    std::error_code error;
    fs::remove(path_, error);
  }
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

// A REST render's steps through the frame pipeline: each (its preparation, the whole frame or one band) is a bulk
// turn on a worker, so that waiting session frames go first; between them the caller is checked.
class RestFrameSteps final : public FrameSteps {
 public:
  RestFrameSteps(RenderService& render, Metrics& metrics, const VolumeHandle& volume, const CallContext& call,
                 RenderControl& control, std::chrono::milliseconds deadline)
      : render_(render), metrics_(metrics), volume_(volume), call_(call), control_(control), deadline_(deadline) {}

  void run(const std::function<void(FrameTools&)>& step) override {
    render_.runNow([&](WorkerContext& context) {
      if (volume_->removed) throw ApiError(404, ec::kUnknownVolume, "the volume was deleted", "volume");
      step(context);
    }, &volume_->loaded, RenderPriority::kBulk);
  }
  // Stops the render between its steps when its client went or its deadline passed (inside a band, the backend
  // stops at its next tile or launch slice).
  void checkpoint() override {
    if (call_.clientGone && call_.clientGone()) control_.cancel();
    switch (control_.stopReason()) {
      case RenderStop::kNone: return;
      case RenderStop::kCancelled:
        metrics_.rendersStopped++;
        throw ApiError(499, ec::kCancelled, "the client closed the connection");
      case RenderStop::kDeadline:
        metrics_.rendersStopped++;
        throw ApiError(503, ec::kDeadlineExceeded,
                       "the render passed its deadline of " + std::to_string(deadline_.count()) + " ms");
    }
  }
  void bandRendered() override { metrics_.restBands++; }

 private:
  RenderService& render_;
  Metrics& metrics_;
  const VolumeHandle& volume_;
  const CallContext& call_;
  RenderControl& control_;
  std::chrono::milliseconds deadline_;
};

}  // namespace

bool writeAll(int fd, std::string_view bytes) {
  std::size_t written = 0;
  while (written < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + written, bytes.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return false;
    if (n == 0) {
      errno = EIO;
      return false;
    }
    written += static_cast<std::size_t>(n);
  }
  return true;
}

bool isSidecarOfRaw(const fs::path& p) {
  if (lowercaseExtension(p) != ".json") return false;
  std::error_code error;
  fs::path stem = p;
  stem.replace_extension();
  if (lowercaseExtension(stem) == ".raw" && fs::is_regular_file(stem, error)) return true;
  fs::path raw = p;
  raw.replace_extension(".raw");
  return fs::is_regular_file(raw, error);
}

const std::vector<UploadFormat>& uploadFormats() {
  static const std::vector<UploadFormat> formats{
      {"nrrd", ".nrrd"}, {"vdb", ".vdb"}, {"openvdb", ".vdb"}, {"vti", ".vti"},
      {"mha", ".mha"},   {"nii", ".nii"}, {"nii.gz", ".nii.gz"}};
  return formats;
}

class Services::BusyGuard {
 public:
  explicit BusyGuard(Services& services) : services_(services) {
    if (services_.restInFlight_.fetch_add(1) >= services_.limits_.maxConcurrentRestRequests) {
      services_.restInFlight_.fetch_sub(1);
      throw ApiError(503, ec::kBusy,
                     "the server is rendering " + std::to_string(services_.limits_.maxConcurrentRestRequests) +
                         " REST requests already; retry shortly");
    }
  }
  ~BusyGuard() { services_.restInFlight_.fetch_sub(1); }
  BusyGuard(const BusyGuard&) = delete;
  BusyGuard& operator=(const BusyGuard&) = delete;

 private:
  Services& services_;
};

Services::Services(ServiceLimits limits, fs::path dataDir, VolumeRegistry& volumes, RenderService& render,
                               Metrics& metrics, SessionHub& sessions)
    : limits_(limits), dataDir_(std::move(dataDir)), volumes_(volumes), render_(render), metrics_(metrics),
      sessions_(sessions),
      memory_(limits.maxVolumeMemoryBytes != 0 ? limits.maxVolumeMemoryBytes
                                               : defaultVolumeMemoryBytes(ServiceLimits::kDefaultVolumeMemoryShare)) {}

LoadOptions Services::loadOptions(const fs::path& confineTo, std::shared_ptr<VolumeMemory::Reservation>& reservation) {
  LoadOptions options;
  options.confineTo = confineTo;
  options.memoryBudgetBytes = memory_.availableBytes();
  options.reserveMemory = [this, &reservation](std::uint64_t bytes) {
    reservation = memory_.tryReserve(bytes);
    return reservation != nullptr;
  };
  return options;
}

Volume Services::decodeFile(const fs::path& path, const fs::path& confineTo,
                            std::shared_ptr<VolumeMemory::Reservation>& reservation) {
  return decodeVolume(path, loadOptions(confineTo, reservation), limits_.decode);
}

void Services::throwLoadError(const std::exception& e, const std::string& message, std::string field) {
  if (dynamic_cast<const DecodeCancelled*>(&e) != nullptr) {
    throw ApiError(503, ec::kBusy, "the server is shutting down; retry shortly", std::move(field));
  }
  if (dynamic_cast<const VolumeMemoryError*>(&e) != nullptr) {
    throw ApiError(507, ec::kBusy, message + " (--max-volume-memory)", std::move(field));
  }
  throw ApiError(400, ec::kInvalidVolume, message, std::move(field));
}

json volumeSummaryJson(const VolumeRecord& record) {
  const Volume& v = record.loaded.volume;
  json out{{"id", record.id},
           {"name", v.name},
           {"dims", vec3i(v.dims())},
           {"dtype", voxelTypeName(v.type())},
           {"memoryBytes", v.memoryBytes()},
           {"format", v.provenance.format}};
  if (!v.provenance.file.empty()) out["file"] = v.provenance.file;
  return out;
}

json volumeDetailsJson(const VolumeRecord& record) {
  const Volume& v = record.loaded.volume;
  json out = volumeSummaryJson(record);
  out.erase("format");
  out["spacingMm"] = vec3(v.spacingMm());
  out["extentMm"] = vec3(v.extentMm());
  out["valueRange"] = json::array({v.valueMin(), v.valueMax()});
  out["histogram"] = json{{"bins", record.histogram.size()}, {"range", json::array({0, 1})}, {"counts", record.histogram}};
  out["residentBytes"] = record.residentBytes.load();
  out.erase("file");
  out["provenance"] = json{{"format", v.provenance.format},
                           {"source", v.provenance.source},
                           {"originalType", v.provenance.originalType},
                           {"dims", vec3i(v.dims())},
                           {"spacingMm", vec3(v.spacingMm())}};
  if (!v.provenance.file.empty()) out["provenance"]["file"] = v.provenance.file;
  // Which value each material has in the scan, and the luggage palette placed there (PROTOCOL.md 4.3).
  out["calibration"] = nullptr;
  if (record.luggage) {
    json materials = json::object();
    for (const MaterialInfo& info : materialTable()) {
      materials[info.name] = record.luggage->materialValues[static_cast<std::size_t>(info.material)];
    }
    out["calibration"] = json{{"kind", calibrationKindName(record.luggage->kind)},
                              {"source", record.luggage->source},
                              {"materials", std::move(materials)},
                              {"transferFunction", protocol::toJson(toProtocol(record.luggage->transferFunction))}};
  }
  out["framedBoxMm"] = json{{"min", vec3(record.framedBox.minMm)}, {"max", vec3(record.framedBox.maxMm)}};
  return out;
}

json Services::health() {
  const std::chrono::milliseconds busy = render_.longestBusy();
  const bool stuck = limits_.stuckWorkerAfter.count() > 0 && busy > limits_.stuckWorkerAfter;
  json out{{"status", stuck ? "unhealthy" : "ok"},
              {"longestRenderTurnMs", busy.count()},
              {"volumeMemory", json{{"usedBytes", memory_.usedBytes()}, {"capacityBytes", memory_.capacityBytes()}}},
              {"version", UNVEIL_VERSION},
              {"backend", render_.backendName()},
              {"volumes", volumes_.size()},
              {"sessions", sessions_.size()},
              {"jpegEncoder", render_.jpegEncoderName()},
              {"devices", devices()}};
  if (stuck) {
    out["reason"] = "a render worker has been in one turn for " + std::to_string(busy.count()) + " ms, more than " +
                    std::to_string(limits_.stuckWorkerAfter.count()) + " ms: restart the server";
  }
  return out;
}

json Services::devices() {
  json out = json::array();
  for (const DeviceGroupStatus& g : render_.groupStatus()) {
    out.push_back(json{{"name", g.name}, {"workers", g.workers}, {"sessions", g.sessions}, {"volumes", g.volumes},
                       {"residentBytes", g.residentBytes}, {"freeBytes", g.freeBytes}});
  }
  return out;
}

json Services::listVolumes(const CallContext& call) {
  json list = json::array();
  for (const auto& record : volumes_.list()) {
    if (!call.caller || maySee(*call.caller, record->id)) list.push_back(volumeSummaryJson(*record));
  }
  return json{{"volumes", std::move(list)}};
}

VolumeHandle Services::requireVolume(const std::string& id, const CallContext& call) const {
  VolumeHandle record = volumes_.find(id);
  if (!record || (call.caller && !maySee(*call.caller, id))) {
    throw ApiError(404, ec::kUnknownVolume, "no volume " + protocol::quoteForMessage(id), "volume");
  }
  return record;
}

json Services::volumeDetails(const std::string& id, const CallContext& call) {
  return volumeDetailsJson(*requireVolume(id, call));
}

std::shared_ptr<VolumeRecord> Services::registerVolume(const std::string& preferredId, Volume volume,
                                                       bool uniqueSuffix,
                                                       std::shared_ptr<VolumeMemory::Reservation> memory) {
  if (!memory) {
    memory = memory_.tryReserve(volume.memoryBytes());
    if (!memory) {
      throw ApiError(507, ec::kBusy, "the volume needs " + std::to_string(volume.memoryBytes()) + " bytes, more than the " +
                                         std::to_string(memory_.availableBytes()) +
                                         " bytes of memory left for volumes (--max-volume-memory)");
    }
  }
  std::shared_ptr<VolumeRecord> record;
  try {
    record = volumes_.add(preferredId, std::move(volume), uniqueSuffix);
    record->memory = std::move(memory);
  } catch (const std::invalid_argument& e) {
    throw ApiError(409, ec::kInvalidField, e.what(), "id");
  }
  try {
    render_.addVolume(record->loaded);
    record->residentBytes = render_.residentBytes(record->loaded);
  } catch (const BackendError& e) {
    volumes_.remove(record->id);
    throw ApiError(507, ec::kBusy, std::string("the render backend cannot hold the volume: ") + e.what());
  }
  // Searched on the cache's own thread: the registration does not wait for it.
  if (candidates_) candidates_->volumeAdded(record);
  spdlog::info("volume {} registered: {}x{}x{} {} from {} ({})", record->id, record->loaded.volume.dims().x,
               record->loaded.volume.dims().y, record->loaded.volume.dims().z,
               voxelTypeName(record->loaded.volume.type()), record->loaded.volume.provenance.source,
               record->loaded.volume.provenance.format);
  return record;
}

bool Services::prepareTables(const std::string& volumeId) {
  const VolumeHandle record = volumes_.find(volumeId);
  if (!record) return false;
  // The tables depend on the transfer function and the shading, not on the frame's size.
  const RenderView view = defaultView(*record, kPrepareTablesWidthPx, kPrepareTablesHeightPx);
  render_.prepareTables(record->loaded, prepareFrame(record->loaded.volume, &record->loaded.ranges, view));
  return true;
}

int Services::loadDirectory(const fs::path& dir) {
  std::error_code error;
  fs::recursive_directory_iterator it(dir, fs::directory_options::skip_permission_denied, error);
  if (error) {
    spdlog::warn("data directory {}: {}", dir.string(), error.message());
    return 0;
  }
  std::vector<fs::path> candidates;
  int seen = 0;
  for (const fs::recursive_directory_iterator end; it != end; it.increment(error)) {
    if (error) {
      spdlog::warn("data directory {}: {}", dir.string(), error.message());
      break;
    }
    if (it.depth() >= kMaxScanDepth) it.disable_recursion_pending();
    if (++seen > kMaxScanFiles) {
      spdlog::warn("data directory {}: more than {} entries, the rest is ignored", dir.string(), kMaxScanFiles);
      break;
    }
    if (!it->is_regular_file(error)) continue;
    const fs::path& p = it->path();
    if (it->is_symlink(error) && !isWithinConfinement(p, dir)) {
      spdlog::warn("skipping {}: a symbolic link out of the data directory", p.string());
      continue;
    }
    const VolumeFormat* format = findVolumeFormat(p);
    if (format == nullptr || isSidecarOfRaw(p)) continue;
    // The slices of a DICOM series make one volume: its folder.
    candidates.push_back(format->name == "dicom" ? p.parent_path() : p);
  }
  std::sort(candidates.begin(), candidates.end());
  candidates.erase(std::unique(candidates.begin(), candidates.end()), candidates.end());
  int added = 0;
  for (const fs::path& p : candidates) {
    try {
      std::shared_ptr<VolumeMemory::Reservation> reservation;
      // Confined to the directory: detached data files and series slices too.
      Volume volume = decodeVolume(p, loadOptions(dir, reservation), limits_.decode);
      if (volume.name.empty()) volume.name = p.filename().string();
      volume.provenance.file = p.lexically_relative(dir).generic_string();
      registerVolume(protocol::volumeIdFromName(p.stem().string()), std::move(volume), true, std::move(reservation));
      ++added;
    } catch (const std::exception& e) {
      spdlog::warn("skipping {}: {}", p.string(), e.what());
    }
  }
  return added;
}

fs::path Services::resolveDataPath(const std::string& relative) const {
  if (dataDir_.empty()) throw ApiError(403, ec::kForbidden, "this server has no data directory", "path");
  const fs::path rel(relative);
  if (rel.is_absolute() || rel.has_root_name() || rel.has_root_directory()) {
    throw ApiError(403, ec::kForbidden, "path must be relative to the data directory", "path");
  }
  std::error_code error;
  const fs::path root = fs::canonical(dataDir_, error);
  if (error) throw ApiError(503, ec::kInternal, "the data directory is not available: " + error.message());
  // weakly_canonical follows symbolic links too, so a link pointing outside is refused like "..".
  const fs::path full = fs::weakly_canonical(root / rel, error);
  if (error) throw ApiError(404, ec::kNotFound, "no such file in the data directory", "path");
  const auto [rootEnd, fullPos] = std::mismatch(root.begin(), root.end(), full.begin(), full.end());
  if (rootEnd != root.end()) throw ApiError(403, ec::kForbidden, "path leaves the data directory", "path");
  if (!fs::exists(full, error)) throw ApiError(404, ec::kNotFound, "no such file in the data directory", "path");
  if (!fs::is_regular_file(full, error)) throw ApiError(400, ec::kInvalidField, "path is not a regular file", "path");
  return full;
}

json Services::loadVolume(const protocol::VolumeLoadRequest& request) {
  const fs::path path = resolveDataPath(request.path);
  if (findVolumeFormat(path) == nullptr) {
    throw ApiError(415, ec::kUnsupportedMediaType, "not a volume format this server reads", "path");
  }
  BusyGuard guard(*this);
  std::shared_ptr<VolumeMemory::Reservation> reservation;
  Volume volume;
  try {
    // Confined to the data directory: its data files too, not only the path resolveDataPath checked.
    volume = decodeVolume(path, loadOptions(dataDir_, reservation), limits_.decode);
  } catch (const std::exception& e) {
    throwLoadError(e, e.what(), "path");
  }
  if (volume.name.empty()) volume.name = path.filename().string();
  std::error_code error;
  volume.provenance.file = path.lexically_relative(fs::canonical(dataDir_, error)).generic_string();
  const std::string id = request.id.value_or(protocol::volumeIdFromName(path.stem().string()));
  return volumeDetailsJson(*registerVolume(id, std::move(volume), !request.id.has_value(), std::move(reservation)));
}

json Services::uploadVolume(std::string_view bytes, const std::string& format,
                                  const std::optional<std::string>& id) {
  const auto& formats = uploadFormats();
  const auto it = std::find_if(formats.begin(), formats.end(), [&](const UploadFormat& u) { return u.name == format; });
  if (it == formats.end()) {
    std::string names;
    for (const auto& u : formats) names += (names.empty() ? "" : ", ") + std::string(u.name);
    throw ApiError(415, ec::kUnsupportedMediaType, "unknown upload format " + protocol::quoteForMessage(format) +
                                                       "; valid: " + names, "format");
  }
  if (bytes.size() > limits_.maxUploadBytes) {
    throw ApiError(413, ec::kTooLarge, "upload exceeds " + std::to_string(limits_.maxUploadBytes) + " bytes");
  }
  BusyGuard guard(*this);
  const TempFile file(bytes, it->extension);
  if (findVolumeFormat(file.path()) == nullptr) {
    throw ApiError(415, ec::kUnsupportedMediaType, "this server has no loader for " + std::string(it->name), "format");
  }
  std::shared_ptr<VolumeMemory::Reservation> reservation;
  Volume volume;
  try {
    // The upload is one file: a header naming a data file is refused.
    volume = decodeVolume(file.path(), loadOptions(file.path(), reservation), limits_.decode);
  } catch (const std::exception& e) {
    // The message names the temporary file, which means nothing to the client.
    std::string message = e.what();
    const std::string tempName = file.path().string();
    for (std::size_t at; (at = message.find(tempName)) != std::string::npos;) message.replace(at, tempName.size(), "upload");
    throwLoadError(e, message, "");
  }
  volume.provenance.source = "upload";
  if (volume.name.empty()) volume.name = id.value_or("upload");
  return volumeDetailsJson(
      *registerVolume(id.value_or("upload"), std::move(volume), !id.has_value(), std::move(reservation)));
}

void Services::deleteVolume(const std::string& id) {
  const auto record = volumes_.remove(id);
  if (!record) throw ApiError(404, ec::kUnknownVolume, "no volume " + protocol::quoteForMessage(id), "volume");
  render_.removeVolume(record->loaded);
  if (candidates_) candidates_->volumeRemoved(id);
  sessions_.forEach([&](HubMember& member) { member.volumeRemoved(id); });
  spdlog::info("volume {} deleted", id);
}

EncodedImage Services::render(const protocol::RenderRequest& request, const CallContext& call) {
  BusyGuard guard(*this);
  const VolumeHandle volume = requireVolume(request.volume, call);
  const RenderView view = toRender(request.view);
  FrameOptions options;
  options.format = toRender(request.format);
  options.jpegQuality = request.jpegQuality;
  options.budget = limits_.restRender;
  options.bandSamples = std::max<std::uint64_t>(limits_.restBandSamples, 1);
  RenderControl control;
  RestFrameSteps steps(render_, metrics_, volume, call, control, options.budget.deadline);
  EncodedImage image;
  try {
    image = renderFrame(steps, volume->loaded, view, options, control).image;
  } catch (const FrameWorkError& e) {
    metrics_.rendersRefused++;
    throw ApiError(422, ec::kTooMuchWork,
                   "the render would take up to " + std::to_string(e.samples()) + " samples, more than the " +
                       std::to_string(e.maxSamples()) + " a render may take: make it smaller, or the step larger");
  } catch (const RenderCancelled&) {
    steps.checkpoint();
    throw ApiError(503, ec::kBusy, "the render was stopped");
  } catch (const FrameError& e) {
    throw ApiError(400, ec::kRenderFailed, e.what());
  } catch (const BackendError& e) {
    throw ApiError(500, ec::kRenderFailed, e.what());
  } catch (const ImageError& e) {
    throw ApiError(500, ec::kRenderFailed, e.what());
  } catch (const std::future_error&) {
    throw ApiError(503, ec::kBusy, "the server is shutting down");
  }
  metrics_.restFrames++;
  metrics_.renderMs.observe(image.stats.renderMs);
  metrics_.encodeMs.observe(image.encodeMs);
  return image;
}

json Services::pick(const protocol::PickRequest& request, const CallContext& call) {
  BusyGuard guard(*this);
  const VolumeHandle volume = requireVolume(request.volume, call);
  const RenderView view = toRender(request.view);
  const Vec2f px{static_cast<float>(request.px[0]), static_cast<float>(request.px[1])};
  if (call.clientGone && call.clientGone()) throw ApiError(499, ec::kCancelled, "the client closed the connection");
  try {
    const LensSelection selection = render_.runNow([&](WorkerContext&) {
      return selectLens(volume->loaded.volume, &volume->loaded.ranges, view, px,
                        view.lens ? *view.lens : LensSettings{}, &volume->targetRegions);
    });
    json out{{"hit", selection.hit}};
    if (selection.hit) {
      out["point"] = toProtocol(selection.point);
      out["lens"] = protocol::toJson(toProtocol(selection.lens->settings));
    }
    return out;
  } catch (const FrameError& e) {
    throw ApiError(400, ec::kRenderFailed, e.what());
  } catch (const std::future_error&) {
    throw ApiError(503, ec::kBusy, "the server is shutting down");
  }
}

std::string Services::metricsText() {
  MetricsGauges gauges;
  gauges.sessions = sessions_.size();
  const auto list = volumes_.list();
  gauges.volumes = list.size();
  for (const auto& record : list) {
    gauges.residentBytes += record->residentBytes.load();
    gauges.hostVolumeBytes += record->loaded.volume.memoryBytes();
  }
  gauges.renderQueueDepth = render_.queueDepth();
  gauges.backend = render_.backendName();
  gauges.jpegEncoder = render_.jpegEncoderName();
  for (const DeviceGroupStatus& group : render_.groupStatus()) {
    gauges.devices.push_back({group.name, group.workers, group.sessions, group.volumes, group.residentBytes,
                              group.freeBytes});
  }
  return prometheusText(metrics_, gauges);
}

}  // namespace unveil::session

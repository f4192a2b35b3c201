// Reading a frame.still record of the audit trail back into the view it rendered and the hash of its pixels, and
// rendering a bag's recorded still frames again.
#include "session/screening_replay.h"

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "protocol/errors.h"
#include "protocol/view_json.h"
#include "render/image/image.h"
#include "render/io/decode_process.h"
#include "render/io/volume_loader.h"
#include "render/tip/material_calibration.h"
#include "render/tip/threat_model.h"
#include "screening/limits.h"
#include "session/bag_residency.h"
#include "session/frame_pipeline.h"
#include "session/screening_settings.h"
#include "session/screening_terms.h"
#include "session/services.h"

namespace unveil::session {

namespace ec = protocol::error_code;
using nlohmann::json;
using screening::BagId;
using screening::StoreError;
using screening::StoreErrorCode;

std::optional<RecordedStill> recordedStill(const screening::AuditRecord& record, const protocol::ProtocolLimits& limits) {
  if (record.action != "frame.still") return std::nullopt;
  const auto bad = [&](const std::string& why) {
    return std::invalid_argument("record " + std::to_string(record.seq) + " is not a still frame record: " + why);
  };
  const nlohmann::json payload = nlohmann::json::parse(record.payload, nullptr, false);
  if (!payload.is_object() || !payload.contains("view")) throw bad("no view");
  const auto hash = payload.find("pixelSha256");
  const auto isHex = [](const std::string& text) {
    return text.size() == 64 && std::all_of(text.begin(), text.end(), [](char c) {
             return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
           });
  };
  if (hash == payload.end() || !hash->is_string() || !isHex(hash->get_ref<const std::string&>())) {
    throw bad("no pixel hash (64 lowercase hex digits)");
  }
  RecordedStill still;
  still.seq = record.seq;
  still.timeMs = record.timeMs;
  still.user = record.user;
  const auto frameId = payload.find("frameId");
  if (frameId != payload.end() && frameId->is_number_unsigned()) still.frameId = frameId->get<std::uint64_t>();
  still.pixelSha256 = hash->get<std::string>();
  try {
    still.view = protocol::parseViewDescription(payload["view"], limits);
  } catch (const std::exception& e) {
    throw bad(e.what());
  }
  return still;
}

namespace {

std::optional<Vec3f> vecOf(const json& j) {
  if (!j.is_array() || j.size() != 3 || !j[0].is_number() || !j[1].is_number() || !j[2].is_number()) return std::nullopt;
  return Vec3f{j[0].get<float>(), j[1].get<float>(), j[2].get<float>()};
}

}  // namespace

bool tipEntersVolume(const std::string& action) { return action == "tip.projected"; }
bool tipLeavesVolume(const std::string& action) { return action == "tip.removed" || action == "bag.decided"; }

std::shared_ptr<const Projection> projectRecordedTip(const Volume& bag, const std::string& payloadText, std::string& whyNot) {
  const json payload = json::parse(payloadText, nullptr, false);
  if (!payload.is_object() || !payload.contains("threat") || !payload["threat"].is_string() || !payload.contains("seed") ||
      !payload["seed"].is_number_unsigned() || payload["seed"].get<std::uint64_t>() > UINT32_MAX) {
    whyNot = "the tip.projected record names no threat and seed";
    return nullptr;
  }
  const std::string name = payload["threat"].get<std::string>();
  const ThreatModel* threat = findThreat(name);
  if (threat == nullptr) {
    whyNot = "the threat library has no '" + name + "' any more";
    return nullptr;
  }
  ProjectionOptions options;
  // The server's view unless the record says another (the default as recorded is the default, bit for bit).
  if (payload.contains("towardsViewer")) {
    const std::optional<Vec3f> towards = vecOf(payload["towardsViewer"]);
    const Vec3f standard = normalize(options.towardsViewer);
    if (!towards) {
      whyNot = "the tip.projected record's towardsViewer is not 3 numbers";
      return nullptr;
    }
    if (length(*towards - standard) > 1e-6f) options.towardsViewer = *towards;
  }
  try {
    std::optional<MaterialScale> profile;
    if (payload.contains("materialScale") && payload["materialScale"].is_string()) {
      profile = parseMaterialScale(payload["materialScale"].get<std::string>());
    }
    const std::optional<MaterialCalibration> own = calibrationFromProvenance(bag);
    const MaterialCalibration calibration = own ? *own : calibrationFor(bag, profile);
    auto projection = std::make_shared<Projection>(
        projectThreat(bag, calibration, *threat, static_cast<std::uint32_t>(payload["seed"].get<std::uint64_t>()), options));
    if (payload.contains("digest") && payload["digest"].is_string()) {
      const std::string recorded = payload["digest"].get<std::string>();
      const std::string now = projectionDigest(*projection);
      if (now != recorded) {
        whyNot = "projected again, " + name + " does not come out as recorded (digest " + now + ", recorded " + recorded +
                 "): the threat library or the placement changed since";
        return nullptr;
      }
    } else {
      // A record from before the digest: the sphere's centre must agree.
      const std::optional<Vec3f> centre = payload.contains("centerMm") ? vecOf(payload["centerMm"]) : std::nullopt;
      if (!centre || length(*centre - projection->sphereCenterMm) > 1e-3f) {
        whyNot = "projected again, " + name + " lands elsewhere than recorded: the library or the placement changed since";
        return nullptr;
      }
    }
    return projection;
  } catch (const TipError& e) {
    whyNot = std::string("cannot project ") + name + " again: " + e.what();
    return nullptr;
  }
}

// Reading a bag's still frames back from the audit trail and rendering them again, for the supervisor.
ScreeningReplay::ScreeningReplay(screening::ScreeningStore& store, Services& services, BagResidency& residency)
    : store_(store), services_(services), residency_(residency) {}

json ScreeningReplay::frames(BagId id, const std::optional<std::string>& user) {
  try {
    if (!store_.getBag(id)) {
      throw ApiError(404, screening::toString(StoreErrorCode::kUnknownBag), "no bag " + std::to_string(id));
    }
    screening::AuditFilter filter;
    filter.bagId = id;
    filter.user = user;
    filter.limit = screening::kMaxPageLimit;
    json frames = json::array();
    std::size_t read = 0;
    bool truncated = false;
    while (!truncated) {
      const std::vector<screening::AuditRecord> page = store_.listAudit(filter);
      for (const screening::AuditRecord& record : page) {
        std::optional<RecordedStill> still;
        try {
          still = recordedStill(record, services_.limits().protocol);
        } catch (const std::invalid_argument& e) {
          frames.push_back(json{{"seq", record.seq}, {"timeMs", record.timeMs}, {"user", record.user}, {"error", e.what()}});
          continue;
        }
        if (!still) continue;
        if (frames.size() >= ScreeningSettings::kMaxReplayFrames) {
          truncated = true;
          break;
        }
        frames.push_back(json{{"seq", still->seq},
                              {"timeMs", still->timeMs},
                              {"user", still->user},
                              {"frameId", still->frameId},
                              {"width", still->view.width},
                              {"height", still->view.height},
                              {"pixelSha256", still->pixelSha256}});
      }
      read += page.size();
      if (static_cast<int>(page.size()) < filter.limit) break;
      truncated = truncated || read >= ScreeningSettings::kMaxReplayAuditRecords;
      filter.afterSeq = page.back().seq;
    }
    return json{{"bag", id}, {"volume", volumeIdOfBag(id)}, {"frames", std::move(frames)}, {"truncated", truncated}};
  } catch (const StoreError& e) {
    throwApiError(e);
  }
}

ReplayedFrame ScreeningReplay::frame(BagId id, std::int64_t seq, const CallContext& call) {
  std::optional<screening::Bag> bag;
  std::optional<RecordedStill> still;
  try {
    bag = store_.getBag(id);
    if (!bag) throw ApiError(404, screening::toString(StoreErrorCode::kUnknownBag), "no bag " + std::to_string(id));
    screening::AuditFilter filter;
    filter.bagId = id;
    filter.afterSeq = seq - 1;
    filter.limit = 1;
    const std::vector<screening::AuditRecord> page = store_.listAudit(filter);
    if (!page.empty() && page.front().seq == seq) still = recordedStill(page.front(), services_.limits().protocol);
  } catch (const StoreError& e) {
    throwApiError(e);
  } catch (const std::invalid_argument& e) {
    throw ApiError(422, ec::kInvalidField, e.what(), "seq");
  }
  if (!still) {
    throw ApiError(404, ec::kNotFound,
                   "bag " + std::to_string(id) + " has no still frame record " + std::to_string(seq), "seq");
  }
  try {
    residency_.makeResident(*bag);
  } catch (const ApiError&) {
    throw;
  } catch (const VolumeMemoryError&) {
    throw ApiError(507, ec::kBusy, "no memory is left for the bag's volume (--max-volume-memory); retry shortly");
  } catch (const DecodeCancelled&) {
    throw ApiError(503, ec::kBusy, "the server is shutting down; retry shortly");
  } catch (const std::exception& e) {
    throw ApiError(409, screening::toString(StoreErrorCode::kBagRejected),
                   std::string("the bag's scan no longer loads: ") + e.what());
  }
  protocol::RenderRequest request;
  request.volume = volumeIdOfBag(id);
  request.view = still->view;
  request.format = protocol::ImageFormat::kPng;
  ReplayedFrame out;
  out.png = services_.render(request, call);
  out.replayedSha256 = pixelsSha256(decodePng(out.png.bytes));
  out.still = std::move(*still);
  return out;
}

}  // namespace unveil::session

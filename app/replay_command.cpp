// `unveil replay`: a screener's session on one bag rendered again from the audit trail, each still frame's pixel
// hash compared with the one recorded; a threat projected into the bag at the time is projected again.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "app/cli_args.h"
#include "app/commands.h"
#include "app/store_args.h"
#include "protocol/errors.h"
#include "protocol/view_json.h"
#include "render/backend.h"
#include "render/frame.h"
#include "render/image/image.h"
#include "render/io/volume_loader.h"
#include "render/tip/tip_composite.h"
#include "screening/audit_chain.h"
#include "session/frame_pipeline.h"
#include "session/screening_replay.h"
#include "session/screening_service.h"
#include "session/view_conversion.h"

namespace unveil {

namespace {

constexpr const char* kReplayHelp = R"(usage: unveil replay --bag ID [--user U] --out DIR [--state-dir DIR | --store SPEC] [--threads N]

Renders again, on the CPU backend, every still frame that sessions on the bag recorded in the audit trail
(frame.still records: the view as rendered and the SHA-256 of its pixels), writes each as
DIR/frame-SEQ.png, and compares each frame's pixel hash with the recorded one. DIR/replay.jsonl lists the
frames: seq, time, user, frameId, recorded and replayed hash, match, and for a frame of a bag with a
projected threat (TIP) the threat, or why it could not be projected again.

  --bag ID         the bag
  --user U         only that screener's frames
  --out DIR        where the frames and replay.jsonl go (created)
  --state-dir DIR  the server's state folder (default: $XDG_STATE_HOME/unveil, else ~/.local/state/unveil)
  --store SPEC     the store itself: sqlite:PATH, a postgresql:// URL or a libpq conninfo
  --threads N      CPU threads (default: all)

A frame recorded while a threat was projected into the bag's volume (between the tip.projected record and
tip.removed or bag.decided) is rendered with the same threat projected again: the record keeps the
threat, the seed, the view it hid from and the calibration, and the projection is deterministic; its
digest is checked against the recorded one.

Frames that cannot match, and why:
  - frames the CUDA backend rendered: its pixels differ from the CPU's in the last bits;
  - TIP frames whose threat does not come out as recorded (the threat library or the placement changed
    since, or the record predates the seed or the --material-scale profile): listed with the reason;
  - TIP frames recorded after a server restart while the threat was in the bag: a restart drops the
    threat without a record, so they are replayed with it and differ.
Exit status: 0 when every frame matches, 1 when one does not, none was recorded, or the bag's scan cannot
be read, 2 on bad options.
)";

// The folder a bag's scan may read from, as the server confined it: an upload is one file; an inbox scan its
// folder (a sidecar, detached data).
std::filesystem::path confinementOf(const screening::Bag& bag) {
  const std::filesystem::path file(bag.filePath);
  return bag.source == screening::BagSource::kUpload ? file : file.parent_path();
}

int replay(const CliArgs& args) {
  const std::string bagText = args.require("--bag");
  screening::BagId bagId = 0;
  try {
    std::size_t used = 0;
    bagId = std::stoll(bagText, &used);
    if (used != bagText.size() || bagId < 1) throw std::invalid_argument("bag");
  } catch (const std::exception&) {
    throw UsageError("--bag must be a bag id (a positive integer)");
  }
  const std::filesystem::path out = args.require("--out");
  const int threads = args.getInt("--threads", 0, 0, 1024);
  const auto store = openStoreFromArgs(args);
  const auto bag = store->getBag(bagId);
  if (!bag) {
    std::fprintf(stderr, "unveil: no bag %lld in %s\n", static_cast<long long>(bagId), store->describe().c_str());
    return 1;
  }
  LoadOptions options;
  options.confineTo = confinementOf(*bag);
  const LoadedVolume volume(session::ScreeningService::volumeIdFor(bagId), loadVolume(bag->filePath, options));
  const std::unique_ptr<RenderBackend> backend = makeCpuBackend(threads);
  backend->addVolume(volume);
  std::filesystem::create_directories(out);
  std::ofstream list(out / "replay.jsonl", std::ios::binary | std::ios::trunc);
  if (!list) throw std::runtime_error("cannot write " + (out / "replay.jsonl").string());

  // Every record of the bag, whoever wrote it: the TIP records (user tip) say what the volume held.
  screening::AuditFilter filter;
  filter.bagId = bagId;
  filter.limit = screening::kMaxPageLimit;
  const std::optional<std::string> user = args.get("--user");
  const protocol::ProtocolLimits limits;
  int frames = 0;
  int mismatches = 0;
  ImageRgba8 image;
  // The threat projected into the volume now (the tip.projected record's payload), and the bag with it projected
  // again, made at the first frame that needs it.
  std::optional<std::string> tipRecord;
  std::unique_ptr<LoadedVolume> withTip;
  std::string tipThreat, tipWhyNot;
  for (;;) {
    const std::vector<screening::AuditRecord> page = store->listAudit(filter);
    for (const screening::AuditRecord& record : page) {
      if (session::tipEntersVolume(record.action)) {
        tipRecord = record.payload;
        withTip.reset();
        tipWhyNot.clear();
        continue;
      }
      if (session::tipLeavesVolume(record.action)) {
        tipRecord.reset();
        withTip.reset();
        continue;
      }
      if (user && record.user != *user) continue;
      std::optional<session::RecordedStill> still;
      try {
        still = session::recordedStill(record, limits);
      } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "unveil: %s\n", e.what());
        ++mismatches;
        continue;
      }
      if (!still) continue;
      if (tipRecord && !withTip && tipWhyNot.empty()) {
        const auto projection = session::projectRecordedTip(volume.volume, *tipRecord, tipWhyNot);
        if (projection) {
          tipThreat = projection->threatName;
          withTip = std::make_unique<LoadedVolume>(volume.id, compositeThreat(volume.volume, *projection, threads));
          backend->addVolume(*withTip);
        }
      }
      nlohmann::json entry{{"seq", record.seq},
                           {"time", screening::formatUtcMs(record.timeMs)},
                           {"user", record.user},
                           {"frameId", still->frameId}};
      ++frames;
      if (tipRecord && !withTip) {
        // The threat cannot be put back: this frame cannot match, and says why.
        ++mismatches;
        entry["recorded"] = still->pixelSha256;
        entry["match"] = false;
        entry["tipUnavailable"] = tipWhyNot;
        list << entry.dump() << '\n';
        std::printf("record %lld (%s, frame %llu): MISMATCH (TIP: %s)\n", static_cast<long long>(record.seq),
                    record.user.c_str(), static_cast<unsigned long long>(still->frameId), tipWhyNot.c_str());
        continue;
      }
      const LoadedVolume& shown = withTip ? *withTip : volume;
      const PreparedFrame frame = prepareFrame(shown.volume, &shown.ranges, session::toRender(still->view));
      backend->render(shown, frame, image);
      const std::string replayed = session::pixelsSha256(image);
      const std::string& recorded = still->pixelSha256;
      const bool match = replayed == recorded;
      mismatches += match ? 0 : 1;
      const std::string name = "frame-" + std::to_string(record.seq) + ".png";
      writeFileBytes(out / name, encodePng(image));
      entry["file"] = name;
      entry["recorded"] = recorded;
      entry["replayed"] = replayed;
      entry["match"] = match;
      if (withTip) entry["tip"] = tipThreat;
      list << entry.dump() << '\n';
      std::printf("record %lld (%s, frame %llu%s): %s\n", static_cast<long long>(record.seq), record.user.c_str(),
                  static_cast<unsigned long long>(still->frameId), withTip ? (", with " + tipThreat).c_str() : "",
                  match ? "match" : "MISMATCH");
    }
    if (static_cast<int>(page.size()) < filter.limit) break;
    filter.afterSeq = page.back().seq;
  }
  list.close();
  if (frames == 0) {
    std::fprintf(stderr, "unveil: the audit trail holds no still frame of bag %lld%s\n", static_cast<long long>(bagId),
                 user ? (" by " + *user).c_str() : "");
    return 1;
  }
  std::printf("%d still frame(s) replayed, %d mismatch(es); %s\n", frames, mismatches, (out / "replay.jsonl").c_str());
  return mismatches == 0 ? 0 : 1;
}

}  // namespace

int runReplayCommand(int argc, char** argv) {
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kReplayHelp, stdout);
      return 0;
    }
  }
  try {
    const CliArgs args(argc, argv, 2,
                       {{"--bag", 1}, {"--user", 1}, {"--out", 1}, {"--state-dir", 1}, {"--store", 1}, {"--threads", 1}},
                       {});
    return replay(args);
  } catch (const UsageError& e) {
    std::fprintf(stderr, "unveil: %s\n\n%s", e.what(), kReplayHelp);
    return 2;
  } catch (const protocol::ProtocolError& e) {
    std::fprintf(stderr, "unveil: a recorded view does not parse: %s: %s\n", e.field().c_str(), e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil: %s\n", e.what());
    return 1;
  }
}

}  // namespace unveil

// Several GPUs in one server: the --gpus list, where volumes become resident, where sessions are placed, and that
// a client bound to a device runs only on that device's workers.
#include <gtest/gtest.h>

#include <atomic>
#include <future>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "render/demo/demo_bag.h"
#include "session/backend_selection.h"
#include "session/render_service.h"

namespace unveil::session {
namespace {

// A device that holds at most `capacity` volumes and renders nothing.
class FakeDeviceBackend final : public RenderBackend {
 public:
  FakeDeviceBackend(std::string domain, int capacity, std::uint64_t freeBytes)
      : domain_(std::move(domain)), capacity_(capacity), freeBytes_(freeBytes) {}
  std::string name() const override { return domain_; }
  void addVolume(const LoadedVolume& volume) override {
    if (resident_.count(&volume)) return;
    if (static_cast<int>(resident_.size()) >= capacity_) throw BackendError(domain_ + " is full");
    resident_.insert(&volume);
  }
  void removeVolume(const LoadedVolume& volume) override { resident_.erase(&volume); }
  std::uint64_t residentBytes(const LoadedVolume& volume) const override {
    return resident_.count(&volume) ? volume.volume.memoryBytes() : 0;
  }
  std::uint64_t freeDeviceBytes() const override { return freeBytes_; }
  RenderStats render(const LoadedVolume&, const PreparedFrame&, ImageRgba8&) override { return {}; }

 private:
  std::string domain_;
  int capacity_;
  std::uint64_t freeBytes_;
  std::set<const LoadedVolume*> resident_;
};

// Two "GPUs": fake:0 with two workers and room for one volume, fake:1 with one worker and room for two.
std::vector<std::unique_ptr<RenderBackend>> twoFakeDevices() {
  std::vector<std::unique_ptr<RenderBackend>> backends;
  backends.push_back(std::make_unique<FakeDeviceBackend>("fake:0", 1, 1000));
  backends.push_back(std::make_unique<FakeDeviceBackend>("fake:1", 2, 5000));
  // A second context of fake:0; the group adds volumes through its first worker only.
  backends.push_back(std::make_unique<FakeDeviceBackend>("fake:0", 1, 1000));
  return backends;
}

struct Probe final : RenderClient {
  std::atomic<int> runs{0};
  std::atomic<int> wrongGroup{0};
  int expectedGroup = 0;
  void runOnWorker(WorkerContext& context) override {
    if (context.groupIndex != expectedGroup) ++wrongGroup;
    ++runs;
  }
};

TEST(DeviceGroups, ChoosesFewestSessionsThenMostFreeMemoryAmongHolders) {
  std::vector<DeviceGroupStatus> groups(3);
  groups[0].sessions = 2;
  groups[1].sessions = 1;
  groups[2].sessions = 1;
  groups[1].freeBytes = 10;
  groups[2].freeBytes = 20;
  EXPECT_EQ(chooseDeviceGroup(groups, {true, true, true}), 2);
  EXPECT_EQ(chooseDeviceGroup(groups, {true, true, false}), 1);
  EXPECT_EQ(chooseDeviceGroup(groups, {true, false, false}), 0);
  EXPECT_EQ(chooseDeviceGroup(groups, {false, false, false}), RenderClient::kAnyGroup);
  groups[2].freeBytes = 10;  // a tie on everything: the lower index
  EXPECT_EQ(chooseDeviceGroup(groups, {true, true, true}), 1);
}

TEST(DeviceGroups, ParsesTheGpuList) {
  EXPECT_EQ(parseGpuList("all", 3), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(parseGpuList("2,0", 3), (std::vector<int>{2, 0}));
  EXPECT_EQ(parseGpuList("1", 2), (std::vector<int>{1}));
  for (const char* bad : {"", "0,", ",1", "a", "-1", "1.5", "0,0", "3", "0 1"}) {
    EXPECT_THROW(parseGpuList(bad, 3), std::invalid_argument) << "'" << bad << "'";
  }
  EXPECT_THROW(parseGpuList("all", 0), std::invalid_argument);
  try {
    parseGpuList("0,7", 2);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("device 7 does not exist (2 CUDA devices present)"), std::string::npos);
  }
  EXPECT_THROW(makeBackends({.backend = "cpu", .workersPerGpu = 0}), std::invalid_argument);
  EXPECT_THROW(makeBackends({.backend = "metal"}), std::invalid_argument);
}

TEST(DeviceGroups, BackendsOfOneDomainFormOneGroup) {
  RenderService service(twoFakeDevices());
  ASSERT_EQ(service.groupCount(), 2u);
  EXPECT_EQ(service.workerCount(), 3u);
  EXPECT_EQ(service.backendName(), "fake:0,fake:1");
  const auto status = service.groupStatus();
  EXPECT_EQ(status[0].workers, 2u);
  EXPECT_EQ(status[1].workers, 1u);
}

TEST(DeviceGroups, VolumesGoWhereTheyFitAndSessionsFollowThem) {
  RenderService service(twoFakeDevices());
  const LoadedVolume first("first", makeDemoBag(16));
  const LoadedVolume second("second", makeDemoBag(16));
  const LoadedVolume third("third", makeDemoBag(16));
  service.addVolume(first);   // both devices
  service.addVolume(second);  // fake:0 is full: fake:1 only
  EXPECT_THROW(service.addVolume(third), BackendError);  // full everywhere
  auto status = service.groupStatus();
  EXPECT_EQ(status[0].volumes, 1u);
  EXPECT_EQ(status[1].volumes, 2u);
  EXPECT_EQ(status[1].residentBytes, first.volume.memoryBytes() + second.volume.memoryBytes());
  EXPECT_EQ(service.residentBytes(first), 2 * first.volume.memoryBytes());

  // Sessions on `first` alternate (fake:1 has more free memory, so it takes the first tie); on `second`, fake:1.
  Probe a, b, c, d;
  EXPECT_EQ(service.bindSession(a, first), 1);
  EXPECT_EQ(service.bindSession(b, first), 0);
  EXPECT_EQ(service.bindSession(c, second), 1);
  EXPECT_EQ(service.bindSession(d, first), 0);
  EXPECT_EQ(service.bindSession(a, first), 1);  // already placed where its volume is: stays
  status = service.groupStatus();
  EXPECT_EQ(status[0].sessions, 2u);
  EXPECT_EQ(status[1].sessions, 2u);
  EXPECT_EQ(service.bindSession(b, second), 1);  // opened a volume its device lacks: moves
  status = service.groupStatus();
  EXPECT_EQ(status[0].sessions, 1u);
  EXPECT_EQ(status[1].sessions, 3u);
  service.releaseSession(b);
  service.releaseSession(b);  // idempotent
  EXPECT_EQ(service.groupStatus()[1].sessions, 2u);

  service.removeVolume(second);
  Probe e;
  EXPECT_THROW(service.bindSession(e, second), BackendError);
  EXPECT_EQ(service.groupStatus()[1].volumes, 1u);
}

TEST(DeviceGroups, BoundClientsRunOnlyOnTheirDevice) {
  RenderService service(twoFakeDevices());
  const LoadedVolume only("only", makeDemoBag(16));
  service.addVolume(only);
  const LoadedVolume second("second", makeDemoBag(16));
  service.addVolume(second);  // fake:1 only
  auto probe = std::make_shared<Probe>();
  probe->expectedGroup = service.bindSession(*probe, second);
  ASSERT_EQ(probe->expectedGroup, 1);
  for (int i = 0; i < 200; ++i) {
    service.schedule(probe);
    if (i % 10 == 0) service.runNow([](WorkerContext&) {});  // keeps the other group's workers awake
  }
  // One-shot jobs for `second` also run on fake:1.
  for (int i = 0; i < 20; ++i) {
    EXPECT_EQ(service.runNow([](WorkerContext& context) { return context.groupIndex; }, &second), 1);
  }
  service.runNow([](WorkerContext&) {}, &second);
  EXPECT_GT(probe->runs.load(), 0);
  EXPECT_EQ(probe->wrongGroup.load(), 0);
}

}  // namespace
}  // namespace unveil::session

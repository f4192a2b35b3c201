// Per-client shares and the volume memory budget: counted per key, given back by their tickets.
#include "session/client_quota.h"

#include <gtest/gtest.h>

#include "session/volume_memory.h"

namespace unveil::session {
namespace {

TEST(ClientQuota, EachClientHoldsAtMostItsShare) {
  ClientQuota quota(2);
  ClientQuota::Ticket a1 = quota.tryTake("a");
  ClientQuota::Ticket a2 = quota.tryTake("a");
  EXPECT_TRUE(a1);
  EXPECT_TRUE(a2);
  EXPECT_FALSE(quota.tryTake("a"));
  EXPECT_EQ(quota.held("a"), 2);
  ClientQuota::Ticket b = quota.tryTake("b");  // another client is not affected
  EXPECT_TRUE(b);
  a1 = ClientQuota::Ticket{};  // given back
  EXPECT_EQ(quota.held("a"), 1);
  EXPECT_TRUE(quota.tryTake("a"));  // taken and given back at once
  EXPECT_EQ(quota.held("a"), 1);
}

TEST(ClientQuota, ZeroMeansNoLimit) {
  ClientQuota quota(0);
  std::vector<ClientQuota::Ticket> held;
  for (int i = 0; i < 100; ++i) held.push_back(quota.tryTake("a"));
  for (const auto& t : held) EXPECT_TRUE(t);
  EXPECT_EQ(quota.held("a"), 100);
}

TEST(ClientQuota, TicketsMayOutliveTheQuota) {
  ClientQuota::Ticket kept;
  {
    ClientQuota quota(1);
    kept = quota.tryTake("a");
  }
  EXPECT_TRUE(kept);
  kept = ClientQuota::Ticket{};  // no use of the freed quota
}

TEST(ClientQuota, SignedInUsersCountByNameOthersByAddress) {
  const Identity alice{"alice", Role::kScreener};
  EXPECT_EQ(clientKey(&alice, "10.0.0.1"), clientKey(&alice, "10.0.0.2"));
  EXPECT_NE(clientKey(nullptr, "10.0.0.1"), clientKey(nullptr, "10.0.0.2"));
  const Identity anonymous = anonymousIdentity();
  EXPECT_NE(clientKey(&anonymous, "10.0.0.1"), clientKey(&anonymous, "10.0.0.2"));
}

TEST(VolumeMemory, ReservationsStayWithinTheCapacity) {
  VolumeMemory memory(1000);
  auto a = memory.tryReserve(600);
  ASSERT_TRUE(a);
  EXPECT_EQ(memory.usedBytes(), 600u);
  EXPECT_FALSE(memory.tryReserve(401));
  auto b = memory.tryReserve(400);
  ASSERT_TRUE(b);
  EXPECT_EQ(memory.availableBytes(), 0u);
  a.reset();
  EXPECT_EQ(memory.usedBytes(), 400u);
  EXPECT_TRUE(memory.tryReserve(600));
  EXPECT_FALSE(memory.tryReserve(std::uint64_t{1} << 62));
}

TEST(VolumeMemory, DefaultIsAShareOfThePhysicalMemory) {
  const std::uint64_t half = defaultVolumeMemoryBytes(0.5), all = defaultVolumeMemoryBytes(1.0);
  EXPECT_GE(half, 256u << 20);
  EXPECT_NEAR(static_cast<double>(all) / static_cast<double>(half), 2.0, 0.01);
}

}  // namespace
}  // namespace unveil::session

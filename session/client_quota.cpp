// Per-client shares: a count per key under one mutex, given back by the tickets.
#include "session/client_quota.h"

namespace unveil::session {

std::string clientKey(const Identity* identity, const std::string& address) {
  if (identity != nullptr && !(*identity == anonymousIdentity())) return "user:" + identity->user;
  return "address:" + address;
}

struct ClientQuota::Ticket::Holder {
  std::shared_ptr<State> state;
  std::string key;
  ~Holder() {
    const std::lock_guard lock(state->mutex);
    const auto it = state->held.find(key);
    if (it != state->held.end() && --it->second <= 0) state->held.erase(it);
  }
};

ClientQuota::Ticket::Ticket() = default;
ClientQuota::Ticket::Ticket(Ticket&&) noexcept = default;
ClientQuota::Ticket& ClientQuota::Ticket::operator=(Ticket&&) noexcept = default;
ClientQuota::Ticket::~Ticket() = default;

ClientQuota::ClientQuota(int perClient) : perClient_(perClient), state_(std::make_shared<State>()) {}

ClientQuota::~ClientQuota() = default;

ClientQuota::Ticket ClientQuota::tryTake(const std::string& key) {
  {
    const std::lock_guard lock(state_->mutex);
    int& count = state_->held[key];
    if (perClient_ > 0 && count >= perClient_) {
      if (count == 0) state_->held.erase(key);
      return Ticket{};
    }
    ++count;
  }
  Ticket ticket;
  ticket.holder_ = std::unique_ptr<Ticket::Holder>(new Ticket::Holder{state_, key});
  return ticket;
}

int ClientQuota::held(const std::string& key) const {
  const std::lock_guard lock(state_->mutex);
  const auto it = state_->held.find(key);
  return it == state_->held.end() ? 0 : it->second;
}

}  // namespace unveil::session

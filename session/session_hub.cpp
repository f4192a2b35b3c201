// Session bookkeeping behind a mutex; callbacks run outside it so that members may remove themselves.
#include "session/session_hub.h"

#include <algorithm>

namespace unveil::session {

bool SessionHub::tryReserve() {
  const std::lock_guard lock(mutex_);
  if (reserved_ >= maxSessions_) return false;
  ++reserved_;
  return true;
}

void SessionHub::attach(const std::shared_ptr<HubMember>& member) {
  const std::lock_guard lock(mutex_);
  members_.push_back(member);
  keys_.push_back(member.get());
}

void SessionHub::release(const HubMember* member) {
  const std::lock_guard lock(mutex_);
  if (reserved_ > 0) --reserved_;
  const auto it = std::find(keys_.begin(), keys_.end(), member);
  if (it == keys_.end()) return;
  const auto index = static_cast<std::size_t>(it - keys_.begin());
  keys_.erase(it);
  members_.erase(members_.begin() + static_cast<std::ptrdiff_t>(index));
}

std::size_t SessionHub::size() const {
  const std::lock_guard lock(mutex_);
  return reserved_;
}

void SessionHub::forEach(const std::function<void(HubMember&)>& fn) {
  std::vector<std::shared_ptr<HubMember>> alive;
  {
    const std::lock_guard lock(mutex_);
    for (const auto& weak : members_) {
      if (auto member = weak.lock()) alive.push_back(std::move(member));
    }
  }
  for (const auto& member : alive) fn(*member);
}

}  // namespace unveil::session

// Per-client shares of a server-wide resource (open sessions, queued REST work), so that one client cannot take
// what all the others need.
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "session/access.h"

namespace unveil::session {

// Who a share is counted for: the signed-in user, or the address for callers who are not (and for the anonymous
// user of --auth none, which every caller is).
std::string clientKey(const Identity* identity, const std::string& address);

class ClientQuota {
 public:
  // A held share, given back when the ticket goes. An empty ticket holds nothing.
  class Ticket {
   public:
    Ticket();
    Ticket(Ticket&&) noexcept;
    Ticket& operator=(Ticket&&) noexcept;
    ~Ticket();
    explicit operator bool() const { return holder_ != nullptr; }

   private:
    friend class ClientQuota;
    struct Holder;
    std::unique_ptr<Holder> holder_;
  };

  // perClient 0: no limit (every take succeeds).
  explicit ClientQuota(int perClient);
  ~ClientQuota();
  ClientQuota(const ClientQuota&) = delete;
  ClientQuota& operator=(const ClientQuota&) = delete;

  // A share for `key`, or an empty ticket when it holds perClient already.
  Ticket tryTake(const std::string& key);
  int held(const std::string& key) const;
  int perClient() const { return perClient_; }

 private:
  struct State {
    std::mutex mutex;
    std::map<std::string, int> held;
  };
  int perClient_;
  // Shared with the tickets, which may outlive the quota during shutdown.
  std::shared_ptr<State> state_;
};

}  // namespace unveil::session

// The open sessions, weakly held: counted against the session limit, told of deleted volumes, ended sign-ins, shutdown.
#pragma once

#include <cstddef>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace unveil::session {

class HubMember {
 public:
  virtual ~HubMember() = default;
  // Both may be called from any thread; members hand the work to their own executor.
  virtual void volumeRemoved(const std::string& volumeId) = 0;
  virtual void shutdown() = 0;
  // The API token with this id was revoked (or changed): a member opened with it closes itself and answers true.
  virtual bool tokenRevoked(const std::string& tokenId) {
    (void)tokenId;
    return false;
  }
  // The browser login with this digest (LoginRef::digest) was ended before its time (signed out, or pushed out by
  // newer logins): a member opened with it closes itself and answers true. One whose login expires closes itself.
  virtual bool loginEnded(const std::string& loginDigest) {
    (void)loginDigest;
    return false;
  }
};

class SessionHub {
 public:
  explicit SessionHub(std::size_t maxSessions) : maxSessions_(maxSessions) {}
  // Takes a slot before the session exists (the upgrade is refused with 503 when none is left).
  bool tryReserve();
  // A reserved slot gets its session; release() gives the slot back (and forgets the member, if attached).
  void attach(const std::shared_ptr<HubMember>& member);
  void release(const HubMember* member);
  // Reserved slots, attached or not.
  std::size_t size() const;
  void forEach(const std::function<void(HubMember&)>& fn);

 private:
  mutable std::mutex mutex_;
  std::size_t maxSessions_;
  std::vector<std::weak_ptr<HubMember>> members_;
  std::vector<const HubMember*> keys_;
  std::size_t reserved_ = 0;
};

}  // namespace unveil::session

// What the screening service's parts share: the server's roles as the store's, a bag's volume id, the store's
// errors as API errors, the records' clock, and the text of untrusted bytes as records keep it.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>

#include "screening/screening_store.h"
#include "screening/types.h"
#include "session/access.h"

namespace unveil::session {

// The one mapping from the server's roles (access.h) to the store's: a screener screens level 1; a supervisor and
// an administrator (the anonymous user without authentication is one) screen levels 1 and 2 and may reject bags;
// automation (scanners, the loader) adds bags and never screens. The store's level2 role is not given by any
// identity of the server.
screening::Role storeRole(Role role);
screening::Actor storeActor(const Identity& identity);

// The volume id a bag's scan is registered under ("bag-17"), and back.
std::string volumeIdOfBag(screening::BagId id);
std::optional<screening::BagId> bagIdOfVolume(std::string_view volumeId);

// The server itself, as the store's records name it: intake from the inbox, rejections of scans that stopped
// loading, the sign-in records of failures.
screening::Actor systemActor();

// The wall clock in milliseconds since the epoch, as the store's records keep time.
screening::TimeMs screeningNowMs();

// The store's error as an ApiError with its HTTP status; the wire code is the store's own name
// (docs/screening-store.md, "Errors").
[[noreturn]] void throwApiError(const screening::StoreError& e);

// The loader's message as a rejected bag keeps it: escaped (it may quote the file's name or its bytes, which the
// store refuses as they are), within the store's bound, cut on a UTF-8 boundary.
std::string rejectReason(const std::string& text);

// Text a client or a file chose (a claimed name, a reason quoting a file's bytes) as an audit record keeps it:
// printable ASCII as it is, every other byte and the backslash as \xHH, cut before the first byte whose text would
// pass maxBytes (never inside an escape), so that any bytes make a valid record of bounded size. Unlike
// protocol::escapeBytes it keeps no UTF-8 (the records stay ASCII) and bounds its own output.
std::string recordedText(std::string_view text, std::size_t maxBytes);

}  // namespace unveil::session

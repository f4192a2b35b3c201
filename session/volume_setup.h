// What a server's start and stop do with volumes that needs the renderer, kept here so that the transport includes
// no render/ header: the generated demo bag, and the one cancellation that every decode shares.
#pragma once

#include <functional>

#include "session/service_limits.h"
#include "session/services.h"

namespace unveil::session {

// Registers the generated demo bag of sizeVoxels a side as "demo-bag" (named "demo bag" when the generator leaves it
// unnamed); nothing when sizeVoxels is 0 or less.
void registerDemoBag(Services& services, int sizeVoxels);

// Gives every decode started with these limits one cancellation and returns what cancels it, at once and for good:
// a server's stop kills a decode in progress (a 2 GiB scan takes half a minute) rather than wait for it.
std::function<void()> shareDecodeCancellation(ServiceLimits& limits);

}  // namespace unveil::session

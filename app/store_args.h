// The screening store that a command names with --state-dir DIR or --store SPEC, opened as it is.
#pragma once

#include <memory>

#include "app/cli_args.h"
#include "screening/screening_store.h"

namespace unveil {

// --store SPEC, else DIR/screening.db of --state-dir (default: the server's state folder). Never created, never
// migrated: the commands read what the server wrote. Throws UsageError for both options, StoreError otherwise.
std::unique_ptr<screening::ScreeningStore> openStoreFromArgs(const CliArgs& args);

}  // namespace unveil

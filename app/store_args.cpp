// Opening the screening store named on a command line, for the audit and replay commands.
#include "app/store_args.h"

#include <filesystem>
#include <string>

#include "screening/store_factory.h"

namespace unveil {

std::unique_ptr<screening::ScreeningStore> openStoreFromArgs(const CliArgs& args) {
  if (args.has("--state-dir") && args.has("--store")) throw UsageError("give --state-dir or --store, not both");
  std::string spec;
  if (const auto store = args.get("--store")) {
    spec = *store;
  } else {
    const std::filesystem::path dir =
        args.get("--state-dir") ? std::filesystem::path(*args.get("--state-dir")) : screening::defaultStateDir();
    spec = screening::sqliteSpecForStateDir(dir);
  }
  screening::StoreOptions options;
  options.createIfMissing = false;
  options.migrate = false;
  options.poolSize = 1;
  return screening::openStore(spec, options);
}

}  // namespace unveil

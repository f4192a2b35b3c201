// The unveil command-line tool: dispatches to its subcommands.
#include <cstdio>
#include <string>

#include "app/commands.h"

namespace {
constexpr const char* kUsage = R"(usage: unveil COMMAND [options]

commands:
  render       render one frame of a volume to PNG or JPEG
  pick         print what a double-click at a pixel selects, and the lens it would open
  serve        run the HTTP + WebSocket server
  rasterize    turn trajectory or streamline files into a density volume (NRRD)
  streamlines  trace streamlines through a VTK vector field, as CSV for rasterize
  scenario     build a ready scenario volume (baggage, streamlines, aircraft) into a cache folder
  pack         build a luggage volume from scanned items, clutter and a hidden threat (NRRD)
  tip          threat image projection: the threat library, pictures, a threat projected into a bag
  assist       threat-like candidates found in a calibrated bag, and the score's weights fitted on bags
  health       ask a running server for /api/v1/health (exit 0 when it is ok)
  token        make API tokens for `serve --auth tokens`, list who holds them
  audit        verify the screening store's audit chain and tables, print its head, export its records
  decode       load one volume file under resource limits for the server (serve starts it)
  replay       render a bag's recorded still frames again and compare their pixel hashes
  help         this text

`unveil COMMAND --help` documents each command.
)";
}  // namespace

int main(int argc, char** argv) {
  const std::string command = argc > 1 ? argv[1] : "help";
  if (command == "render") return unveil::runRenderCommand(argc, argv);
  if (command == "pick") return unveil::runPickCommand(argc, argv);
  if (command == "rasterize") return unveil::runRasterizeCommand(argc, argv);
  if (command == "streamlines") return unveil::runStreamlinesCommand(argc, argv);
  if (command == "scenario") return unveil::runScenarioCommand(argc, argv);
  if (command == "pack") return unveil::runPackCommand(argc, argv);
  if (command == "tip") return unveil::runTipCommand(argc, argv);
  if (command == "assist") return unveil::runAssistCommand(argc, argv);
  if (command == "health") return unveil::runHealthCommand(argc, argv);
  if (command == "token") return unveil::runTokenCommand(argc, argv);
  if (command == "audit") return unveil::runAuditCommand(argc, argv);
  if (command == "decode") return unveil::runDecodeCommand(argc, argv);
  if (command == "replay") return unveil::runReplayCommand(argc, argv);
#if defined(UNVEIL_HAVE_SERVER)
  if (command == "serve") return unveil::runServeCommand(argc, argv);
#else
  if (command == "serve") {
    std::fputs("unveil: this build has no server (configured with -DUNVEIL_BUILD_SERVER=OFF)\n", stderr);
    return 2;
  }
#endif
  if (command == "help" || command == "--help" || command == "-h") {
    std::fputs(kUsage, stdout);
    return 0;
  }
  std::fprintf(stderr, "unveil: unknown command '%s'\n\n%s", command.c_str(), kUsage);
  return 2;
}

// The unveil subcommands; each returns the process exit code.
#pragma once

namespace unveil {

int runRenderCommand(int argc, char** argv);
int runPickCommand(int argc, char** argv);
int runServeCommand(int argc, char** argv);
int runRasterizeCommand(int argc, char** argv);
int runStreamlinesCommand(int argc, char** argv);
int runScenarioCommand(int argc, char** argv);
int runPackCommand(int argc, char** argv);
int runHealthCommand(int argc, char** argv);
int runTokenCommand(int argc, char** argv);
int runAuditCommand(int argc, char** argv);
int runReplayCommand(int argc, char** argv);
int runTipCommand(int argc, char** argv);
int runDecodeCommand(int argc, char** argv);
int runAssistCommand(int argc, char** argv);

}  // namespace unveil

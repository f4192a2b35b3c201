// Log setup for the server: human-readable text, or one JSON object per line for log collectors.
#pragma once

#include <memory>
#include <string>

namespace spdlog {
class formatter;
}

namespace unveil::server {

enum class LogFormat { kText, kJson };

// Replaces spdlog's default logger (stderr). level: "trace", "debug", "info", "warn", "error", "off".
void setupLogging(LogFormat format, const std::string& level = "info");

// The formatter setupLogging gives the logger. Both formats escape each message as protocol::escapeLogText does
// (control characters, invalid UTF-8, line separators), so that every message is one line of printable UTF-8
// whatever it quotes, and reads the same in either format.
std::unique_ptr<spdlog::formatter> makeLogFormatter(LogFormat format);

}  // namespace unveil::server

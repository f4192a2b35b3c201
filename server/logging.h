// Log setup for the server: human-readable text, or one JSON object per line for log collectors.
#pragma once

#include <string>

namespace unveil::server {

enum class LogFormat { kText, kJson };

// Replaces spdlog's default logger (stderr). level: "trace", "debug", "info", "warn", "error", "off".
void setupLogging(LogFormat format, const std::string& level = "info");

}  // namespace unveil::server

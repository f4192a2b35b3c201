// spdlog configuration: each message escaped (protocol/text_escape.h), then written as text or as one JSON line.
#include "server/logging.h"

#include <chrono>
#include <ctime>
#include <memory>

#include <nlohmann/json.hpp>
#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "protocol/text_escape.h"

namespace unveil::server {

namespace {

constexpr const char* kTextPattern = "%Y-%m-%d %H:%M:%S.%e %^%l%$ %v";

std::string escapedPayload(const spdlog::details::log_msg& msg) {
  return protocol::escapeLogText(std::string_view(msg.payload.data(), msg.payload.size()));
}

class TextLineFormatter final : public spdlog::formatter {
 public:
  TextLineFormatter() : pattern_(std::make_unique<spdlog::pattern_formatter>(kTextPattern)) {}
  void format(const spdlog::details::log_msg& msg, spdlog::memory_buf_t& dest) override {
    const std::string text = escapedPayload(msg);
    spdlog::details::log_msg escaped = msg;
    escaped.payload = spdlog::string_view_t(text.data(), text.size());
    pattern_->format(escaped, dest);
    // The colour sink reads where the level's colour goes from the message it passed in.
    msg.color_range_start = escaped.color_range_start;
    msg.color_range_end = escaped.color_range_end;
  }
  std::unique_ptr<spdlog::formatter> clone() const override { return std::make_unique<TextLineFormatter>(); }

 private:
  std::unique_ptr<spdlog::pattern_formatter> pattern_;
};

class JsonLineFormatter final : public spdlog::formatter {
 public:
  void format(const spdlog::details::log_msg& msg, spdlog::memory_buf_t& dest) override {
    using namespace std::chrono;
    const auto millis = duration_cast<milliseconds>(msg.time.time_since_epoch()).count();
    const std::time_t seconds = static_cast<std::time_t>(millis / 1000);
    std::tm utc{};
    gmtime_r(&seconds, &utc);
    char stamp[40];
    const std::size_t n = std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%S", &utc);
    std::snprintf(stamp + n, sizeof stamp - n, ".%03dZ", static_cast<int>(millis % 1000));
    const auto level = spdlog::level::to_string_view(msg.level);
    // Escaped before nlohmann sees it: the message is valid UTF-8 without control characters, and a collector
    // that decodes the field gets the same line the text format shows.
    nlohmann::json line{{"time", stamp},
                        {"level", std::string(level.data(), level.size())},
                        {"thread", msg.thread_id},
                        {"message", escapedPayload(msg)}};
    const std::string text = line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
    dest.append(text.data(), text.data() + text.size());
  }
  std::unique_ptr<spdlog::formatter> clone() const override { return std::make_unique<JsonLineFormatter>(); }
};

}  // namespace

std::unique_ptr<spdlog::formatter> makeLogFormatter(LogFormat format) {
  if (format == LogFormat::kJson) return std::make_unique<JsonLineFormatter>();
  return std::make_unique<TextLineFormatter>();
}

void setupLogging(LogFormat format, const std::string& level) {
  auto logger = std::make_shared<spdlog::logger>("unveil", std::make_shared<spdlog::sinks::stderr_color_sink_mt>());
  logger->set_formatter(makeLogFormatter(format));
  logger->set_level(spdlog::level::from_str(level));
  logger->flush_on(spdlog::level::warn);
  spdlog::set_default_logger(std::move(logger));
}

}  // namespace unveil::server

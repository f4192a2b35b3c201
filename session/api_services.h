// What the REST router needs from the rest of the server; an interface so that routing stays a pure function.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "protocol/errors.h"
#include "protocol/rest_messages.h"
#include "render/backend.h"
#include "session/service_limits.h"

namespace unveil::session {

struct Identity;

// A failure with its HTTP status; the body is the protocol's error object.
class ApiError : public std::runtime_error {
 public:
  ApiError(int status, std::string_view code, const std::string& message, std::string field = {})
      : std::runtime_error(message), status_(status), error_(code, message, std::move(field)) {}
  ApiError(int status, protocol::ProtocolError error)
      : std::runtime_error(error.what()), status_(status), error_(std::move(error)) {}
  int status() const { return status_; }
  const protocol::ProtocolError& error() const { return error_; }

 private:
  int status_;
  protocol::ProtocolError error_;
};

// What a REST call's work may learn of its caller while it runs.
struct CallContext {
  // True once the client has closed its connection: work for it is stopped (checked between render bands).
  std::function<bool()> clientGone;
  // Who calls: volumes it may not see (a bag held by another screener) are unknown to it. Null: the server itself.
  const Identity* caller = nullptr;
};

// Every call may throw ApiError; the JSON results are the response bodies PROTOCOL.md section 4 documents.
class ApiServices {
 public:
  virtual ~ApiServices() = default;
  virtual const ServiceLimits& limits() const = 0;
  virtual nlohmann::json health() = 0;
  virtual nlohmann::json listVolumes(const CallContext& call) = 0;
  virtual nlohmann::json volumeDetails(const std::string& id, const CallContext& call) = 0;
  virtual nlohmann::json loadVolume(const protocol::VolumeLoadRequest& request) = 0;
  // format: a name of the upload format table ("nrrd", "vdb", ...); the bytes are the file's content.
  virtual nlohmann::json uploadVolume(std::string_view bytes, const std::string& format,
                                      const std::optional<std::string>& id) = 0;
  virtual void deleteVolume(const std::string& id) = 0;
  virtual EncodedImage render(const protocol::RenderRequest& request, const CallContext& call) = 0;
  virtual nlohmann::json pick(const protocol::PickRequest& request, const CallContext& call) = 0;
  virtual std::string metricsText() = 0;
};

}  // namespace unveil::session

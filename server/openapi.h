// The OpenAPI 3.0 description of the REST API, served at /api/v1/openapi.json: the schemas, and the operations of
// the route table (server/router.h) with the builders the routes describe themselves with.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace unveil::server {

// Built once from apiRoutes(); a test validates it with an OpenAPI validator.
const nlohmann::json& openApiDocument();

namespace openapi {
// {"$ref": "#/components/schemas/NAME"}
nlohmann::json ref(const char* schemaName);
// A response with a JSON body of `schema`.
nlohmann::json jsonOk(const char* description, const nlohmann::json& schema);
// A response with the protocol's error body.
nlohmann::json errorResponse(const char* description);
// A required JSON request body of `schema`.
nlohmann::json jsonBody(const nlohmann::json& schema);
// The {id} path parameter of the volume routes.
nlohmann::json idParameter();
nlohmann::json vec3Schema();

// A string of one of `names`: the enumerations of protocol/screening_vocabulary.h, so that the document lists what
// the parsers take.
template <std::size_t N>
nlohmann::json enumSchema(const std::array<std::string_view, N>& names) {
  nlohmann::json values = nlohmann::json::array();
  for (const std::string_view name : names) values.push_back(std::string(name));
  return nlohmann::json{{"type", "string"}, {"enum", std::move(values)}};
}
// A lease token as requests carry it: 1 to protocol::kMaxLeaseTokenBytes.
nlohmann::json leaseTokenSchema();
}  // namespace openapi

}  // namespace unveil::server

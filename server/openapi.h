// The OpenAPI 3 description of the REST API, served at /api/v1/openapi.json.
#pragma once

#include <nlohmann/json.hpp>

namespace unveil::server {

// Built once; a test checks that its paths and methods are exactly the router's.
const nlohmann::json& openApiDocument();

}  // namespace unveil::server

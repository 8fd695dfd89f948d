// The OpenAPI 3.1 document, generated from the router's table: every route is documented by construction,
// and tests serve every documented path to prove the converse. The bodies' schemas are the components of
// api/openapi/components.json, compiled in; tests/openapi/ validates fleetd's real answers against them.
#pragma once

#include <fleetd/api/router.hpp>

#include <nlohmann/json.hpp>

#include <string>
#include <string_view>

namespace fleetd::api {

/// api/openapi/components.json as compiled in: {"securitySchemes", "schemas"}.
[[nodiscard]] std::string_view openapi_components_text();

[[nodiscard]] nlohmann::json openapi_document(const Router& router, const std::string& title,
                                              const std::string& version);

}  // namespace fleetd::api

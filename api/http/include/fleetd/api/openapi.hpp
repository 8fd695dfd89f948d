// The OpenAPI 3.0 document, generated from the router's table: every route is documented by construction,
// and tests serve every documented path to prove the converse.
#pragma once

#include <fleetd/api/router.hpp>

#include <nlohmann/json.hpp>

#include <string>

namespace fleetd::api {

[[nodiscard]] nlohmann::json openapi_document(const Router& router, const std::string& title, const std::string& version);

}  // namespace fleetd::api

// fleetd's REST API over the kernel: the route table (each route with its documentation, from which the
// OpenAPI document is generated), the two WebSocket routes, and the token routes. This is where the fleet's
// typed results become JSON and HTTP statuses (a core::DomainError's kind is mapped by the router): the
// kernel in server/ knows neither.
#pragma once

namespace fleetd::api {
class Router;
class Metrics;
}  // namespace fleetd::api

namespace fleetd::server {
class Fleet;
class TokenRegistry;
}  // namespace fleetd::server

namespace fleetd::rest {

/// The REST and WebSocket routes of fleetd over a Fleet.
void add_routes(api::Router& router, server::Fleet& fleet, api::Metrics& metrics);
/// /api/v1/tokens over the daemon's token registry (only with auth on).
void add_token_routes(api::Router& router, server::TokenRegistry& tokens);

}  // namespace fleetd::rest

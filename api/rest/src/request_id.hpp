// A route's handler run with a fresh request id: in the X-Request-Id header of its answer, errors included,
// and in the log lines written while it runs (defined in routes.cpp; the token routes use it too).
#pragma once

#include <fleetd/api/router.hpp>

namespace fleetd::rest {

api::Handler with_request_id(api::Handler h);
api::AsyncHandler with_request_id(api::AsyncHandler h);

}  // namespace fleetd::rest

# redocly lint of fleetd's OpenAPI document (check.mjs): the recommended rules, with these changes.
extends:
  - recommended
rules:
  # The two WebSocket routes (/ws/robots/{robot_id}, /ws/events) answer 101 Switching Protocols on success:
  # OpenAPI has no 2XX for an upgrade, and inventing one would be a lie about the wire.
  operation-2xx-response: off

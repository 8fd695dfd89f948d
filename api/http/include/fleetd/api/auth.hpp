// Who may do what (docs/security.md): bearer tokens with a role, stored as HMAC-SHA256 of the token under a
// server secret (never the token itself), compared in constant time. A robot token is bound to one robot id.
#pragma once

#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace fleetd::api {

/// viewer < operator < admin; a robot token is of its own kind: it opens its robot's session and nothing else.
enum class Role { viewer, operator_, admin, robot };
[[nodiscard]] std::string_view to_string(Role r);
[[nodiscard]] std::optional<Role> role_from_string(std::string_view s);
/// `have` may do what needs `need` (robot tokens satisfy only `robot`).
[[nodiscard]] bool role_covers(Role have, Role need);

struct TokenRecord {
  std::string name;  // unique label ("ops-console", "robot1")
  Role role = Role::viewer;
  std::string robot;  // Role::robot: the robot id it is bound to
  std::string hash;   // lower-case hex HMAC-SHA256(secret, token)
};

struct Principal {
  std::string name;
  Role role = Role::viewer;
  std::string robot;
};

class TokenStore {
 public:
  explicit TokenStore(std::string secret);
  /// hex HMAC-SHA256(secret, token)
  [[nodiscard]] std::string hash(std::string_view token) const;
  /// The principal whose token this is; every record is compared, each in constant time.
  [[nodiscard]] std::optional<Principal> authenticate(std::string_view token) const;
  /// Adds or replaces the record of that name.
  void put(TokenRecord r);
  bool remove(const std::string& name);
  [[nodiscard]] std::vector<TokenRecord> records() const;
  [[nodiscard]] bool empty() const;
  /// A fresh random token for (name, role, robot); its hash is stored, the token is returned once.
  std::string issue(const std::string& name, Role role, const std::string& robot = {});
  /// 32 random bytes from OpenSSL's CSPRNG, hex.
  [[nodiscard]] static std::string random_hex(std::size_t bytes = 32);

 private:
  std::string secret_;
  mutable std::mutex mu_;
  std::vector<TokenRecord> records_;
};

/// The token of an "Authorization: Bearer <token>" header, empty if there is none.
[[nodiscard]] std::string_view bearer_token(std::string_view authorization);

}  // namespace fleetd::api

// The tokens file (docs/security.md): the HMAC secret and one hash per token, never a token itself; written
// atomically with mode 0600. fleetd loads it at start; the admin routes /api/v1/tokens change it.
#pragma once

#include <fleetd/api/auth.hpp>
#include <fleetd/api/router.hpp>

#include <memory>
#include <string>

namespace fleetd::server {

class TokenRegistry {
 public:
  /// Loads `path`, or creates it with a fresh random secret; a non-empty `secret` replaces the file's (then
  /// the hashes in the file must have been made with it). Throws std::runtime_error naming the file.
  TokenRegistry(std::string path, const std::string& secret);
  [[nodiscard]] const api::TokenStore& store() const { return *store_; }
  [[nodiscard]] const std::string& path() const { return path_; }
  /// Issues a token and saves the file; returns the token (shown once).
  std::string issue(const std::string& name, api::Role role, const std::string& robot);
  bool revoke(const std::string& name);
  /// No tokens yet: issues an "admin" token and writes it to `path` + ".admin-token" (mode 0600). Returns
  /// that file's path, empty if there were tokens already.
  std::string bootstrap();

 private:
  void save() const;
  std::string path_, secret_;
  bool secret_in_file_ = true;
  std::unique_ptr<api::TokenStore> store_;
};

/// GET/POST /api/v1/tokens, DELETE /api/v1/tokens/{name} (admin only: Router::needed_role).

}  // namespace fleetd::server

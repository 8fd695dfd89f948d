#include <fleetd/api/auth.hpp>

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/hmac.h>
#include <openssl/rand.h>

#include <algorithm>
#include <stdexcept>

namespace fleetd::api {

std::string_view to_string(Role r) {
  switch (r) {
    case Role::viewer: return "viewer";
    case Role::operator_: return "operator";
    case Role::admin: return "admin";
    case Role::robot: return "robot";
  }
  return "viewer";
}

std::optional<Role> role_from_string(std::string_view s) {
  for (auto r : {Role::viewer, Role::operator_, Role::admin, Role::robot})
    if (to_string(r) == s) return r;
  return std::nullopt;
}

bool role_covers(Role have, Role need) {
  if (have == Role::robot || need == Role::robot) return have == need;
  return static_cast<int>(have) >= static_cast<int>(need);
}

namespace {
std::string hex(const unsigned char* p, std::size_t n) {
  static const char* digits = "0123456789abcdef";
  std::string out(2 * n, '0');
  for (std::size_t i = 0; i < n; ++i) {
    out[2 * i] = digits[p[i] >> 4];
    out[2 * i + 1] = digits[p[i] & 15];
  }
  return out;
}
}  // namespace

TokenStore::TokenStore(std::string secret) : secret_(std::move(secret)) {
  if (secret_.size() < 16) throw std::invalid_argument("the token secret must have at least 16 bytes");
}

std::string TokenStore::hash(std::string_view token) const {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  if (!HMAC(EVP_sha256(), secret_.data(), static_cast<int>(secret_.size()),
            reinterpret_cast<const unsigned char*>(token.data()), token.size(), md, &len))
    throw std::runtime_error("HMAC-SHA256 failed");
  return hex(md, len);
}

std::optional<Principal> TokenStore::authenticate(std::string_view token) const {
  if (token.empty()) return std::nullopt;
  const auto h = hash(token);
  std::lock_guard lk(mu_);
  std::optional<Principal> found;
  for (const auto& r : records_) {
    // every record is compared (no early exit), each comparison in constant time
    const bool same = r.hash.size() == h.size() && CRYPTO_memcmp(r.hash.data(), h.data(), h.size()) == 0;
    if (same && !found) found = Principal{r.name, r.role, r.robot};
  }
  return found;
}

void TokenStore::put(TokenRecord r) {
  std::lock_guard lk(mu_);
  auto it = std::find_if(records_.begin(), records_.end(), [&](const auto& x) { return x.name == r.name; });
  if (it != records_.end()) {
    *it = std::move(r);
  } else {
    records_.push_back(std::move(r));
  }
}

bool TokenStore::remove(const std::string& name) {
  std::lock_guard lk(mu_);
  auto it = std::find_if(records_.begin(), records_.end(), [&](const auto& x) { return x.name == name; });
  if (it == records_.end()) return false;
  records_.erase(it);
  return true;
}

std::vector<TokenRecord> TokenStore::records() const {
  std::lock_guard lk(mu_);
  return records_;
}

bool TokenStore::empty() const {
  std::lock_guard lk(mu_);
  return records_.empty();
}

std::string TokenStore::issue(const std::string& name, Role role, const std::string& robot) {
  auto token = random_hex();
  put({name, role, robot, hash(token)});
  return token;
}

std::string TokenStore::random_hex(std::size_t bytes) {
  std::vector<unsigned char> buf(bytes);
  if (RAND_bytes(buf.data(), static_cast<int>(buf.size())) != 1)
    throw std::runtime_error("no random bytes from OpenSSL");
  return hex(buf.data(), buf.size());
}

std::string_view bearer_token(std::string_view authorization) {
  constexpr std::string_view scheme = "Bearer ";
  if (authorization.size() <= scheme.size()) return {};
  for (std::size_t i = 0; i < scheme.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(authorization[i])) !=
        std::tolower(static_cast<unsigned char>(scheme[i])))
      return {};
  auto t = authorization.substr(scheme.size());
  while (!t.empty() && t.front() == ' ') t.remove_prefix(1);
  while (!t.empty() && t.back() == ' ') t.remove_suffix(1);
  return t;
}

}  // namespace fleetd::api

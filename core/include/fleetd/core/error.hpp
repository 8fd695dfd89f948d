// The errors the domain reports to whoever called it: what kind of failure (the caller's input, a name that
// does not exist, a state that forbids it now, a service that cannot take it), a stable machine-readable
// code, the field it is about, and a sentence. The API layer maps the kind to a transport status (HTTP in
// api/http); nothing below it knows HTTP.
#pragma once

#include <stdexcept>
#include <string>
#include <string_view>

namespace fleetd::core {

enum class ErrorKind {
  bad_input,    // the request itself is wrong (a field, a value, a reference)
  not_found,    // it names something that does not exist
  conflict,     // the state forbids it now (a plan executes, an id is taken, the mission is finished)
  unavailable,  // the service cannot take it now (shutting down, storage failed)
  internal,     // a bug or an unexpected failure: its text is logged, not shown
};
[[nodiscard]] std::string_view to_string(ErrorKind k);

class DomainError : public std::runtime_error {
 public:
  DomainError(ErrorKind kind, std::string code, const std::string& message, std::string field = {})
      : std::runtime_error(message), kind_(kind), code_(std::move(code)), field_(std::move(field)) {}
  [[nodiscard]] ErrorKind kind() const { return kind_; }
  [[nodiscard]] const std::string& code() const { return code_; }
  [[nodiscard]] const std::string& field() const { return field_; }

 private:
  ErrorKind kind_;
  std::string code_;
  std::string field_;
};

}  // namespace fleetd::core

// The error every Store backend throws: what went wrong in terms a caller can act on, without naming the
// backend. A backend may derive its own type (SQLite's carries the result code) but callers catch this one.
#pragma once

#include <stdexcept>
#include <string>

namespace fleetd::storage {

class StoreError : public std::runtime_error {
 public:
  enum class Kind {
    constraint,  // a UNIQUE, PRIMARY KEY, FOREIGN KEY, CHECK or NOT NULL rule refused the change: the input
    busy,        // another writer held the database for longer than the busy timeout
    other,       // anything else (I/O, a full disk, a corrupt file, a bug)
  };
  StoreError(Kind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  [[nodiscard]] Kind kind() const { return kind_; }
  [[nodiscard]] bool is_constraint() const { return kind_ == Kind::constraint; }
  [[nodiscard]] bool is_busy() const { return kind_ == Kind::busy; }

 private:
  Kind kind_;
};

}  // namespace fleetd::storage

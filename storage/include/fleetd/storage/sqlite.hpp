// A thin RAII layer over the SQLite C API, after SQLiteCpp: the connection and each prepared statement are
// owned by a unique_ptr whose deleter closes/finalizes, copies are deleted and moves allowed, a Transaction
// begins in its constructor and rolls back in its destructor unless committed. Every failure is a
// storage::Error carrying SQLite's message and result code.
//
// sqlite3.h stays out of this header (the handles are forward-declared) so users of fleetd_storage do not
// compile against SQLite.
#pragma once

#include <fleetd/storage/error.hpp>

#include <concepts>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>

struct sqlite3;
struct sqlite3_stmt;

namespace fleetd::storage {

/// A failed SQLite call: what we were doing, SQLite's own message, and its (extended) result code. Callers
/// outside storage catch the backend-neutral StoreError it derives from.
class Error : public StoreError {
 public:
  Error(int extended_code, const std::string& message)
      : StoreError(kind_of(extended_code), message), extended_code_(extended_code) {}
  /// The primary result code (SQLITE_CONSTRAINT, SQLITE_BUSY, ...); 0 for errors raised by fleetd itself.
  [[nodiscard]] int code() const { return extended_code_ & 0xff; }
  /// The extended result code (SQLITE_CONSTRAINT_FOREIGNKEY, ...).
  [[nodiscard]] int extended_code() const { return extended_code_; }

 private:
  static Kind kind_of(int extended_code);
  int extended_code_;
};

/// What a committed transaction survives. Both use WAL; they differ in when SQLite calls fsync.
enum class Durability {
  /// synchronous=NORMAL: the WAL is written (not fsynced) at commit. A committed transaction survives a
  /// crash or `kill -9` of the process (the data is in the OS page cache), but the last transactions may be
  /// lost on power loss or an OS crash. The database is never corrupted either way.
  process_crash,
  /// synchronous=FULL: the WAL is fsynced at every commit, so a committed transaction also survives power
  /// loss. Costs one fsync (~0.1-5 ms on SSDs) per commit.
  power_loss,
};

struct DatabaseOptions {
  Durability durability = Durability::power_loss;
  /// How long a write waits for another connection's lock before failing with SQLITE_BUSY.
  int busy_timeout_ms = 5000;
  /// Page size of a database this connection creates (an existing file keeps its own). fleetd's writes are
  /// small rows (a mission, an event, an action's state) and each commit writes every page it touched to
  /// the WAL whole, so 1 KiB pages write and checksum a quarter of what SQLite's default 4 KiB do
  /// (docs/storage.md).
  int page_size = 1024;
};

class Statement;

namespace detail {
/// Finalizes a statement, or, for one of a Database's cached statements, resets it and hands it back.
struct StatementFinalizer {
  bool* in_use = nullptr;  // set for a cached statement
  void operator()(sqlite3_stmt* stmt) const noexcept;
};
}  // namespace detail

/// One SQLite connection, opened in WAL mode with foreign_keys=ON, busy_timeout and the chosen synchronous
/// level. Thread-safety: a Database (and every Statement prepared on it) is used by one thread at a time;
/// callers either give each thread its own connection or serialize access (SqliteStore holds a mutex).
/// SQLite itself is built serialized on Debian, so misuse does not corrupt memory, but interleaved
/// transactions from two threads on one connection would mix.
class Database {
 public:
  /// Opens (creating if needed) `path`, or a private in-memory database for ":memory:".
  explicit Database(const std::string& path, const DatabaseOptions& options = {});
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;
  Database(Database&&) noexcept = default;
  Database& operator=(Database&&) noexcept = default;
  ~Database() = default;

  /// Runs one or more SQL statements that return no rows we need (DDL, PRAGMA writes).
  void exec(std::string_view sql);
  [[nodiscard]] Statement prepare(std::string_view sql);
  /// The statement for `sql` from this connection's cache, prepared the first time it is asked for; it goes
  /// back to the cache (reset, bindings cleared) when the Statement is destroyed. For the fixed SQL of hot
  /// paths: parsing a statement costs more than running a one-row INSERT. A second use of the same SQL while
  /// the first is still alive gets a private statement, so nesting is safe. The Statement must not outlive
  /// its Database.
  [[nodiscard]] Statement cached(std::string_view sql);

  [[nodiscard]] std::int64_t last_insert_rowid() const;
  /// Rows changed by the last INSERT/UPDATE/DELETE on this connection.
  [[nodiscard]] std::int64_t changes() const;
  /// The journal mode SQLite reports ("wal" for files, "memory" for ":memory:").
  [[nodiscard]] std::string journal_mode();
  [[nodiscard]] const std::string& path() const { return path_; }
  [[nodiscard]] sqlite3* handle() const { return db_.get(); }

 private:
  struct Closer {
    void operator()(sqlite3* db) const noexcept;
  };
  struct CacheEntry {
    std::unique_ptr<sqlite3_stmt, detail::StatementFinalizer> stmt;
    bool in_use = false;
  };
  std::unique_ptr<sqlite3, Closer> db_;
  std::string path_;
  // after db_, so the statements are finalized before the connection closes; entries never move
  std::unordered_map<std::string, std::unique_ptr<CacheEntry>> cache_;
};

/// A prepared statement. Parameters are numbered from 1 (SQLite's convention) or named (":id").
/// Text is always bound with SQLITE_TRANSIENT (SQLite copies it), so binding a temporary std::string or a
/// string_view into a buffer that dies before step() is safe; the copy costs nothing that matters at our
/// row sizes, and it removes a class of use-after-free bugs that SQLiteCpp can only partly prevent with
/// deleted overloads. Columns are numbered from 0. Thread-safety: as its Database.
class Statement {
 public:
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  Statement(Statement&&) noexcept = default;
  Statement& operator=(Statement&&) noexcept = default;
  ~Statement() = default;

  // ---- binding (by 1-based index or by name); every integral type goes in as int64, bool as 0/1
  template <std::integral T>
  Statement& bind(int index, T value) {
    return bind_int64(index, static_cast<std::int64_t>(value));
  }
  Statement& bind(int index, double value);
  Statement& bind(int index, std::string_view text);
  Statement& bind(int index, const char* text) {
    return text ? bind(index, std::string_view(text)) : bind(index, nullptr);
  }
  Statement& bind(int index, std::nullptr_t);
  template <class T>
  Statement& bind(int index, const std::optional<T>& value) {
    return value ? bind(index, *value) : bind(index, nullptr);
  }
  template <class T>
  Statement& bind(const char* name, const T& value) {
    return bind(index_of(name), value);
  }
  /// Empty text becomes NULL: fleetd's specs use "" for "none", the schema uses NULL (so FKs accept it).
  Statement& bind_text_or_null(int index, std::string_view text);
  Statement& bind_text_or_null(const char* name, std::string_view text) {
    return bind_text_or_null(index_of(name), text);
  }

  // ---- running
  /// Advances to the next row: true while a row is available, false when done. Throws Error on failure.
  bool step();
  /// Runs a statement that returns no rows to completion; returns the rows it changed.
  std::int64_t run();
  /// Makes the statement ready to run again, with its bindings cleared.
  void reset();

  // ---- reading the current row (0-based columns)
  [[nodiscard]] bool is_null(int column) const;
  [[nodiscard]] std::int64_t int64(int column) const;
  [[nodiscard]] double real(int column) const;
  /// The column as text; "" for NULL.
  [[nodiscard]] std::string text(int column) const;
  [[nodiscard]] std::optional<std::string> optional_text(int column) const;
  [[nodiscard]] std::optional<std::int64_t> optional_int64(int column) const;
  [[nodiscard]] int column_count() const;

  [[nodiscard]] std::string sql() const;

 private:
  friend class Database;
  using Finalizer = detail::StatementFinalizer;
  explicit Statement(sqlite3_stmt* stmt) : stmt_(stmt) {}
  Statement(sqlite3_stmt* stmt, Finalizer f) : stmt_(stmt, f) {}
  Statement& bind_int64(int index, std::int64_t value);
  [[nodiscard]] int index_of(const char* name) const;
  [[noreturn]] void fail(int rc, std::string_view what) const;

  std::unique_ptr<sqlite3_stmt, Finalizer> stmt_;
};

enum class TransactionMode {
  /// BEGIN IMMEDIATE: takes the write lock up front, so two writers never deadlock on a read-to-write upgrade.
  immediate,
  /// BEGIN (deferred): for reads that need one consistent snapshot; in WAL it does not block the writer.
  deferred,
};

/// BEGIN IMMEDIATE (or deferred, for read snapshots) in the constructor, ROLLBACK in the destructor unless
/// commit() succeeded. The destructor never throws. A failed commit() (e.g. a deferred constraint) throws
/// and leaves the rollback to the destructor.
/// Inside a transaction that is already open on the connection (a Store batch), it is a SAVEPOINT instead:
/// commit() releases it into the outer transaction, which makes it durable when it commits; a rollback undoes
/// only this one's changes.
/// Thread-safety: as its Database. Moves allowed; a moved-from Transaction does nothing.
class Transaction {
 public:
  explicit Transaction(Database& db, TransactionMode mode = TransactionMode::immediate);
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  Transaction(Transaction&& other) noexcept : db_(std::exchange(other.db_, nullptr)), nested_(other.nested_) {}
  Transaction& operator=(Transaction&&) = delete;
  ~Transaction();

  void commit();
  /// Rolls back now (the destructor would do it anyway); never throws.
  void rollback() noexcept;
  [[nodiscard]] bool active() const { return db_ != nullptr; }
  /// Rolls back the transaction open on `db`, if any (a batch whose COMMIT failed); never throws.
  static void rollback_open(Database& db) noexcept;
  /// It is a savepoint inside an outer transaction.
  [[nodiscard]] bool nested() const { return nested_; }

 private:
  Database* db_;
  bool nested_ = false;
};

}  // namespace fleetd::storage

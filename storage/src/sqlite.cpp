#include <fleetd/storage/sqlite.hpp>

#include <sqlite3.h>

namespace fleetd::storage {

namespace {

[[noreturn]] void throw_sqlite(sqlite3* db, int rc, std::string_view what) {
  // The connection's message is the most specific ("FOREIGN KEY constraint failed", "no such table: x").
  const char* msg = db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  const int ext = db != nullptr ? sqlite3_extended_errcode(db) : rc;
  throw Error(ext, std::string(what) + ": " + msg + " (sqlite code " + std::to_string(ext) + ")");
}

}  // namespace

StoreError::Kind Error::kind_of(int extended_code) {
  const int primary = extended_code & 0xff;
  if (primary == SQLITE_CONSTRAINT) return Kind::constraint;
  if (primary == SQLITE_BUSY || primary == SQLITE_LOCKED) return Kind::busy;
  return Kind::other;
}

// ---------------------------------------------------------------- Database

void Database::Closer::operator()(sqlite3* db) const noexcept {
  // close_v2 defers the close until the last statement is finalized, so destruction order cannot crash.
  sqlite3_close_v2(db);
}

Database::Database(const std::string& path, const DatabaseOptions& options) : path_(path) {
  sqlite3* raw = nullptr;
  const int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE;
  const int rc = sqlite3_open_v2(path.c_str(), &raw, flags, nullptr);
  db_.reset(raw);  // even on failure SQLite returns a handle that must be closed
  if (rc != SQLITE_OK) throw_sqlite(raw, rc, "open " + path);
  sqlite3_extended_result_codes(raw, 1);
  // busy_timeout first: switching to WAL needs a lock another connection may hold.
  sqlite3_busy_timeout(raw, options.busy_timeout_ms);
  // before WAL: the page size of a new file is fixed when its first table is created
  exec("PRAGMA page_size=" + std::to_string(options.page_size));
  exec("PRAGMA journal_mode=WAL");
  exec("PRAGMA foreign_keys=ON");
  exec(options.durability == Durability::power_loss ? "PRAGMA synchronous=FULL" : "PRAGMA synchronous=NORMAL");
}

void Database::exec(std::string_view sql) {
  // sqlite3_exec needs a NUL-terminated string.
  const std::string text(sql);
  char* err = nullptr;
  const int rc = sqlite3_exec(db_.get(), text.c_str(), nullptr, nullptr, &err);
  if (rc != SQLITE_OK) {
    const std::string msg = err != nullptr ? err : sqlite3_errstr(rc);
    sqlite3_free(err);
    const int ext = sqlite3_extended_errcode(db_.get());
    throw Error(ext, "exec '" + text.substr(0, 80) + "': " + msg + " (sqlite code " + std::to_string(ext) + ")");
  }
}

Statement Database::prepare(std::string_view sql) {
  sqlite3_stmt* stmt = nullptr;
  const int rc = sqlite3_prepare_v2(db_.get(), sql.data(), static_cast<int>(sql.size()), &stmt, nullptr);
  if (rc != SQLITE_OK) {
    sqlite3_finalize(stmt);
    throw_sqlite(db_.get(), rc, "prepare '" + std::string(sql.substr(0, 80)) + "'");
  }
  return Statement(stmt);
}

Statement Database::cached(std::string_view sql) {
  auto it = cache_.find(std::string(sql));
  if (it == cache_.end()) {
    auto st = prepare(sql);
    auto entry = std::make_unique<CacheEntry>();
    entry->stmt.reset(st.stmt_.release());
    it = cache_.emplace(std::string(sql), std::move(entry)).first;
  }
  auto& e = *it->second;
  if (e.in_use) return prepare(sql);  // nested use of the same SQL
  e.in_use = true;
  return Statement(e.stmt.get(), detail::StatementFinalizer{&e.in_use});
}

std::int64_t Database::last_insert_rowid() const { return sqlite3_last_insert_rowid(db_.get()); }
std::int64_t Database::changes() const { return sqlite3_changes64(db_.get()); }

std::string Database::journal_mode() {
  auto st = prepare("PRAGMA journal_mode");
  return st.step() ? st.text(0) : std::string{};
}

// ---------------------------------------------------------------- Statement

void detail::StatementFinalizer::operator()(sqlite3_stmt* stmt) const noexcept {
  if (in_use == nullptr) {
    sqlite3_finalize(stmt);
    return;
  }
  sqlite3_reset(stmt);
  sqlite3_clear_bindings(stmt);
  *in_use = false;
}

void Statement::fail(int rc, std::string_view what) const {
  throw_sqlite(sqlite3_db_handle(stmt_.get()), rc, std::string(what) + " '" + sql().substr(0, 80) + "'");
}

int Statement::index_of(const char* name) const {
  const int i = sqlite3_bind_parameter_index(stmt_.get(), name);
  if (i == 0) throw Error(SQLITE_RANGE, std::string("no parameter named ") + name + " in '" + sql() + "'");
  return i;
}

Statement& Statement::bind_int64(int index, std::int64_t value) {
  if (int rc = sqlite3_bind_int64(stmt_.get(), index, value); rc != SQLITE_OK) fail(rc, "bind");
  return *this;
}

Statement& Statement::bind(int index, double value) {
  if (int rc = sqlite3_bind_double(stmt_.get(), index, value); rc != SQLITE_OK) fail(rc, "bind");
  return *this;
}

Statement& Statement::bind(int index, std::string_view text) {
  // SQLITE_TRANSIENT: SQLite copies the bytes now, so the caller's buffer may die before step().
  // A non-null pointer for empty text keeps '' distinct from NULL.
  const char* data = text.data() != nullptr ? text.data() : "";
  if (int rc = sqlite3_bind_text64(stmt_.get(), index, data, text.size(), SQLITE_TRANSIENT, SQLITE_UTF8);
      rc != SQLITE_OK)
    fail(rc, "bind");
  return *this;
}

Statement& Statement::bind(int index, std::nullptr_t) {
  if (int rc = sqlite3_bind_null(stmt_.get(), index); rc != SQLITE_OK) fail(rc, "bind");
  return *this;
}

Statement& Statement::bind_text_or_null(int index, std::string_view text) {
  return text.empty() ? bind(index, nullptr) : bind(index, text);
}

bool Statement::step() {
  const int rc = sqlite3_step(stmt_.get());
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  fail(rc, "step");
}

std::int64_t Statement::run() {
  while (step()) {}
  return sqlite3_changes64(sqlite3_db_handle(stmt_.get()));
}

void Statement::reset() {
  // reset() returns the error of the last step, which the caller has already seen; ignore it here.
  sqlite3_reset(stmt_.get());
  sqlite3_clear_bindings(stmt_.get());
}

bool Statement::is_null(int column) const { return sqlite3_column_type(stmt_.get(), column) == SQLITE_NULL; }
std::int64_t Statement::int64(int column) const { return sqlite3_column_int64(stmt_.get(), column); }
double Statement::real(int column) const { return sqlite3_column_double(stmt_.get(), column); }

std::string Statement::text(int column) const {
  const auto* p = sqlite3_column_text(stmt_.get(), column);
  if (p == nullptr) return {};
  return {reinterpret_cast<const char*>(p), static_cast<std::size_t>(sqlite3_column_bytes(stmt_.get(), column))};
}

std::optional<std::string> Statement::optional_text(int column) const {
  if (is_null(column)) return std::nullopt;
  return text(column);
}

std::optional<std::int64_t> Statement::optional_int64(int column) const {
  if (is_null(column)) return std::nullopt;
  return int64(column);
}

int Statement::column_count() const { return sqlite3_column_count(stmt_.get()); }

std::string Statement::sql() const {
  const char* s = sqlite3_sql(stmt_.get());
  return s != nullptr ? s : "";
}

// ---------------------------------------------------------------- Transaction

Transaction::Transaction(Database& db, TransactionMode mode) : db_(&db) {
  nested_ = sqlite3_get_autocommit(db.handle()) == 0;
  if (nested_) {
    db.cached("SAVEPOINT fleetd_nested").run();
    return;
  }
  db.cached(mode == TransactionMode::immediate ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED").run();
}

Transaction::~Transaction() { rollback(); }

void Transaction::commit() {
  if (db_ == nullptr) throw Error(SQLITE_MISUSE, "commit: the transaction is no longer active");
  db_->cached(nested_ ? "RELEASE fleetd_nested" : "COMMIT").run();
  db_ = nullptr;
}

void Transaction::rollback_open(Database& db) noexcept {
  if (sqlite3_get_autocommit(db.handle()) == 0) sqlite3_exec(db.handle(), "ROLLBACK", nullptr, nullptr, nullptr);
}

void Transaction::rollback() noexcept {
  if (db_ == nullptr) return;
  // After some errors (SQLITE_FULL, IOERR) SQLite has already rolled back; then there is nothing to do.
  if (sqlite3_get_autocommit(db_->handle()) == 0) {
    if (nested_) {
      // the outer transaction goes on without this one's changes
      sqlite3_exec(db_->handle(), "ROLLBACK TO fleetd_nested; RELEASE fleetd_nested", nullptr, nullptr, nullptr);
    } else {
      sqlite3_exec(db_->handle(), "ROLLBACK", nullptr, nullptr, nullptr);
    }
  }
  db_ = nullptr;
}

}  // namespace fleetd::storage

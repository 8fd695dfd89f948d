// The RAII layer: statements, binding, errors with SQLite codes, transactions that roll back by default.
#include <fleetd/storage/sqlite.hpp>

#include "storage/test_support.hpp"

#include <gtest/gtest.h>

#include <string>
#include <type_traits>
#include <utility>

namespace fleetd::storage {
namespace {

static_assert(!std::is_copy_constructible_v<Database> && std::is_nothrow_move_constructible_v<Database>);
static_assert(!std::is_copy_constructible_v<Statement> && std::is_nothrow_move_constructible_v<Statement>);
static_assert(!std::is_copy_constructible_v<Transaction>);

std::int64_t count(Database& db, const std::string& table) {
  auto st = db.prepare("SELECT COUNT(*) FROM " + table);
  EXPECT_TRUE(st.step());
  return st.int64(0);
}

class SqliteTest : public ::testing::Test {
 protected:
  void SetUp() override { db.exec("CREATE TABLE t (id INTEGER PRIMARY KEY, name TEXT UNIQUE, x REAL, note TEXT)"); }
  Database db{":memory:"};
};

TEST_F(SqliteTest, BindsAndReadsEveryType) {
  auto ins = db.prepare("INSERT INTO t (id, name, x, note) VALUES (?, ?, ?, ?)");
  // A temporary std::string: SQLITE_TRANSIENT copies it, so the row must hold the text after it died.
  ins.bind(1, 7).bind(2, std::string("seven") + "!").bind(3, 0.1 + 0.2).bind(4, nullptr);
  EXPECT_EQ(ins.run(), 1);
  ins.reset();
  ins.bind(1, std::int64_t{1} << 40).bind(2, "").bind(3, -1e-300).bind(4, std::optional<std::string>{"n"});
  ins.run();

  auto st = db.prepare("SELECT id, name, x, note FROM t ORDER BY id");
  ASSERT_TRUE(st.step());
  EXPECT_EQ(st.int64(0), 7);
  EXPECT_EQ(st.text(1), "seven!");
  EXPECT_EQ(st.real(2), 0.1 + 0.2);  // bit for bit
  EXPECT_TRUE(st.is_null(3));
  EXPECT_EQ(st.optional_text(3), std::nullopt);
  ASSERT_TRUE(st.step());
  EXPECT_EQ(st.int64(0), std::int64_t{1} << 40);
  EXPECT_FALSE(st.is_null(1));  // '' is not NULL
  EXPECT_EQ(st.text(1), "");
  EXPECT_EQ(st.real(2), -1e-300);
  EXPECT_EQ(st.optional_text(3), "n");
  EXPECT_FALSE(st.step());
}

TEST_F(SqliteTest, BindsByNameAndRejectsUnknownNames) {
  auto ins = db.prepare("INSERT INTO t (id, name) VALUES (:id, :name)");
  ins.bind(":name", std::string("a")).bind(":id", 3).run();
  auto st = db.prepare("SELECT name FROM t WHERE id = :id");
  st.bind(":id", 3);
  ASSERT_TRUE(st.step());
  EXPECT_EQ(st.text(0), "a");
  EXPECT_THROW(st.bind(":nope", 1), Error);
}

TEST_F(SqliteTest, TextOrNullMapsEmptyToNull) {
  auto ins = db.prepare("INSERT INTO t (id, note) VALUES (?, ?)");
  ins.bind(1, 1).bind_text_or_null(2, "").run();
  EXPECT_EQ(count(db, "t WHERE note IS NULL"), 1);
}

TEST_F(SqliteTest, ErrorsCarryMessageAndCode) {
  try {
    (void)db.prepare("SELEC nonsense");
    FAIL() << "prepare of bad SQL did not throw";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), 1);  // SQLITE_ERROR
    EXPECT_NE(std::string(e.what()).find("syntax error"), std::string::npos) << e.what();
  }
  db.exec("INSERT INTO t (id, name) VALUES (1, 'a')");
  try {
    db.exec("INSERT INTO t (id, name) VALUES (2, 'a')");
    FAIL() << "duplicate did not throw";
  } catch (const Error& e) {
    EXPECT_TRUE(e.is_constraint());
    EXPECT_EQ(e.code(), 19);                      // SQLITE_CONSTRAINT
    EXPECT_EQ(e.extended_code(), 19 | (8 << 8));  // SQLITE_CONSTRAINT_UNIQUE
    EXPECT_NE(std::string(e.what()).find("UNIQUE"), std::string::npos) << e.what();
  }
}

TEST_F(SqliteTest, TransactionRollsBackUnlessCommitted) {
  {
    Transaction tx(db);
    db.exec("INSERT INTO t (id) VALUES (1)");
  }
  EXPECT_EQ(count(db, "t"), 0);
  {
    Transaction tx(db);
    db.exec("INSERT INTO t (id) VALUES (2)");
    tx.commit();
    EXPECT_FALSE(tx.active());
    EXPECT_THROW(tx.commit(), Error);  // twice is misuse
  }
  EXPECT_EQ(count(db, "t"), 1);
}

TEST_F(SqliteTest, TransactionRollsBackWhenAnExceptionUnwinds) {
  db.exec("INSERT INTO t (id, name) VALUES (1, 'a')");
  EXPECT_THROW(
      {
        Transaction tx(db);
        db.exec("INSERT INTO t (id, name) VALUES (2, 'b')");
        db.exec("INSERT INTO t (id, name) VALUES (3, 'a')");  // UNIQUE violation
        tx.commit();
      },
      Error);
  EXPECT_EQ(count(db, "t"), 1);
  // The connection is usable again: no transaction was left open.
  Transaction again(db);
  again.commit();
}

TEST_F(SqliteTest, MovedTransactionCommitsOnce) {
  Transaction a(db);
  db.exec("INSERT INTO t (id) VALUES (1)");
  Transaction b(std::move(a));
  EXPECT_FALSE(a.active());  // NOLINT(bugprone-use-after-move): the moved-from state is specified
  b.commit();
  EXPECT_EQ(count(db, "t"), 1);
}

TEST_F(SqliteTest, MovedStatementKeepsWorking) {
  auto st = db.prepare("INSERT INTO t (id) VALUES (?)");
  Statement moved = std::move(st);
  moved.bind(1, 5).run();
  EXPECT_EQ(count(db, "t"), 1);
}

TEST_F(SqliteTest, CachedStatementComesBackResetAndNestingGetsItsOwn) {
  db.exec("INSERT INTO t (id, name) VALUES (1, 'one'), (2, 'two')");
  {
    auto a = db.cached("SELECT name FROM t WHERE id >= ? ORDER BY id");
    a.bind(1, 1);
    ASSERT_TRUE(a.step());
    EXPECT_EQ(a.text(0), "one");
    // the same SQL while `a` is mid-way: a statement of its own, which does not disturb `a`
    auto b = db.cached("SELECT name FROM t WHERE id >= ? ORDER BY id");
    b.bind(1, 2);
    ASSERT_TRUE(b.step());
    EXPECT_EQ(b.text(0), "two");
    ASSERT_TRUE(a.step());
    EXPECT_EQ(a.text(0), "two");
  }
  // back from the cache: reset to the first row, bindings cleared (an unbound ? is NULL: no row)
  auto c = db.cached("SELECT name FROM t WHERE id >= ? ORDER BY id");
  EXPECT_FALSE(c.step());
  c.reset();
  c.bind(1, 1);
  ASSERT_TRUE(c.step());
  EXPECT_EQ(c.text(0), "one");
  // an error leaves the cached statement usable
  auto ins = db.cached("INSERT INTO t (id, name) VALUES (?, ?)");
  ins.bind(1, 3).bind(2, "one");
  EXPECT_THROW(ins.run(), Error);
  ins.reset();
  ins.bind(1, 3).bind(2, "three");
  EXPECT_EQ(ins.run(), 1);
}

TEST_F(SqliteTest, TransactionInsideATransactionIsASavepoint) {
  {
    Transaction outer(db);
    db.exec("INSERT INTO t (id) VALUES (1)");
    {
      Transaction inner(db);
      EXPECT_TRUE(inner.nested());
      db.exec("INSERT INTO t (id) VALUES (2)");
    }  // rolled back: only its own row goes
    {
      Transaction inner(db);
      db.exec("INSERT INTO t (id) VALUES (3)");
      inner.commit();  // into the outer transaction
    }
    EXPECT_FALSE(outer.nested());
    outer.commit();
  }
  auto st = db.prepare("SELECT group_concat(id) FROM (SELECT id FROM t ORDER BY id)");
  ASSERT_TRUE(st.step());
  EXPECT_EQ(st.text(0), "1,3");
  {
    Transaction outer(db);
    Transaction inner(db);
    db.exec("INSERT INTO t (id) VALUES (4)");
    inner.commit();
  }  // the outer one rolls back what the inner one released into it
  EXPECT_EQ(count(db, "t"), 2);
}

TEST(SqliteFile, OpensInWalWithForeignKeys) {
  testing::TempDbPath path;
  Database db(path.str(), {Durability::process_crash, 1000});
  EXPECT_EQ(db.journal_mode(), "wal");
  auto fk = db.prepare("PRAGMA foreign_keys");
  ASSERT_TRUE(fk.step());
  EXPECT_EQ(fk.int64(0), 1);
  auto sync = db.prepare("PRAGMA synchronous");
  ASSERT_TRUE(sync.step());
  EXPECT_EQ(sync.int64(0), 1);  // NORMAL
  Database full(path.str());
  auto sync2 = full.prepare("PRAGMA synchronous");
  ASSERT_TRUE(sync2.step());
  EXPECT_EQ(sync2.int64(0), 2);  // FULL, the default
}

TEST(SqliteFile, OpenFailureThrows) { EXPECT_THROW(Database("/nonexistent-dir-fleetd/x.db"), Error); }

}  // namespace

// New files get the small page size fleetd's row-sized writes want; a file made with another keeps its own.
TEST(SqlitePageSize, NewFilesGetTheOptionAndOldFilesKeepTheirs) {
  auto page_size = [](Database& db) {
    auto st = db.prepare("PRAGMA page_size");
    return st.step() ? st.int64(0) : -1;
  };
  testing::TempDbPath fresh;
  {
    Database db(fresh.str());
    db.exec("CREATE TABLE t (x INTEGER)");
    EXPECT_EQ(page_size(db), 1024);
  }
  testing::TempDbPath old;
  {
    DatabaseOptions big;
    big.page_size = 4096;
    Database db(old.str(), big);
    db.exec("CREATE TABLE t (x INTEGER)");
    EXPECT_EQ(page_size(db), 4096);
  }
  Database reopened(old.str());  // the default asks for 1024: the file stays as it was made
  EXPECT_EQ(page_size(reopened), 4096);
  reopened.exec("INSERT INTO t VALUES (1)");
  auto st = reopened.prepare("PRAGMA integrity_check");
  ASSERT_TRUE(st.step());
  EXPECT_EQ(st.text(0), "ok");
}

}  // namespace fleetd::storage

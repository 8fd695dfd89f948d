// DESIGN.md invariant 2 at the storage level: a mission whose insert_missions() returned (the moment the
// server may answer 201) survives `kill -9` of the process that wrote it.
#include <fleetd/storage/sqlite_store.hpp>

#include "storage/test_support.hpp"

#include <gtest/gtest.h>

#include <csignal>
#include <cstdio>
#include <sys/wait.h>
#include <unistd.h>

namespace fleetd::storage {
namespace {

void kill_during_writes(Durability durability) {
  testing::TempDbPath path;
  { (void)open_sqlite_store(path.str()); }  // create and migrate before the child starts

  int acks[2];
  ASSERT_EQ(::pipe(acks), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    // The child writes until it is killed, acknowledging each committed batch like a 201 would.
    ::close(acks[0]);
    try {
      StoreOptions opts;
      opts.database.durability = durability;
      auto store = open_sqlite_store(path.str(), opts);
      for (int i = 0;; ++i) {
        MissionRecord m;
        m.spec.id = "m" + std::to_string(i);
        m.spec.type = core::MissionType::go_to;
        m.spec.place = "corridor101";
        store->insert_missions({m});
        store->append_event("mission.created", "{}");  // more write traffic between acks
        if (::write(acks[1], &i, sizeof i) != static_cast<ssize_t>(sizeof i)) ::_exit(3);
      }
    } catch (...) {
      ::_exit(2);
    }
  }
  ::close(acks[1]);
  int last = -1, got = 0;
  while (last < 50 && ::read(acks[0], &got, sizeof got) == static_cast<ssize_t>(sizeof got)) last = got;
  ASSERT_EQ(::kill(child, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  // Acks that were in the pipe when the child died are commits too.
  while (::read(acks[0], &got, sizeof got) == static_cast<ssize_t>(sizeof got)) last = got;
  ::close(acks[0]);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the writer exited on its own (status " << status << ")";
  ASSERT_GE(last, 50);

  auto store = open_sqlite_store(path.str());
  for (int i = 0; i <= last; ++i) ASSERT_TRUE(store->get_mission("m" + std::to_string(i))) << "lost m" << i;
  // Nothing half-written: every row reads back as a whole mission.
  for (const auto& m : store->list_missions({}, -1, 0).missions) EXPECT_EQ(m.spec.place, "corridor101");
}

TEST(Durability, AcknowledgedMissionsSurviveKill9WithFullSync) { kill_during_writes(Durability::power_loss); }
TEST(Durability, AcknowledgedMissionsSurviveKill9WithNormalSync) { kill_during_writes(Durability::process_crash); }

}  // namespace
}  // namespace fleetd::storage

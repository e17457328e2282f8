#include "vitrine/server/store.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <random>
#include <set>

#include "vitrine/core/file_util.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::server {
namespace {

using vitrine::testing::TempDir;

Exhibit SampleExhibit(const std::string& title) {
  Exhibit e;
  e.title = title;
  e.period = "Ming dynasty";
  e.material = "porcelain";
  e.dimensions_m = {0.2, 0.35, 0.2};
  e.facts = {"Blue and white", "Found in 1953"};
  e.background = "Made for export.";
  e.craftsmanship = "Cobalt under glaze.";
  e.position = {1.5, 2.0, 0.9};
  e.yaw_deg = 30;
  return e;
}

TEST(Store, CreatesMigratesAndReopens) {
  TempDir dir;
  const auto path = dir / "museum.db";
  {
    Store store(path);
    EXPECT_TRUE(store.created());
    EXPECT_EQ(store.schema_version(), Store::LatestSchemaVersion());
    EXPECT_EQ(store.IntegrityCheck(), "ok");
    Museum m;
    m.name = "Vitrine museum";
    m.introduction = "Welcome";
    m.floor_plan_scale = 0.01;
    store.SetMuseum(m);
  }
  Store again(path);
  EXPECT_FALSE(again.created());
  EXPECT_EQ(again.GetMuseum().name, "Vitrine museum");
  EXPECT_DOUBLE_EQ(again.GetMuseum().floor_plan_scale, 0.01);
  // WAL mode is persistent in the file.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &s, nullptr);
  ASSERT_EQ(sqlite3_step(s), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(s, 0)), "wal");
  sqlite3_finalize(s);
  sqlite3_close(db);
}

TEST(Store, RefusesFilesThatAreNotItsStore) {
  TempDir dir;
  const auto garbage = dir / "garbage.db";
  std::ofstream(garbage) << std::string(4096, 'x');
  try {
    Store store(garbage);
    FAIL() << "opened a file of x";
  } catch (const InputError& e) {
    EXPECT_EQ(e.input(), garbage.string());
  }
  // Another application's SQLite database is not migrated into.
  const auto other = dir / "other.db";
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(other.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "CREATE TABLE t(x)", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  EXPECT_THROW(Store{other}, InputError);
  // A newer schema than this build knows.
  const auto newer = dir / "newer.db";
  { Store store(newer); }
  ASSERT_EQ(sqlite3_open(newer.c_str(), &db), SQLITE_OK);
  const std::string bump = "PRAGMA user_version=" + std::to_string(Store::LatestSchemaVersion() + 1);
  ASSERT_EQ(sqlite3_exec(db, bump.c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  try {
    Store store(newer);
    FAIL() << "opened a newer schema";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("newer"), std::string::npos) << e.what();
  }
  EXPECT_THROW(Store{dir.path()}, InputError);  // a folder
}

TEST(Store, ExhibitsZonesCrudWithVersions) {
  TempDir dir;
  Store store(dir / "s.db");
  Zone z;
  z.name = "Hall A";
  z.polygon = {{0, 0}, {5, 0}, {5, 4}, {0, 4}};
  const int64_t zid = store.InsertZone(z);
  ASSERT_TRUE(store.GetZone(zid));
  EXPECT_EQ(store.GetZone(zid)->polygon, z.polygon);

  Exhibit e = SampleExhibit("Vase");
  e.zone_id = zid;
  const int64_t id = store.InsertExhibit(e);
  auto got = store.GetExhibit(id);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->title, "Vase");
  EXPECT_EQ(got->facts, e.facts);
  EXPECT_EQ(got->dimensions_m, e.dimensions_m);
  EXPECT_EQ(got->position, e.position);
  EXPECT_EQ(got->zone_id, zid);
  EXPECT_EQ(got->version, 1);

  got->title = "Blue vase";
  EXPECT_FALSE(store.UpdateExhibit(*got, 7));  // stale version
  EXPECT_TRUE(store.UpdateExhibit(*got, 1));
  EXPECT_EQ(store.GetExhibit(id)->title, "Blue vase");
  EXPECT_EQ(store.GetExhibit(id)->version, 2);
  EXPECT_FALSE(store.UpdateExhibit(*got, 1));  // version moved on

  // Deleting the zone leaves the exhibit without one (foreign key ON DELETE SET NULL).
  EXPECT_TRUE(store.DeleteZone(zid));
  EXPECT_FALSE(store.GetExhibit(id)->zone_id.has_value());
  EXPECT_TRUE(store.DeleteExhibit(id));
  EXPECT_FALSE(store.DeleteExhibit(id));
  EXPECT_FALSE(store.GetExhibit(id));
  EXPECT_TRUE(store.ListExhibits().empty());
}

TEST(Store, AssetsAreContentAddressedFiles) {
  TempDir dir;
  Store store(dir / "s.db");
  const std::string content = "ply\nformat ascii 1.0\nend_header\n";
  const Asset a = store.AddAsset(content, "cloud.ply", "application/x-ply", 3);
  EXPECT_EQ(a.id.size(), 64u);
  EXPECT_EQ(a.size, static_cast<int64_t>(content.size()));
  EXPECT_EQ(ReadFile(store.AssetPath(a.id)), content);
  // Same bytes, same asset; other bytes, another one.
  EXPECT_EQ(store.AddAsset(content, "again.ply", "application/x-ply", 3).id, a.id);
  EXPECT_NE(store.AddAsset(content + " ", "b.ply", "application/x-ply", 3).id, a.id);
  EXPECT_EQ(store.ListAssets().size(), 2u);
  EXPECT_EQ(store.GetAsset(a.id)->name, "cloud.ply");
  EXPECT_THROW(store.AssetPath("../../etc/passwd"), StoreError);
}

TEST(Store, TwinObjectsAndPoseHistory) {
  TempDir dir;
  Store store(dir / "s.db");
  TwinObjectRow chair{"twin/1", "chair", "movable", 1, 2, 90.0, 10, 10, "synth"};
  TwinObjectRow person{"twin/2", "person", "movable", 3, 4, std::nullopt, 10, 10, "synth"};
  store.ApplyTwinChanges({chair, person}, {}, {{"twin/1", 10, 1, 2, 90.0}, {"twin/2", 10, 3, 4, std::nullopt}});
  chair.x = 1.5;
  chair.last_seen = 11;
  store.ApplyTwinChanges({chair}, {"twin/2"}, {{"twin/1", 11, 1.5, 2, 90.0}});
  const auto objects = store.ListTwinObjects();
  ASSERT_EQ(objects.size(), 1u);
  EXPECT_EQ(objects[0], chair);
  EXPECT_EQ(store.GetTwinObject("twin/1")->first_seen, 10);  // kept from the first sighting
  EXPECT_EQ(store.PoseSampleCount(), 3);
  const auto hist = store.PoseHistory(10.5, 100, "twin/1");
  ASSERT_EQ(hist.size(), 1u);
  EXPECT_DOUBLE_EQ(hist[0].x, 1.5);
  EXPECT_FALSE(store.PoseHistory(0, 100, "twin/2")[0].yaw_deg.has_value());
}

TEST(Store, UsersTokensAndOneSurveyResponsePerToken) {
  TempDir dir;
  Store store(dir / "s.db");
  const int64_t uid = store.InsertUser("ada", "curator", "$argon2id$fake");
  EXPECT_THROW(store.InsertUser("ada", "admin", "x"), StoreError);  // unique name
  EXPECT_THROW(store.InsertUser("bob", "emperor", "x"), StoreError);  // role checked by the schema
  EXPECT_EQ(store.FindUser("ada")->id, uid);
  EXPECT_FALSE(store.FindUser("nobody"));
  const int64_t tid = store.InsertToken({0, "hash1", uid, "curator", 1, 100});
  const int64_t visit = store.InsertToken({0, "hash2", std::nullopt, "visitor", 1, 50});
  EXPECT_EQ(store.FindToken("hash1")->id, tid);
  EXPECT_FALSE(store.FindToken("hash2")->user_id.has_value());
  EXPECT_EQ(store.DeleteExpiredTokens(60), 1);
  EXPECT_FALSE(store.FindToken("hash2"));
  EXPECT_TRUE(store.InsertSurveyResponse(visit, R"({"Q1":4})"));
  EXPECT_FALSE(store.InsertSurveyResponse(visit, R"({"Q1":5})"));
  ASSERT_EQ(store.ListSurveyResponses().size(), 1u);
  EXPECT_EQ(store.ListSurveyResponses()[0].answers_json, R"({"Q1":4})");
}

// kill -9 at random points: a child process writes exhibits and twin batches in a loop and reports
// each one on a pipe after the call returned (acknowledged). The parent kills it after a random number
// of acknowledgements plus a random delay (so the kill lands anywhere, mostly inside a transaction),
// then reopens the store: it must pass integrity_check and hold every acknowledged write.
void ChildWriter(const std::filesystem::path& path, int fd, int round) {
  try {
    Store store(path);
    for (int i = 0;; ++i) {
      Exhibit e = SampleExhibit("r" + std::to_string(round) + "-" + std::to_string(i));
      e.background.assign(2000 + 97 * (i % 50), 'b');  // several pages per row now and then
      store.InsertExhibit(e);
      std::vector<TwinObjectRow> rows;
      std::vector<PoseSample> poses;
      for (int k = 0; k < 50; ++k) {
        const std::string id = "twin/" + std::to_string(k);
        rows.push_back({id, "person", "movable", double(i), double(k), std::nullopt, 0, double(i), "synth"});
        poses.push_back({id, round * 1e6 + i, double(i), double(k), 1.0});
      }
      store.ApplyTwinChanges(rows, {}, poses);
      const int32_t ack = i;
      if (write(fd, &ack, sizeof ack) != sizeof ack) _exit(3);
    }
  } catch (...) {
    _exit(4);
  }
}

TEST(Store, KillNineLosesNothingAcknowledged) {
  TempDir dir;
  const auto path = dir / "crash.db";
  std::mt19937 rng(20240517);
  constexpr int kRounds = 8;
  for (int round = 0; round < kRounds; ++round) {
    int fds[2];
    ASSERT_EQ(pipe(fds), 0);
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      close(fds[0]);
      ChildWriter(path, fds[1], round);
      _exit(5);
    }
    close(fds[1]);
    const int kill_after = std::uniform_int_distribution<int>(1, 40)(rng);
    const int delay_us = std::uniform_int_distribution<int>(0, 3000)(rng);
    int acked = -1, got = 0;
    int32_t ack = 0;
    while (got < kill_after && read(fds[0], &ack, sizeof ack) == sizeof ack) {
      acked = ack;
      ++got;
    }
    usleep(delay_us);
    kill(pid, SIGKILL);
    // Acknowledgements already in the pipe count too: the write returned before them.
    while (read(fds[0], &ack, sizeof ack) == sizeof ack) acked = ack;
    close(fds[0]);
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFSIGNALED(status)) << "the writer stopped by itself, status " << status;
    ASSERT_GE(acked, 0) << "round " << round;

    Store store(path);
    ASSERT_EQ(store.IntegrityCheck(), "ok") << "round " << round;
    std::set<std::string> titles;
    for (const Exhibit& e : store.ListExhibits()) titles.insert(e.title);
    for (int i = 0; i <= acked; ++i) {
      ASSERT_TRUE(titles.count("r" + std::to_string(round) + "-" + std::to_string(i)))
          << "round " << round << ": acknowledged exhibit " << i << " of " << acked << " lost";
    }
    const auto poses = store.PoseHistory(round * 1e6, round * 1e6 + acked + 1);
    EXPECT_EQ(poses.size(), static_cast<size_t>(50 * (acked + 1))) << "round " << round;
    EXPECT_TRUE(store.GetTwinObject("twin/49"));
  }
}

}  // namespace
}  // namespace vitrine::server

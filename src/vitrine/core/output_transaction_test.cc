#include "vitrine/core/output_transaction.h"

#include <gtest/gtest.h>

#include <thread>
#include <vector>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine {
namespace {

TEST(OutputTransaction, NothingReplacedUntilCommit) {
  testing::TempDir dir;
  WriteFileAtomically(dir / "a.txt", "old a");
  {
    OutputTransaction tx;
    WriteFileAtomically(dir / "a.txt", "new a");
    WriteFileAtomically(dir / "sub" / "b.txt", "new b");
    EXPECT_EQ(ReadFile(dir / "a.txt"), "old a");
    EXPECT_FALSE(fs::exists(dir / "sub" / "b.txt"));
    ASSERT_TRUE(tx.StagedPath(dir / "a.txt").has_value());
    EXPECT_EQ(ReadFile(*tx.StagedPath(dir / "a.txt")), "new a");
    EXPECT_EQ(tx.staged_count(), 2u);
    tx.Commit();
  }
  EXPECT_EQ(ReadFile(dir / "a.txt"), "new a");
  EXPECT_EQ(ReadFile(dir / "sub" / "b.txt"), "new b");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 2) << "temporaries left";
}

TEST(OutputTransaction, RollbackLeavesOldFilesAndRemovesCreatedFolders) {
  testing::TempDir dir;
  WriteFileAtomically(dir / "a.txt", "old a");
  try {
    OutputTransaction tx;
    WriteFileAtomically(dir / "a.txt", "new a");
    WriteFileAtomically(dir / "x" / "y" / "b.txt", "new b");
    throw InputError("later input", "fails");
  } catch (const InputError&) {
  }
  EXPECT_EQ(ReadFile(dir / "a.txt"), "old a");
  EXPECT_FALSE(fs::exists(dir / "x"));
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1) << "temporaries left";
  EXPECT_EQ(OutputTransaction::Active(), nullptr);
}

TEST(OutputTransaction, FolderThatExistedIsKeptOnRollback) {
  testing::TempDir dir;
  fs::create_directories(dir / "keep");
  {
    OutputTransaction tx;
    WriteFileAtomically(dir / "keep" / "b.txt", "new b");
  }
  EXPECT_TRUE(fs::is_directory(dir / "keep"));
  EXPECT_TRUE(fs::is_empty(dir / "keep"));
}

TEST(OutputTransaction, SecondWriteOfATargetWinsAndLeavesNoTemporary) {
  testing::TempDir dir;
  {
    OutputTransaction tx;
    WriteFileAtomically(dir / "a.txt", "first");
    WriteFileAtomically(dir / "a.txt", "second");
    EXPECT_EQ(tx.staged_count(), 1u);
    tx.Commit();
  }
  EXPECT_EQ(ReadFile(dir / "a.txt"), "second");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
}

TEST(OutputTransaction, TargetThatIsAFolderIsRefusedBeforeWriting) {
  testing::TempDir dir;
  fs::create_directories(dir / "out.json");
  OutputTransaction tx;
  try {
    WriteFileAtomically(dir / "out.json", "{}");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("out.json"), std::string::npos);
  }
  EXPECT_EQ(tx.staged_count(), 0u);
}

TEST(OutputTransaction, OnlyOneOpenAtATimeAndWritesAreImmediateWithout) {
  testing::TempDir dir;
  {
    OutputTransaction tx;
    EXPECT_THROW(OutputTransaction second, std::logic_error);
    EXPECT_EQ(OutputTransaction::Active(), &tx);
  }
  EXPECT_EQ(OutputTransaction::Active(), nullptr);
  WriteFileAtomically(dir / "now.txt", "x");
  EXPECT_EQ(ReadFile(dir / "now.txt"), "x");
}

TEST(OutputTransaction, WorkerThreadsStageIntoTheOpenTransaction) {
  testing::TempDir dir;
  {
    OutputTransaction tx;
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t) {
      threads.emplace_back([&, t] {
        for (int i = 0; i < 25; ++i) WriteFileAtomically(dir / "f" / (std::to_string(t * 100 + i) + ".txt"), "x");
      });
    }
    for (auto& th : threads) th.join();
    EXPECT_EQ(tx.staged_count(), 100u);
    EXPECT_EQ(std::distance(fs::directory_iterator(dir / "f"), fs::directory_iterator()), 100);  // all still temporaries
    tx.Commit();
  }
  for (int t = 0; t < 4; ++t)
    for (int i = 0; i < 25; ++i) EXPECT_TRUE(fs::exists(dir / "f" / (std::to_string(t * 100 + i) + ".txt")));
}

}  // namespace
}  // namespace vitrine

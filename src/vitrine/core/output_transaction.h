#pragma once
// Whole-command atomic outputs. A command opens one OutputTransaction before it
// runs; while it is open, every WriteAtomically (and so every writer of images,
// clouds, meshes, YAML, JSON, CSV ...) writes its file under a hidden temporary
// name beside the target and the transaction remembers it. Commit() then renames
// every staged file over its target, in the order they were written; if the
// command fails first, the transaction is destroyed uncommitted and removes the
// temporaries and any folder it created that is still empty. So a command that
// fails leaves every file that existed before exactly as it was.
//
// Only one transaction is open at a time in a process (it is the command's, made
// by `main`); without one, WriteAtomically renames each file as soon as it is
// written (library use from tests and benches). The open transaction is the one
// process-wide setting besides the logger: it is set and cleared by the object's
// lifetime, and staging is thread-safe (writers may run on worker threads).
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace vitrine {

class OutputTransaction {
 public:
  OutputTransaction();  // opens it; throws std::logic_error when one is already open
  ~OutputTransaction();  // rolls back unless committed
  OutputTransaction(const OutputTransaction&) = delete;
  OutputTransaction& operator=(const OutputTransaction&) = delete;

  // Renames every staged file over its target. Throws InputError naming the target
  // when one cannot be renamed (the rest are then rolled back, those already
  // renamed stay). Afterwards the transaction is closed.
  void Commit();
  // Removes the staged temporaries and the folders this transaction created that
  // are empty; the targets are untouched. Called by the destructor when needed.
  void Rollback();

  // The open transaction, or nullptr.
  static OutputTransaction* Active();

  // Used by WriteAtomically / EnsureDirectory: `tmp` holds the new content of
  // `target` (a previously staged content of the same target is discarded).
  void Stage(const std::filesystem::path& tmp, const std::filesystem::path& target);
  // Records a folder created during the transaction (removed on rollback if empty).
  void NoteCreatedDirectory(const std::filesystem::path& dir);
  // Where the content staged for `target` is now (its temporary), if staged: for
  // code that reads back what it wrote earlier in the same command.
  std::optional<std::filesystem::path> StagedPath(const std::filesystem::path& target) const;
  // Number of files staged so far.
  std::size_t staged_count() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vitrine

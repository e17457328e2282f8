#include "vitrine/core/output_transaction.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <stdexcept>

#include "vitrine/core/error.h"

namespace vitrine {

namespace fs = std::filesystem;

namespace {

// The open transaction (see the header): set and cleared only by its constructor/destructor.
std::atomic<OutputTransaction*> g_active{nullptr};

fs::path Key(const fs::path& p) {
  std::error_code ec;
  fs::path abs = fs::absolute(p, ec);
  return (ec ? p : abs).lexically_normal();
}

}  // namespace

struct OutputTransaction::Impl {
  struct Entry {
    fs::path tmp;
    fs::path target;
    fs::path key;
  };
  mutable std::mutex mutex;
  std::vector<Entry> staged;
  std::vector<fs::path> created_dirs;
  bool open = true;
};

OutputTransaction::OutputTransaction() : impl_(std::make_unique<Impl>()) {
  OutputTransaction* expected = nullptr;
  if (!g_active.compare_exchange_strong(expected, this)) {
    throw std::logic_error("an output transaction is already open");
  }
}

OutputTransaction::~OutputTransaction() {
  if (impl_->open) Rollback();
  OutputTransaction* self = this;
  g_active.compare_exchange_strong(self, nullptr);
}

OutputTransaction* OutputTransaction::Active() { return g_active.load(); }

void OutputTransaction::Stage(const fs::path& tmp, const fs::path& target) {
  std::lock_guard lock(impl_->mutex);
  if (!impl_->open) throw std::logic_error("output transaction already closed");
  const fs::path key = Key(target);
  for (auto& e : impl_->staged) {
    if (e.key == key) {  // written again: the newer content wins, keep the first write's order
      std::error_code ec;
      if (e.tmp != tmp) fs::remove(e.tmp, ec);
      e.tmp = tmp;
      return;
    }
  }
  impl_->staged.push_back({tmp, target, key});
}

void OutputTransaction::NoteCreatedDirectory(const fs::path& dir) {
  std::lock_guard lock(impl_->mutex);
  impl_->created_dirs.push_back(Key(dir));
}

std::optional<fs::path> OutputTransaction::StagedPath(const fs::path& target) const {
  std::lock_guard lock(impl_->mutex);
  const fs::path key = Key(target);
  for (const auto& e : impl_->staged) {
    if (e.key == key) return e.tmp;
  }
  return std::nullopt;
}

std::size_t OutputTransaction::staged_count() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->staged.size();
}

void OutputTransaction::Commit() {
  std::unique_lock lock(impl_->mutex);
  if (!impl_->open) throw std::logic_error("output transaction already closed");
  // Refuse before renaming anything when a target became a folder meanwhile.
  for (const auto& e : impl_->staged) {
    std::error_code ec;
    if (fs::is_directory(e.target, ec)) {
      const std::string target = e.target.string();
      lock.unlock();
      Rollback();
      throw InputError(target, "is a folder, cannot write the file there");
    }
  }
  for (std::size_t i = 0; i < impl_->staged.size(); ++i) {
    std::error_code ec;
    fs::rename(impl_->staged[i].tmp, impl_->staged[i].target, ec);
    if (ec) {
      const std::string target = impl_->staged[i].target.string();
      const std::string message = ec.message();
      impl_->staged.erase(impl_->staged.begin(), impl_->staged.begin() + static_cast<std::ptrdiff_t>(i + 1));
      impl_->created_dirs.clear();  // earlier files are in them now
      lock.unlock();
      Rollback();
      throw InputError(target, fmt::format("cannot write file ({})", message));
    }
  }
  impl_->staged.clear();
  impl_->created_dirs.clear();
  impl_->open = false;
}

void OutputTransaction::Rollback() {
  std::lock_guard lock(impl_->mutex);
  for (const auto& e : impl_->staged) {
    std::error_code ec;
    fs::remove(e.tmp, ec);
  }
  impl_->staged.clear();
  // Deepest first, so a created parent whose created children were removed goes too.
  std::sort(impl_->created_dirs.begin(), impl_->created_dirs.end(),
            [](const fs::path& a, const fs::path& b) { return a.native().size() > b.native().size(); });
  for (const auto& dir : impl_->created_dirs) {
    std::error_code ec;
    if (fs::is_directory(dir, ec) && fs::is_empty(dir, ec)) fs::remove(dir, ec);
  }
  impl_->created_dirs.clear();
  impl_->open = false;
}

}  // namespace vitrine

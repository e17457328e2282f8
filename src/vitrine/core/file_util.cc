#include "vitrine/core/file_util.h"

#include <fmt/format.h>
#include <glob.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <random>
#include <sstream>

#include "vitrine/core/error.h"
#include "vitrine/core/output_transaction.h"

namespace vitrine {

void RequireReadableFile(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path.string(), "file does not exist");
  if (!fs::is_regular_file(path, ec)) throw InputError(path.string(), "not a regular file");
  std::ifstream probe(path, std::ios::binary);
  if (!probe) throw InputError(path.string(), "file cannot be opened for reading");
}

void EnsureDirectory(const fs::path& dir) {
  if (dir.empty()) return;
  std::error_code ec;
  if (fs::is_directory(dir, ec)) return;
  // The folders that do not exist yet, outermost last, so a rolled-back command removes them again.
  std::vector<fs::path> created;
  for (fs::path p = fs::absolute(dir, ec).lexically_normal(); !p.empty() && !fs::exists(p, ec); p = p.parent_path()) {
    created.push_back(p);
    if (p == p.parent_path()) break;
  }
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) {
    throw InputError(dir.string(), fmt::format("cannot create directory ({})", ec ? ec.message() : "exists as a file"));
  }
  if (OutputTransaction* tx = OutputTransaction::Active()) {
    for (const auto& p : created) tx->NoteCreatedDirectory(p);
  }
}

void WriteAtomically(const fs::path& path, const std::function<void(const fs::path& tmp)>& write) {
  std::error_code ec;
  if (path.empty()) throw InputError("(output)", "empty file name");
  if (fs::is_directory(path, ec)) throw InputError(path.string(), "is a folder, cannot write the file there");
  const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
  EnsureDirectory(parent);
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  const fs::path tmp = parent / fmt::format(".{}.tmp{:08x}{}", path.stem().string(),
                                            static_cast<unsigned>(rng()), path.extension().string());
  OutputTransaction* tx = OutputTransaction::Active();
  try {
    write(tmp);
    if (!fs::exists(tmp, ec)) throw InputError(path.string(), "writer produced no file");
    if (tx) {
      tx->Stage(tmp, path);  // renamed when the whole command has succeeded
    } else {
      fs::rename(tmp, path, ec);
      if (ec) throw InputError(path.string(), fmt::format("cannot write file ({})", ec.message()));
    }
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
}

void WriteFileAtomically(const fs::path& path, const std::string& content) {
  WriteAtomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw InputError(path.string(), "cannot open for writing");
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.close();
    if (!out) throw InputError(path.string(), "write failed (disk full?)");
  });
}

std::string ReadFile(const fs::path& path) {
  RequireReadableFile(path);
  std::ifstream in(path, std::ios::binary);
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) throw InputError(path.string(), "read failed");
  return buffer.str();
}

bool NaturalLess(const std::string& a, const std::string& b) {
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit(static_cast<unsigned char>(a[i])) && std::isdigit(static_cast<unsigned char>(b[j]))) {
      std::size_t i2 = i, j2 = j;
      while (i2 < a.size() && std::isdigit(static_cast<unsigned char>(a[i2]))) ++i2;
      while (j2 < b.size() && std::isdigit(static_cast<unsigned char>(b[j2]))) ++j2;
      std::string na = a.substr(i, i2 - i), nb = b.substr(j, j2 - j);
      na.erase(0, std::min(na.find_first_not_of('0'), na.size()));
      nb.erase(0, std::min(nb.find_first_not_of('0'), nb.size()));
      if (na.size() != nb.size()) return na.size() < nb.size();
      if (na != nb) return na < nb;
      i = i2;
      j = j2;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

std::vector<fs::path> ExpandFileList(const std::vector<std::string>& patterns) {
  std::vector<fs::path> files;
  for (const auto& pattern : patterns) {
    if (pattern.find_first_of("*?[") == std::string::npos) {
      RequireReadableFile(pattern);
      files.emplace_back(pattern);
      continue;
    }
    glob_t g{};
    const int rc = glob(pattern.c_str(), 0, nullptr, &g);
    std::vector<std::string> matches;
    if (rc == 0) {
      for (std::size_t k = 0; k < g.gl_pathc; ++k) matches.emplace_back(g.gl_pathv[k]);
    }
    globfree(&g);
    if (matches.empty()) throw InputError(pattern, "pattern matches no file");
    std::sort(matches.begin(), matches.end(), NaturalLess);
    for (auto& m : matches) files.emplace_back(m);
  }
  return files;
}

}  // namespace vitrine

#pragma once
// File-system helpers: input checks that name the file, atomic writes, globs.
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace vitrine {

namespace fs = std::filesystem;

// Throws InputError unless `path` is an existing regular, readable file.
void RequireReadableFile(const fs::path& path);

// Creates `dir` (and parents); throws InputError naming it on failure. Folders it
// creates while an OutputTransaction is open are removed again on rollback if empty.
void EnsureDirectory(const fs::path& dir);

// Writes a file atomically: `write` gets a temporary path in the same folder
// (same extension, so format-by-extension writers work) and must create it;
// on success it is renamed over `path`, on any exception it is removed and the
// previous content of `path` is left untouched. While an OutputTransaction is open
// the rename waits for its Commit() (whole-command atomicity, output_transaction.h).
// A `path` that is an existing folder is refused before anything is written.
void WriteAtomically(const fs::path& path, const std::function<void(const fs::path& tmp)>& write);

// Writes a text/binary blob atomically.
void WriteFileAtomically(const fs::path& path, const std::string& content);

// Reads a whole file; throws InputError naming it when it cannot be read.
std::string ReadFile(const fs::path& path);

// Expands each pattern (shell glob with * ? [..]) to sorted matching files,
// in natural order (img2 before img10). A pattern without wildcards must name
// an existing file. Throws InputError for a pattern that matches nothing.
std::vector<fs::path> ExpandFileList(const std::vector<std::string>& patterns);

// "a2" < "a10": compares digit runs by value.
bool NaturalLess(const std::string& a, const std::string& b);

}  // namespace vitrine

#include "vitrine/server/store.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sodium.h>
#include <sqlite3.h>
#include <unistd.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <random>

namespace vitrine::server {
namespace {

using json = nlohmann::json;

double UnixNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Versioned migrations: migration i brings the schema from version i to i + 1. Append only; never edit a
// migration that has shipped (a store at version i has run exactly the first i of them).
const char* const kMigrations[] = {
    // 1: the initial schema.
    R"sql(
CREATE TABLE museum (
  id INTEGER PRIMARY KEY CHECK (id = 1),
  name TEXT NOT NULL DEFAULT '',
  introduction TEXT NOT NULL DEFAULT '',
  floor_plan_asset TEXT NOT NULL DEFAULT '',
  floor_plan_scale REAL NOT NULL DEFAULT 0,
  updated_at REAL NOT NULL DEFAULT 0
);
CREATE TABLE zones (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL,
  polygon TEXT NOT NULL,
  updated_at REAL NOT NULL
);
CREATE TABLE assets (
  id TEXT PRIMARY KEY,
  name TEXT NOT NULL,
  media_type TEXT NOT NULL,
  size INTEGER NOT NULL,
  created_at REAL NOT NULL,
  uploaded_by INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE exhibits (
  id INTEGER PRIMARY KEY,
  title TEXT NOT NULL,
  period TEXT NOT NULL DEFAULT '',
  material TEXT NOT NULL DEFAULT '',
  dimensions TEXT NOT NULL DEFAULT '[0,0,0]',
  facts TEXT NOT NULL DEFAULT '[]',
  background TEXT NOT NULL DEFAULT '',
  craftsmanship TEXT NOT NULL DEFAULT '',
  media TEXT NOT NULL DEFAULT '[]',
  model_asset TEXT NOT NULL DEFAULT '',
  zone_id INTEGER REFERENCES zones(id) ON DELETE SET NULL,
  position TEXT NOT NULL DEFAULT '[0,0,0]',
  yaw_deg REAL NOT NULL DEFAULT 0,
  version INTEGER NOT NULL DEFAULT 1,
  updated_at REAL NOT NULL
);
CREATE TABLE twin_objects (
  id TEXT PRIMARY KEY,
  class TEXT NOT NULL,
  mobility TEXT NOT NULL,
  x REAL NOT NULL,
  y REAL NOT NULL,
  yaw_deg REAL,
  first_seen REAL NOT NULL,
  last_seen REAL NOT NULL,
  source TEXT NOT NULL DEFAULT ''
);
CREATE TABLE pose_history (
  object_id TEXT NOT NULL,
  t REAL NOT NULL,
  x REAL NOT NULL,
  y REAL NOT NULL,
  yaw_deg REAL
);
CREATE INDEX pose_history_t ON pose_history(t);
CREATE INDEX pose_history_object_t ON pose_history(object_id, t);
CREATE TABLE users (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL UNIQUE,
  role TEXT NOT NULL CHECK (role IN ('visitor', 'curator', 'admin')),
  password_hash TEXT NOT NULL,
  created_at REAL NOT NULL
);
CREATE TABLE tokens (
  id INTEGER PRIMARY KEY,
  hash TEXT NOT NULL UNIQUE,
  user_id INTEGER REFERENCES users(id) ON DELETE CASCADE,
  role TEXT NOT NULL CHECK (role IN ('visitor', 'curator', 'admin')),
  created_at REAL NOT NULL,
  expires_at REAL NOT NULL
);
CREATE INDEX tokens_expires ON tokens(expires_at);
CREATE TABLE survey_responses (
  id INTEGER PRIMARY KEY,
  token_id INTEGER NOT NULL UNIQUE,
  answers TEXT NOT NULL,
  created_at REAL NOT NULL
);
)sql",
};
constexpr int kMigrationCount = static_cast<int>(sizeof(kMigrations) / sizeof(kMigrations[0]));

// Writes `content` to `path` so that after return it is on disk under that name: a temporary file
// beside it, fsync, rename, fsync of the folder. (Not core's WriteFileAtomically: those join the
// command's output transaction and are only renamed when the command ends; a server commits now.)
void WriteDurably(const std::filesystem::path& path, const std::string& content) {
  std::filesystem::create_directories(path.parent_path());
  std::mt19937_64 rng{std::random_device{}()};
  const std::filesystem::path tmp = path.parent_path() / fmt::format(".{}.{:016x}.tmp", path.filename().string(), rng());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) throw StoreError(fmt::format("{}: cannot create ({})", tmp.string(), std::strerror(errno)));
  size_t done = 0;
  bool ok = true;
  while (done < content.size()) {
    const ssize_t n = ::write(fd, content.data() + done, content.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      ok = false;
      break;
    }
    done += static_cast<size_t>(n);
  }
  ok = ok && ::fsync(fd) == 0;
  ::close(fd);
  if (!ok || std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw StoreError(fmt::format("{}: cannot write ({})", path.string(), std::strerror(err)));
  }
  const int dir = ::open(path.parent_path().c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
}

std::string Sha256Hex(const std::string& content) {
  unsigned char digest[crypto_hash_sha256_BYTES];
  crypto_hash_sha256(digest, reinterpret_cast<const unsigned char*>(content.data()), content.size());
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (unsigned char c : digest) {
    out += hex[c >> 4];
    out += hex[c & 15];
  }
  return out;
}

bool IsHexId(const std::string& id) {
  if (id.size() != 64) return false;
  for (char c : id) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

json Vec3Json(const Vec3& v) { return json::array({v.x, v.y, v.z}); }
Vec3 Vec3From(const std::string& text) {
  const json j = json::parse(text);
  return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()};
}

}  // namespace

// A prepared statement: bind by position (1-based), step, read columns; finalised on destruction.
class Store::Statement {
 public:
  Statement(sqlite3* db, const char* sql) : db_(db) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) {
      throw StoreError(fmt::format("store: cannot prepare '{}': {}", sql, sqlite3_errmsg(db)));
    }
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  Statement& Bind(int i, int64_t v) { return Check(sqlite3_bind_int64(stmt_, i, v)); }
  Statement& Bind(int i, int v) { return Bind(i, static_cast<int64_t>(v)); }
  Statement& Bind(int i, double v) { return Check(sqlite3_bind_double(stmt_, i, v)); }
  Statement& Bind(int i, const std::string& v) {
    return Check(sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
  }
  Statement& Bind(int i, const char* v) { return Bind(i, std::string(v)); }
  Statement& BindNull(int i) { return Check(sqlite3_bind_null(stmt_, i)); }
  Statement& Bind(int i, const std::optional<double>& v) { return v ? Bind(i, *v) : BindNull(i); }
  Statement& Bind(int i, const std::optional<int64_t>& v) { return v ? Bind(i, *v) : BindNull(i); }

  // True while there is a row.
  bool Step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw StoreError(fmt::format("store: {}", sqlite3_errmsg(db_)));
  }
  // Runs to completion; returns the number of rows changed.
  int64_t Run() {
    while (Step()) {
    }
    return sqlite3_changes64(db_);
  }
  void Reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }
  int64_t Int(int c) const { return sqlite3_column_int64(stmt_, c); }
  double Real(int c) const { return sqlite3_column_double(stmt_, c); }
  bool IsNull(int c) const { return sqlite3_column_type(stmt_, c) == SQLITE_NULL; }
  std::optional<double> OptReal(int c) const { return IsNull(c) ? std::nullopt : std::optional<double>(Real(c)); }
  std::optional<int64_t> OptInt(int c) const { return IsNull(c) ? std::nullopt : std::optional<int64_t>(Int(c)); }
  std::string Text(int c) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, c));
    return p ? std::string(p, static_cast<size_t>(sqlite3_column_bytes(stmt_, c))) : std::string();
  }

 private:
  Statement& Check(int rc) {
    if (rc != SQLITE_OK) throw StoreError(fmt::format("store: bind: {}", sqlite3_errmsg(db_)));
    return *this;
  }
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
};

void StoreOptions::Check() const {
  ProblemList p("store options");
  p.Require(busy_timeout_ms >= 0, "busy timeout must be >= 0 ms");
  p.ThrowIfAny();
}

void Store::Exec(const char* sql) const {
  char* message = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &message) != SQLITE_OK) {
    const std::string text = message ? message : sqlite3_errmsg(db_);
    sqlite3_free(message);
    throw StoreError(fmt::format("{}: {}", path_.string(), text));
  }
}

// Runs f() inside BEGIN IMMEDIATE ... COMMIT (rolled back when f throws); the caller holds mutex_.
template <typename F>
auto Store::Transaction(F&& f) {
  Exec("BEGIN IMMEDIATE");
  try {
    if constexpr (std::is_void_v<decltype(f())>) {
      f();
      Exec("COMMIT");
    } else {
      auto result = f();
      Exec("COMMIT");
      return result;
    }
  } catch (...) {
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    throw;
  }
}

Store::Store(const std::filesystem::path& path, StoreOptions options) : path_(path), options_(std::move(options)) {
  options_.Check();
  if (sodium_init() < 0) throw StoreError("libsodium failed to initialise");
  asset_dir_ = options_.asset_dir.empty() ? std::filesystem::path(path_.string() + ".assets") : options_.asset_dir;
  std::error_code ec;
  if (std::filesystem::is_directory(path_, ec)) throw InputError(path_.string(), "is a folder, not a store file");
  const int rc = sqlite3_open_v2(path_.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                                 nullptr);
  if (rc != SQLITE_OK) {
    const std::string message = db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
    sqlite3_close(db_);
    db_ = nullptr;
    throw InputError(path_.string(), fmt::format("cannot open the store: {}", message));
  }
  try {
    sqlite3_busy_timeout(db_, options_.busy_timeout_ms);
    sqlite3_extended_result_codes(db_, 1);
    // journal_mode is the first statement that reads the file: a non-database fails here.
    {
      Statement s(db_, "PRAGMA journal_mode=WAL");
      if (!s.Step() || s.Text(0) != "wal") throw StoreError("cannot switch to WAL mode");
    }
    Exec("PRAGMA synchronous=FULL");
    Exec("PRAGMA foreign_keys=ON");
    Migrate();
  } catch (const StoreError& e) {
    sqlite3_close(db_);
    db_ = nullptr;
    std::string what = e.what();
    const std::string prefix = path_.string() + ": ";
    if (what.rfind(prefix, 0) == 0) what = what.substr(prefix.size());
    throw InputError(path_.string(), fmt::format("not a usable Vitrine store ({})", what));
  } catch (...) {
    sqlite3_close(db_);
    db_ = nullptr;
    throw;
  }
}

Store::~Store() {
  if (db_) {
    // Folds the WAL back into the database file so a cleanly closed store is one file.
    sqlite3_exec(db_, "PRAGMA wal_checkpoint(TRUNCATE)", nullptr, nullptr, nullptr);
    sqlite3_close(db_);
  }
}

void Store::Migrate() {
  std::lock_guard lock(mutex_);
  Statement get(db_, "PRAGMA user_version");
  get.Step();
  const int version = static_cast<int>(get.Int(0));
  get.Reset();
  if (version > kMigrationCount) {
    throw StoreError(fmt::format("schema version {} is newer than this Vitrine knows ({}): written by a newer version",
                                 version, kMigrationCount));
  }
  if (version == 0) {
    // A version-0 file must be empty: refuse to migrate someone else's SQLite database.
    Statement tables(db_, "SELECT count(*) FROM sqlite_master");
    tables.Step();
    if (tables.Int(0) != 0) throw StoreError("a SQLite database without Vitrine's schema");
    created_ = true;
  }
  for (int v = version; v < kMigrationCount; ++v) {
    Transaction([&] {
      Exec(kMigrations[v]);
      Exec(fmt::format("PRAGMA user_version={}", v + 1).c_str());
    });
  }
}

int Store::schema_version() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "PRAGMA user_version");
  s.Step();
  return static_cast<int>(s.Int(0));
}

int Store::LatestSchemaVersion() { return kMigrationCount; }

std::string Store::IntegrityCheck() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "PRAGMA integrity_check");
  std::string out;
  while (s.Step()) {
    if (!out.empty()) out += "; ";
    out += s.Text(0);
  }
  return out;
}

// ---- museum ----

Museum Store::GetMuseum() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT name, introduction, floor_plan_asset, floor_plan_scale, updated_at FROM museum WHERE id = 1");
  Museum m;
  if (s.Step()) m = {s.Text(0), s.Text(1), s.Text(2), s.Real(3), s.Real(4)};
  return m;
}

void Store::SetMuseum(const Museum& museum) {
  std::lock_guard lock(mutex_);
  Transaction([&] {
    Statement s(db_,
                "INSERT INTO museum (id, name, introduction, floor_plan_asset, floor_plan_scale, updated_at) "
                "VALUES (1, ?1, ?2, ?3, ?4, ?5) ON CONFLICT(id) DO UPDATE SET name = ?1, introduction = ?2, "
                "floor_plan_asset = ?3, floor_plan_scale = ?4, updated_at = ?5");
    s.Bind(1, museum.name).Bind(2, museum.introduction).Bind(3, museum.floor_plan_asset);
    s.Bind(4, museum.floor_plan_scale).Bind(5, UnixNow()).Run();
  });
}

// ---- zones ----

namespace {
std::string PolygonText(const std::vector<std::array<double, 2>>& polygon) {
  json j = json::array();
  for (const auto& p : polygon) j.push_back({p[0], p[1]});
  return j.dump();
}
std::vector<std::array<double, 2>> PolygonFrom(const std::string& text) {
  std::vector<std::array<double, 2>> out;
  for (const json& p : json::parse(text)) out.push_back({p.at(0).get<double>(), p.at(1).get<double>()});
  return out;
}
}  // namespace

int64_t Store::InsertZone(const Zone& zone) {
  std::lock_guard lock(mutex_);
  return Transaction([&] {
    Statement s(db_, "INSERT INTO zones (name, polygon, updated_at) VALUES (?1, ?2, ?3)");
    s.Bind(1, zone.name).Bind(2, PolygonText(zone.polygon)).Bind(3, UnixNow()).Run();
    return static_cast<int64_t>(sqlite3_last_insert_rowid(db_));
  });
}

bool Store::UpdateZone(const Zone& zone) {
  std::lock_guard lock(mutex_);
  return Transaction([&] {
    Statement s(db_, "UPDATE zones SET name = ?2, polygon = ?3, updated_at = ?4 WHERE id = ?1");
    return s.Bind(1, zone.id).Bind(2, zone.name).Bind(3, PolygonText(zone.polygon)).Bind(4, UnixNow()).Run() == 1;
  });
}

bool Store::DeleteZone(int64_t id) {
  std::lock_guard lock(mutex_);
  return Transaction([&] {
    Statement s(db_, "DELETE FROM zones WHERE id = ?1");
    return s.Bind(1, id).Run() == 1;
  });
}

std::optional<Zone> Store::GetZone(int64_t id) const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, name, polygon, updated_at FROM zones WHERE id = ?1");
  s.Bind(1, id);
  if (!s.Step()) return std::nullopt;
  return Zone{s.Int(0), s.Text(1), PolygonFrom(s.Text(2)), s.Real(3)};
}

std::vector<Zone> Store::ListZones() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, name, polygon, updated_at FROM zones ORDER BY id");
  std::vector<Zone> out;
  while (s.Step()) out.push_back({s.Int(0), s.Text(1), PolygonFrom(s.Text(2)), s.Real(3)});
  return out;
}

// ---- exhibits ----

namespace {
constexpr const char* kExhibitColumns =
    "id, title, period, material, dimensions, facts, background, craftsmanship, media, model_asset, zone_id, "
    "position, yaw_deg, version, updated_at";

template <typename S>
Exhibit ExhibitFrom(const S& s) {
  Exhibit e;
  e.id = s.Int(0);
  e.title = s.Text(1);
  e.period = s.Text(2);
  e.material = s.Text(3);
  e.dimensions_m = Vec3From(s.Text(4));
  e.facts = json::parse(s.Text(5)).template get<std::vector<std::string>>();
  e.background = s.Text(6);
  e.craftsmanship = s.Text(7);
  e.media = json::parse(s.Text(8)).template get<std::vector<std::string>>();
  e.model_asset = s.Text(9);
  e.zone_id = s.OptInt(10);
  e.position = Vec3From(s.Text(11));
  e.yaw_deg = s.Real(12);
  e.version = s.Int(13);
  e.updated_at = s.Real(14);
  return e;
}

template <typename S>
void BindExhibit(S& s, const Exhibit& e) {
  s.Bind(2, e.title).Bind(3, e.period).Bind(4, e.material).Bind(5, Vec3Json(e.dimensions_m).dump());
  s.Bind(6, json(e.facts).dump()).Bind(7, e.background).Bind(8, e.craftsmanship).Bind(9, json(e.media).dump());
  s.Bind(10, e.model_asset).Bind(11, e.zone_id).Bind(12, Vec3Json(e.position).dump()).Bind(13, e.yaw_deg);
  s.Bind(14, UnixNow());
}
}  // namespace

int64_t Store::InsertExhibit(const Exhibit& exhibit) {
  std::lock_guard lock(mutex_);
  return Transaction([&] {
    Statement s(db_,
                "INSERT INTO exhibits (title, period, material, dimensions, facts, background, craftsmanship, media, "
                "model_asset, zone_id, position, yaw_deg, updated_at, version) "
                "VALUES (?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, 1)");
    BindExhibit(s, exhibit);
    s.Run();
    return static_cast<int64_t>(sqlite3_last_insert_rowid(db_));
  });
}

bool Store::UpdateExhibit(const Exhibit& exhibit, int64_t expected_version) {
  std::lock_guard lock(mutex_);
  return Transaction([&] {
    Statement s(db_,
                "UPDATE exhibits SET title = ?2, period = ?3, material = ?4, dimensions = ?5, facts = ?6, "
                "background = ?7, craftsmanship = ?8, media = ?9, model_asset = ?10, zone_id = ?11, position = ?12, "
                "yaw_deg = ?13, updated_at = ?14, version = version + 1 WHERE id = ?1 AND (?15 < 0 OR version = ?15)");
    s.Bind(1, exhibit.id);
    BindExhibit(s, exhibit);
    s.Bind(15, expected_version);
    return s.Run() == 1;
  });
}

bool Store::DeleteExhibit(int64_t id) {
  std::lock_guard lock(mutex_);
  return Transaction([&] {
    Statement s(db_, "DELETE FROM exhibits WHERE id = ?1");
    return s.Bind(1, id).Run() == 1;
  });
}

std::optional<Exhibit> Store::GetExhibit(int64_t id) const {
  std::lock_guard lock(mutex_);
  Statement s(db_, fmt::format("SELECT {} FROM exhibits WHERE id = ?1", kExhibitColumns).c_str());
  s.Bind(1, id);
  if (!s.Step()) return std::nullopt;
  return ExhibitFrom(s);
}

std::vector<Exhibit> Store::ListExhibits() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, fmt::format("SELECT {} FROM exhibits ORDER BY id", kExhibitColumns).c_str());
  std::vector<Exhibit> out;
  while (s.Step()) out.push_back(ExhibitFrom(s));
  return out;
}

// ---- assets ----

std::filesystem::path Store::AssetPath(const std::string& id) const {
  if (!IsHexId(id)) throw StoreError(fmt::format("'{}' is not an asset id", id));
  return asset_dir_ / id.substr(0, 2) / id;
}

Asset Store::AddAsset(const std::string& content, const std::string& name, const std::string& media_type,
                      int64_t user_id) {
  const std::string id = Sha256Hex(content);
  if (auto existing = GetAsset(id)) return *existing;
  // The file first (content-addressed, so a crash before the row leaves only an unreferenced file that
  // the next upload of the same content overwrites with the same bytes).
  WriteDurably(AssetPath(id), content);
  std::lock_guard lock(mutex_);
  Asset a{id, name, media_type, static_cast<int64_t>(content.size()), UnixNow(), user_id};
  Transaction([&] {
    Statement s(db_,
                "INSERT INTO assets (id, name, media_type, size, created_at, uploaded_by) VALUES (?1, ?2, ?3, ?4, ?5, ?6) "
                "ON CONFLICT(id) DO NOTHING");
    s.Bind(1, a.id).Bind(2, a.name).Bind(3, a.media_type).Bind(4, a.size).Bind(5, a.created_at).Bind(6, a.uploaded_by);
    s.Run();
  });
  return a;
}

std::optional<Asset> Store::GetAsset(const std::string& id) const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, name, media_type, size, created_at, uploaded_by FROM assets WHERE id = ?1");
  s.Bind(1, id);
  if (!s.Step()) return std::nullopt;
  return Asset{s.Text(0), s.Text(1), s.Text(2), s.Int(3), s.Real(4), s.Int(5)};
}

std::vector<Asset> Store::ListAssets() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, name, media_type, size, created_at, uploaded_by FROM assets ORDER BY created_at, id");
  std::vector<Asset> out;
  while (s.Step()) out.push_back({s.Text(0), s.Text(1), s.Text(2), s.Int(3), s.Real(4), s.Int(5)});
  return out;
}

bool Store::AssetExists(const std::string& id) const { return GetAsset(id).has_value(); }

// ---- twin ----

void Store::ApplyTwinChanges(const std::vector<TwinObjectRow>& upserts, const std::vector<std::string>& removals,
                             const std::vector<PoseSample>& poses) {
  std::lock_guard lock(mutex_);
  Transaction([&] {
    Statement up(db_,
                 "INSERT INTO twin_objects (id, class, mobility, x, y, yaw_deg, first_seen, last_seen, source) "
                 "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9) ON CONFLICT(id) DO UPDATE SET class = ?2, mobility = ?3, "
                 "x = ?4, y = ?5, yaw_deg = ?6, last_seen = ?8, source = ?9");
    for (const TwinObjectRow& o : upserts) {
      up.Bind(1, o.id).Bind(2, o.object_class).Bind(3, o.mobility).Bind(4, o.x).Bind(5, o.y).Bind(6, o.yaw_deg);
      up.Bind(7, o.first_seen).Bind(8, o.last_seen).Bind(9, o.source).Run();
      up.Reset();
    }
    Statement del(db_, "DELETE FROM twin_objects WHERE id = ?1");
    for (const std::string& id : removals) {
      del.Bind(1, id).Run();
      del.Reset();
    }
    Statement pose(db_, "INSERT INTO pose_history (object_id, t, x, y, yaw_deg) VALUES (?1, ?2, ?3, ?4, ?5)");
    for (const PoseSample& p : poses) {
      pose.Bind(1, p.object_id).Bind(2, p.t).Bind(3, p.x).Bind(4, p.y).Bind(5, p.yaw_deg).Run();
      pose.Reset();
    }
  });
}

namespace {
constexpr const char* kTwinColumns = "id, class, mobility, x, y, yaw_deg, first_seen, last_seen, source";
template <typename S>
TwinObjectRow TwinFrom(const S& s) {
  return {s.Text(0), s.Text(1), s.Text(2), s.Real(3), s.Real(4), s.OptReal(5), s.Real(6), s.Real(7), s.Text(8)};
}
}  // namespace

std::optional<TwinObjectRow> Store::GetTwinObject(const std::string& id) const {
  std::lock_guard lock(mutex_);
  Statement s(db_, fmt::format("SELECT {} FROM twin_objects WHERE id = ?1", kTwinColumns).c_str());
  s.Bind(1, id);
  if (!s.Step()) return std::nullopt;
  return TwinFrom(s);
}

std::vector<TwinObjectRow> Store::ListTwinObjects() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, fmt::format("SELECT {} FROM twin_objects ORDER BY id", kTwinColumns).c_str());
  std::vector<TwinObjectRow> out;
  while (s.Step()) out.push_back(TwinFrom(s));
  return out;
}

std::vector<PoseSample> Store::PoseHistory(double from, double to, const std::string& object_id) const {
  std::lock_guard lock(mutex_);
  Statement s(db_,
              "SELECT object_id, t, x, y, yaw_deg FROM pose_history WHERE t >= ?1 AND t < ?2 AND (?3 = '' OR "
              "object_id = ?3) ORDER BY t, rowid");
  s.Bind(1, from).Bind(2, to).Bind(3, object_id);
  std::vector<PoseSample> out;
  while (s.Step()) out.push_back({s.Text(0), s.Real(1), s.Real(2), s.Real(3), s.OptReal(4)});
  return out;
}

int64_t Store::PoseSampleCount() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT count(*) FROM pose_history");
  s.Step();
  return s.Int(0);
}

// ---- users and tokens ----

int64_t Store::InsertUser(const std::string& name, const std::string& role, const std::string& password_hash) {
  std::lock_guard lock(mutex_);
  return Transaction([&] {
    Statement s(db_, "INSERT INTO users (name, role, password_hash, created_at) VALUES (?1, ?2, ?3, ?4)");
    s.Bind(1, name).Bind(2, role).Bind(3, password_hash).Bind(4, UnixNow()).Run();
    return static_cast<int64_t>(sqlite3_last_insert_rowid(db_));
  });
}

namespace {
template <typename S>
User UserFrom(const S& s) {
  return {s.Int(0), s.Text(1), s.Text(2), s.Text(3), s.Real(4)};
}
}  // namespace

std::optional<User> Store::FindUser(const std::string& name) const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, name, role, password_hash, created_at FROM users WHERE name = ?1");
  s.Bind(1, name);
  if (!s.Step()) return std::nullopt;
  return UserFrom(s);
}

std::optional<User> Store::GetUser(int64_t id) const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, name, role, password_hash, created_at FROM users WHERE id = ?1");
  s.Bind(1, id);
  if (!s.Step()) return std::nullopt;
  return UserFrom(s);
}

std::vector<User> Store::ListUsers() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, name, role, password_hash, created_at FROM users ORDER BY id");
  std::vector<User> out;
  while (s.Step()) out.push_back(UserFrom(s));
  return out;
}

int64_t Store::UserCount() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT count(*) FROM users");
  s.Step();
  return s.Int(0);
}

int64_t Store::InsertToken(const TokenRow& token) {
  std::lock_guard lock(mutex_);
  return Transaction([&] {
    Statement s(db_, "INSERT INTO tokens (hash, user_id, role, created_at, expires_at) VALUES (?1, ?2, ?3, ?4, ?5)");
    s.Bind(1, token.hash).Bind(2, token.user_id).Bind(3, token.role).Bind(4, token.created_at);
    s.Bind(5, token.expires_at).Run();
    return static_cast<int64_t>(sqlite3_last_insert_rowid(db_));
  });
}

std::optional<TokenRow> Store::FindToken(const std::string& hash) const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, hash, user_id, role, created_at, expires_at FROM tokens WHERE hash = ?1");
  s.Bind(1, hash);
  if (!s.Step()) return std::nullopt;
  return TokenRow{s.Int(0), s.Text(1), s.OptInt(2), s.Text(3), s.Real(4), s.Real(5)};
}

bool Store::DeleteToken(const std::string& hash) {
  std::lock_guard lock(mutex_);
  return Transaction([&] {
    Statement s(db_, "DELETE FROM tokens WHERE hash = ?1");
    return s.Bind(1, hash).Run() == 1;
  });
}

int64_t Store::DeleteExpiredTokens(double now) {
  std::lock_guard lock(mutex_);
  return Transaction([&] {
    Statement s(db_, "DELETE FROM tokens WHERE expires_at <= ?1");
    return s.Bind(1, now).Run();
  });
}

// ---- survey ----

bool Store::InsertSurveyResponse(int64_t token_id, const std::string& answers_json) {
  std::lock_guard lock(mutex_);
  return Transaction([&] {
    Statement s(db_,
                "INSERT INTO survey_responses (token_id, answers, created_at) VALUES (?1, ?2, ?3) "
                "ON CONFLICT(token_id) DO NOTHING");
    return s.Bind(1, token_id).Bind(2, answers_json).Bind(3, UnixNow()).Run() == 1;
  });
}

std::vector<SurveyResponse> Store::ListSurveyResponses() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, token_id, answers, created_at FROM survey_responses ORDER BY id");
  std::vector<SurveyResponse> out;
  while (s.Step()) out.push_back({s.Int(0), s.Int(1), s.Text(2), s.Real(3)});
  return out;
}

}  // namespace vitrine::server

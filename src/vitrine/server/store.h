#pragma once
// The server's store: one SQLite file in WAL mode with versioned migrations (PRAGMA user_version).
// Museum, zones, exhibits, scene assets (metadata; the files live beside the store, named by their
// content hash), twin objects and their pose history, users, tokens and survey responses.
//
// Durability: every write is one transaction, committed with synchronous=FULL before the call
// returns, so a write that returned ("acknowledged") survives kill -9 and power loss, and a crash
// at any moment leaves the file consistent (the WAL is rolled forward or back on the next open).
// Thread-safe: one connection guarded by a mutex (SQLite serialises writers anyway).
#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "vitrine/core/error.h"

struct sqlite3;

namespace vitrine::server {

// A failure of the database itself (disk full, I/O error, a constraint the caller should have
// checked): not the client's fault.
class StoreError : public Error {
 public:
  using Error::Error;
};

struct Vec3 {
  double x = 0, y = 0, z = 0;
  bool operator==(const Vec3&) const = default;
};

struct Museum {
  std::string name;
  std::string introduction;
  std::string floor_plan_asset;  // asset id (content hash) of the floor plan image, "" none
  double floor_plan_scale = 0;   // metres per floor plan pixel (0: unknown)
  double updated_at = 0;         // unix seconds
  bool operator==(const Museum&) const = default;
};

struct Zone {
  int64_t id = 0;
  std::string name;
  std::vector<std::array<double, 2>> polygon;  // floor plan metres, counter-clockwise or not
  double updated_at = 0;
  bool operator==(const Zone&) const = default;
};

struct Exhibit {
  int64_t id = 0;
  std::string title, period, material;
  Vec3 dimensions_m;                  // width, height, depth (0: unknown)
  std::vector<std::string> facts;     // basic facts, one sentence each
  std::string background;             // historical background
  std::string craftsmanship;
  std::vector<std::string> media;     // asset ids (images, videos)
  std::string model_asset;            // asset id of the 3D model (glb/PLY), "" none
  std::optional<int64_t> zone_id;
  Vec3 position;                      // in the room (m)
  double yaw_deg = 0;                 // orientation about the vertical axis
  int64_t version = 0;                // incremented on every update (optimistic concurrency)
  double updated_at = 0;
  bool operator==(const Exhibit&) const = default;
};

struct Asset {
  std::string id;          // lower-case hex SHA-256 of the content
  std::string name;        // the uploaded file name (display only)
  std::string media_type;  // detected from the content
  int64_t size = 0;
  double created_at = 0;
  int64_t uploaded_by = 0;  // user id (0: the server itself)
  bool operator==(const Asset&) const = default;
};

struct TwinObjectRow {
  std::string id;  // "twin/17"
  std::string object_class;
  std::string mobility;  // movable | partially_movable | immovable
  double x = 0, y = 0;
  std::optional<double> yaw_deg;
  double first_seen = 0, last_seen = 0;  // twin clock (s)
  std::string source;                    // camera / source name
  bool operator==(const TwinObjectRow&) const = default;
};

struct PoseSample {
  std::string object_id;
  double t = 0, x = 0, y = 0;
  std::optional<double> yaw_deg;
};

struct User {
  int64_t id = 0;
  std::string name;
  std::string role;           // visitor | curator | admin
  std::string password_hash;  // libsodium crypto_pwhash_str output
  double created_at = 0;
};

struct TokenRow {
  int64_t id = 0;
  std::string hash;                // hex hash of the opaque token (the token itself is never stored)
  std::optional<int64_t> user_id;  // none: an anonymous visit token
  std::string role;
  double created_at = 0, expires_at = 0;
};

struct SurveyResponse {
  int64_t id = 0;
  int64_t token_id = 0;   // the visit token it was submitted with (one response per token)
  std::string answers_json;  // {"Q1": 4, ..., "age": 31}
  double created_at = 0;
};

struct StoreOptions {
  // Where asset files go; empty: "<store file>.assets" beside the store.
  std::filesystem::path asset_dir;
  // SQLite busy timeout (another process holding the write lock), ms.
  int busy_timeout_ms = 5000;
  void Check() const;
};

class Store {
 public:
  // Opens (creating when missing) and migrates the store. Throws InputError naming the file when it
  // is not a SQLite database, is corrupt or was written by a newer Vitrine (unknown schema version).
  explicit Store(const std::filesystem::path& path, StoreOptions options = {});
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  // Schema version after migrations (the number of migrations applied).
  int schema_version() const;
  static int LatestSchemaVersion();
  const std::filesystem::path& path() const { return path_; }
  const std::filesystem::path& asset_dir() const { return asset_dir_; }
  // PRAGMA integrity_check: "ok" or the problems found.
  std::string IntegrityCheck() const;
  // True when this open created the file (no schema before).
  bool created() const { return created_; }

  // Museum (a single row; default-constructed until first set).
  Museum GetMuseum() const;
  void SetMuseum(const Museum& museum);

  // Zones.
  int64_t InsertZone(const Zone& zone);
  bool UpdateZone(const Zone& zone);  // false: no such id
  bool DeleteZone(int64_t id);        // exhibits in it are left without a zone
  std::optional<Zone> GetZone(int64_t id) const;
  std::vector<Zone> ListZones() const;

  // Exhibits. UpdateExhibit with expected_version >= 0 only updates when the stored version matches
  // (returns false otherwise or when the id is unknown); the stored version is incremented.
  int64_t InsertExhibit(const Exhibit& exhibit);
  bool UpdateExhibit(const Exhibit& exhibit, int64_t expected_version = -1);
  bool DeleteExhibit(int64_t id);
  std::optional<Exhibit> GetExhibit(int64_t id) const;
  std::vector<Exhibit> ListExhibits() const;

  // Assets: the bytes are written (atomically, fsynced) to asset_dir/<id[0:2]>/<id> before the row is
  // committed. Adding content that exists already returns the existing asset.
  Asset AddAsset(const std::string& content, const std::string& name, const std::string& media_type, int64_t user_id);
  std::optional<Asset> GetAsset(const std::string& id) const;
  std::vector<Asset> ListAssets() const;
  bool AssetExists(const std::string& id) const;
  std::filesystem::path AssetPath(const std::string& id) const;

  // Twin objects: upserts/removals plus their pose samples, in one transaction.
  void ApplyTwinChanges(const std::vector<TwinObjectRow>& upserts, const std::vector<std::string>& removals,
                        const std::vector<PoseSample>& poses);
  std::optional<TwinObjectRow> GetTwinObject(const std::string& id) const;
  std::vector<TwinObjectRow> ListTwinObjects() const;
  // Pose samples with from <= t < to, in time order (all objects, or one).
  std::vector<PoseSample> PoseHistory(double from, double to, const std::string& object_id = "") const;
  int64_t PoseSampleCount() const;

  // Users.
  int64_t InsertUser(const std::string& name, const std::string& role, const std::string& password_hash);
  std::optional<User> FindUser(const std::string& name) const;
  std::optional<User> GetUser(int64_t id) const;
  std::vector<User> ListUsers() const;
  int64_t UserCount() const;

  // Tokens (by hash).
  int64_t InsertToken(const TokenRow& token);
  std::optional<TokenRow> FindToken(const std::string& hash) const;
  bool DeleteToken(const std::string& hash);
  int64_t DeleteExpiredTokens(double now);

  // Survey responses: false when the token has a response already.
  bool InsertSurveyResponse(int64_t token_id, const std::string& answers_json);
  std::vector<SurveyResponse> ListSurveyResponses() const;

 private:
  class Statement;
  void Exec(const char* sql) const;
  void Migrate();
  template <typename F>
  auto Transaction(F&& f);

  std::filesystem::path path_;
  StoreOptions options_;
  std::filesystem::path asset_dir_;
  sqlite3* db_ = nullptr;
  mutable std::mutex mutex_;
  bool created_ = false;
};

}  // namespace vitrine::server

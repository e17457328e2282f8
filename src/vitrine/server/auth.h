#pragma once
// Users, roles and tokens. Passwords are hashed with Argon2id (libsodium crypto_pwhash_str); bearer
// tokens are 256 random bits, handed out once and stored only as their BLAKE2b hash, with an expiry.
// Visitors need no account: POST /api/v1/visits hands out a visit token (role visitor) that may submit
// one survey response. Failed logins are rate limited per user name and per client address.
// Times are passed in (unix seconds), so tests drive a fake clock.
#include <cstdint>
#include <map>
#include <mutex>
#include <optional>
#include <string>

#include "vitrine/server/store.h"

namespace vitrine::server {

enum class Role { kVisitor = 0, kCurator = 1, kAdmin = 2 };
const char* RoleName(Role role);
std::optional<Role> ParseRole(const std::string& name);

// Argon2id cost; the defaults are libsodium's "interactive" limits (64 MiB, 2 passes).
struct PasswordCost {
  unsigned long long opslimit = 2;
  size_t memlimit = 64ull << 20;
  // The cheapest libsodium allows (tests).
  static PasswordCost Minimum();
  void Check() const;
};

std::string HashPassword(const std::string& password, const PasswordCost& cost = {});
bool VerifyPassword(const std::string& hash, const std::string& password);

struct AuthOptions {
  PasswordCost cost;
  double session_ttl_s = 12 * 3600;  // curator/admin tokens
  double visit_ttl_s = 24 * 3600;    // visit tokens
  int max_failures = 5;              // failed logins per name (and per client) within the window...
  double failure_window_s = 300;     // ...before further attempts are refused for the rest of it
  size_t min_password_length = 10;
  void Check() const;
};

struct Principal {
  int64_t token_id = 0;
  std::optional<int64_t> user_id;  // none: a visit token
  std::string user_name;           // "" for a visit
  Role role = Role::kVisitor;
  double expires_at = 0;
};

struct IssuedToken {
  std::string token;  // the bearer token: shown once, never stored
  Role role = Role::kVisitor;
  double expires_at = 0;
};

// Why a login failed (the API maps these to 401 / 429).
class LoginError : public Error {
 public:
  LoginError(std::string message, double retry_after_s) : Error(std::move(message)), retry_after_s_(retry_after_s) {}
  double retry_after_s() const { return retry_after_s_; }  // > 0: rate limited

 private:
  double retry_after_s_;
};

class Auth {
 public:
  Auth(Store& store, AuthOptions options = {});

  // When the store has no users: creates `name` as admin with a random password and returns the
  // password (to print once); otherwise nothing.
  std::optional<std::string> InitAdmin(const std::string& name = "admin");
  // Throws OptionsError naming the field ("name", "password", "role") for invalid input; StoreError
  // when the name is taken (check FindUser first for a friendly message).
  int64_t CreateUser(const std::string& name, const std::string& password, Role role);

  // Checks the password (constant work whether or not the user exists) and issues a session token.
  // Throws LoginError for a wrong name/password or when rate limited; `client` is the remote address.
  IssuedToken Login(const std::string& name, const std::string& password, const std::string& client, double now);
  IssuedToken CreateVisit(double now);
  // The principal behind a bearer token, or nullopt when unknown or expired.
  std::optional<Principal> Authenticate(const std::string& token, double now) const;
  bool Logout(const std::string& token);

  static std::string TokenHash(const std::string& token);
  const AuthOptions& options() const { return options_; }

 private:
  IssuedToken Issue(std::optional<int64_t> user_id, Role role, double ttl, double now);
  // Failures within the window for `key`; drops older ones.
  int RecentFailures(const std::string& key, double now);

  Store& store_;
  AuthOptions options_;
  std::string dummy_hash_;  // verified against for unknown names, so timing does not tell names apart
  std::mutex mutex_;
  std::map<std::string, std::vector<double>> failures_;  // "name:..." / "client:..." -> failure times
};

}  // namespace vitrine::server

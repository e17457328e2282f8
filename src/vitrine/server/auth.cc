#include "vitrine/server/auth.h"

#include <fmt/format.h>
#include <sodium.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <vector>
#include <cmath>

namespace vitrine::server {
namespace {

std::string Hex(const unsigned char* data, size_t n) {
  static const char* digits = "0123456789abcdef";
  std::string out;
  out.reserve(2 * n);
  for (size_t i = 0; i < n; ++i) {
    out += digits[data[i] >> 4];
    out += digits[data[i] & 15];
  }
  return out;
}

// URL-safe base64 without padding of `n` random bytes.
std::string RandomText(size_t n) {
  std::vector<unsigned char> bytes(n);
  randombytes_buf(bytes.data(), n);
  std::string out(sodium_base64_ENCODED_LEN(n, sodium_base64_VARIANT_URLSAFE_NO_PADDING), '\0');
  sodium_bin2base64(out.data(), out.size(), bytes.data(), n, sodium_base64_VARIANT_URLSAFE_NO_PADDING);
  out.resize(std::strlen(out.c_str()));
  return out;
}

constexpr size_t kMaxFailureKeys = 10000;  // bounded memory under a flood of distinct names

}  // namespace

const char* RoleName(Role role) {
  switch (role) {
    case Role::kVisitor: return "visitor";
    case Role::kCurator: return "curator";
    case Role::kAdmin: return "admin";
  }
  return "visitor";
}

std::optional<Role> ParseRole(const std::string& name) {
  if (name == "visitor") return Role::kVisitor;
  if (name == "curator") return Role::kCurator;
  if (name == "admin") return Role::kAdmin;
  return std::nullopt;
}

PasswordCost PasswordCost::Minimum() {
  return {crypto_pwhash_OPSLIMIT_MIN, crypto_pwhash_MEMLIMIT_MIN};
}

void PasswordCost::Check() const {
  ProblemList p("password cost");
  p.Require(opslimit >= crypto_pwhash_OPSLIMIT_MIN && opslimit <= crypto_pwhash_OPSLIMIT_MAX, "opslimit out of range");
  p.Require(memlimit >= crypto_pwhash_MEMLIMIT_MIN && memlimit <= (4ull << 30), "memlimit out of range (8 KiB - 4 GiB)");
  p.ThrowIfAny();
}

std::string HashPassword(const std::string& password, const PasswordCost& cost) {
  if (sodium_init() < 0) throw Error("libsodium failed to initialise");
  char out[crypto_pwhash_STRBYTES];
  if (crypto_pwhash_str_alg(out, password.data(), password.size(), cost.opslimit, cost.memlimit,
                            crypto_pwhash_ALG_ARGON2ID13) != 0) {
    throw Error("password hashing ran out of memory");
  }
  return out;
}

bool VerifyPassword(const std::string& hash, const std::string& password) {
  if (hash.size() >= crypto_pwhash_STRBYTES) return false;
  return crypto_pwhash_str_verify(hash.c_str(), password.data(), password.size()) == 0;
}

void AuthOptions::Check() const {
  cost.Check();
  ProblemList p("auth options");
  p.Require(session_ttl_s > 0 && std::isfinite(session_ttl_s), "session lifetime must be > 0");
  p.Require(visit_ttl_s > 0 && std::isfinite(visit_ttl_s), "visit lifetime must be > 0");
  p.Require(max_failures >= 1, "max failures must be >= 1");
  p.Require(failure_window_s > 0 && std::isfinite(failure_window_s), "failure window must be > 0");
  p.ThrowIfAny();
}

Auth::Auth(Store& store, AuthOptions options) : store_(store), options_(std::move(options)) {
  options_.Check();
  if (sodium_init() < 0) throw Error("libsodium failed to initialise");
  dummy_hash_ = HashPassword(RandomText(16), options_.cost);
}

std::string Auth::TokenHash(const std::string& token) {
  unsigned char digest[32];
  crypto_generichash(digest, sizeof digest, reinterpret_cast<const unsigned char*>(token.data()), token.size(), nullptr,
                     0);
  return Hex(digest, sizeof digest);
}

std::optional<std::string> Auth::InitAdmin(const std::string& name) {
  if (store_.UserCount() > 0) return std::nullopt;
  const std::string password = RandomText(18);  // 24 characters, 144 bits
  CreateUser(name, password, Role::kAdmin);
  return password;
}

int64_t Auth::CreateUser(const std::string& name, const std::string& password, Role role) {
  if (name.empty() || name.size() > 64) throw OptionsError("name: must be 1-64 characters");
  for (unsigned char c : name) {
    if (!(std::isalnum(c) || c == '_' || c == '-' || c == '.' || c == '@')) {
      throw OptionsError("name: only letters, digits and _ - . @ are allowed");
    }
  }
  if (password.size() < options_.min_password_length) {
    throw OptionsError(fmt::format("password: must be at least {} characters", options_.min_password_length));
  }
  if (password.size() > 1024) throw OptionsError("password: at most 1024 characters");
  return store_.InsertUser(name, RoleName(role), HashPassword(password, options_.cost));
}

int Auth::RecentFailures(const std::string& key, double now) {
  auto it = failures_.find(key);
  if (it == failures_.end()) return 0;
  auto& times = it->second;
  times.erase(std::remove_if(times.begin(), times.end(), [&](double t) { return t <= now - options_.failure_window_s; }),
              times.end());
  if (times.empty()) {
    failures_.erase(it);
    return 0;
  }
  return static_cast<int>(times.size());
}

IssuedToken Auth::Login(const std::string& name, const std::string& password, const std::string& client, double now) {
  const std::string name_key = "name:" + name, client_key = "client:" + client;
  {
    std::lock_guard lock(mutex_);
    for (const std::string* key : {&name_key, &client_key}) {
      if (RecentFailures(*key, now) >= options_.max_failures) {
        const double oldest = failures_[*key].front();
        throw LoginError("too many failed logins; try again later",
                         std::max(1.0, oldest + options_.failure_window_s - now));
      }
    }
  }
  const std::optional<User> user = store_.FindUser(name);
  // Unknown names cost the same hash verification as known ones.
  const bool ok = VerifyPassword(user ? user->password_hash : dummy_hash_, password) && user.has_value();
  if (!ok) {
    std::lock_guard lock(mutex_);
    if (failures_.size() >= kMaxFailureKeys) {
      for (auto it = failures_.begin(); it != failures_.end();) {
        const bool stale = it->second.empty() || it->second.back() <= now - options_.failure_window_s;
        it = stale ? failures_.erase(it) : std::next(it);
      }
    }
    if (failures_.size() < kMaxFailureKeys || failures_.count(name_key)) failures_[name_key].push_back(now);
    if (failures_.size() < kMaxFailureKeys || failures_.count(client_key)) failures_[client_key].push_back(now);
    throw LoginError("wrong user name or password", 0);
  }
  {
    std::lock_guard lock(mutex_);
    failures_.erase(name_key);
  }
  const Role role = ParseRole(user->role).value_or(Role::kVisitor);
  return Issue(user->id, role, options_.session_ttl_s, now);
}

IssuedToken Auth::CreateVisit(double now) { return Issue(std::nullopt, Role::kVisitor, options_.visit_ttl_s, now); }

IssuedToken Auth::Issue(std::optional<int64_t> user_id, Role role, double ttl, double now) {
  IssuedToken t;
  t.token = "vt_" + RandomText(32);
  t.role = role;
  t.expires_at = now + ttl;
  TokenRow row;
  row.hash = TokenHash(t.token);
  row.user_id = user_id;
  row.role = RoleName(role);
  row.created_at = now;
  row.expires_at = t.expires_at;
  store_.InsertToken(row);
  return t;
}

std::optional<Principal> Auth::Authenticate(const std::string& token, double now) const {
  if (token.size() < 4 || token.size() > 128) return std::nullopt;
  const std::optional<TokenRow> row = store_.FindToken(TokenHash(token));
  if (!row || row->expires_at <= now) return std::nullopt;
  Principal p;
  p.token_id = row->id;
  p.user_id = row->user_id;
  p.role = ParseRole(row->role).value_or(Role::kVisitor);
  p.expires_at = row->expires_at;
  if (row->user_id) {
    const std::optional<User> user = store_.GetUser(*row->user_id);
    if (!user) return std::nullopt;
    p.user_name = user->name;
    // A role changed since the token was issued: the lower of the two counts.
    p.role = std::min(p.role, ParseRole(user->role).value_or(Role::kVisitor));
  }
  return p;
}

bool Auth::Logout(const std::string& token) { return store_.DeleteToken(TokenHash(token)); }

}  // namespace vitrine::server

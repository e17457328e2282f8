#include "vitrine/server/auth.h"

#include <gtest/gtest.h>

#include "vitrine/testing/test_utils.h"

namespace vitrine::server {
namespace {

using vitrine::testing::TempDir;

AuthOptions FastOptions() {
  AuthOptions o;
  o.cost = PasswordCost::Minimum();
  return o;
}

TEST(Auth, PasswordsAreArgon2idAndVerify) {
  const std::string hash = HashPassword("correct horse battery", PasswordCost::Minimum());
  EXPECT_EQ(hash.rfind("$argon2id$", 0), 0u) << hash;
  EXPECT_TRUE(VerifyPassword(hash, "correct horse battery"));
  EXPECT_FALSE(VerifyPassword(hash, "correct horse batterz"));
  EXPECT_FALSE(VerifyPassword("not a hash", "x"));
  EXPECT_NE(HashPassword("same", PasswordCost::Minimum()), HashPassword("same", PasswordCost::Minimum()));  // salted
}

TEST(Auth, InitAdminOnlyOnAnEmptyStoreAndTokensAreStoredHashed) {
  TempDir dir;
  Store store(dir / "s.db");
  Auth auth(store, FastOptions());
  const auto password = auth.InitAdmin();
  ASSERT_TRUE(password);
  EXPECT_GE(password->size(), 20u);
  EXPECT_FALSE(auth.InitAdmin());  // only once
  const IssuedToken t = auth.Login("admin", *password, "127.0.0.1", 1000);
  EXPECT_EQ(t.role, Role::kAdmin);
  EXPECT_DOUBLE_EQ(t.expires_at, 1000 + auth.options().session_ttl_s);
  // The store holds the hash, not the token.
  EXPECT_FALSE(store.FindToken(t.token));
  EXPECT_TRUE(store.FindToken(Auth::TokenHash(t.token)));
  const auto p = auth.Authenticate(t.token, 1001);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->user_name, "admin");
  EXPECT_EQ(p->role, Role::kAdmin);
  // Expired, unknown, logged out.
  EXPECT_FALSE(auth.Authenticate(t.token, t.expires_at));
  EXPECT_FALSE(auth.Authenticate(t.token + "x", 1001));
  EXPECT_FALSE(auth.Authenticate("", 1001));
  EXPECT_TRUE(auth.Logout(t.token));
  EXPECT_FALSE(auth.Authenticate(t.token, 1001));
}

TEST(Auth, VisitTokensAreVisitorsWithoutAUser) {
  TempDir dir;
  Store store(dir / "s.db");
  Auth auth(store, FastOptions());
  const IssuedToken v = auth.CreateVisit(50);
  const auto p = auth.Authenticate(v.token, 60);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->role, Role::kVisitor);
  EXPECT_FALSE(p->user_id.has_value());
  EXPECT_NE(auth.CreateVisit(50).token, v.token);
}

TEST(Auth, CreateUserValidatesFields) {
  TempDir dir;
  Store store(dir / "s.db");
  Auth auth(store, FastOptions());
  EXPECT_THROW(auth.CreateUser("", "long enough password", Role::kCurator), OptionsError);
  EXPECT_THROW(auth.CreateUser("a b", "long enough password", Role::kCurator), OptionsError);
  EXPECT_THROW(auth.CreateUser("ada", "short", Role::kCurator), OptionsError);
  auth.CreateUser("ada", "long enough password", Role::kCurator);
  EXPECT_THROW(auth.CreateUser("ada", "long enough password", Role::kCurator), StoreError);
  EXPECT_EQ(auth.Login("ada", "long enough password", "c", 0).role, Role::kCurator);
  EXPECT_EQ(ParseRole("curator"), Role::kCurator);
  EXPECT_FALSE(ParseRole("root"));
}

TEST(Auth, FailedLoginsAreRateLimitedPerNameAndClient) {
  TempDir dir;
  Store store(dir / "s.db");
  AuthOptions o = FastOptions();
  o.max_failures = 3;
  o.failure_window_s = 100;
  Auth auth(store, o);
  auth.CreateUser("ada", "long enough password", Role::kCurator);
  for (int i = 0; i < 3; ++i) {
    try {
      auth.Login("ada", "wrong password!", "10.0.0.1", 10 + i);
      FAIL();
    } catch (const LoginError& e) {
      EXPECT_EQ(e.retry_after_s(), 0);
    }
  }
  // Locked for the name, even with the right password and from another client...
  try {
    auth.Login("ada", "long enough password", "10.0.0.2", 20);
    FAIL() << "not rate limited";
  } catch (const LoginError& e) {
    EXPECT_GT(e.retry_after_s(), 0);
    EXPECT_LE(e.retry_after_s(), 100);
  }
  // ...and for the client, even for another name.
  auth.CreateUser("bob", "another long password", Role::kCurator);
  EXPECT_THROW(auth.Login("bob", "another long password", "10.0.0.1", 20), LoginError);
  EXPECT_EQ(auth.Login("bob", "another long password", "10.0.0.3", 20).role, Role::kCurator);
  // After the window the right password works again.
  EXPECT_EQ(auth.Login("ada", "long enough password", "10.0.0.2", 111).role, Role::kCurator);
}

}  // namespace
}  // namespace vitrine::server

// `vitrine serve` as a user starts it: a real child process on an ephemeral loopback port, talked to
// over HTTP while it runs, stopped with SIGTERM; bad content folders, stores and options refused.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <regex>
#include <string>

#include "cli_test_util.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::clitest {
namespace {

using vitrine::testing::TempDir;

// One HTTP/1.0 GET on 127.0.0.1:port; the whole response ("" when the connection fails).
std::string Get(int port, const std::string& target) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return "";
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string response;
  timeval tv{10, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
    const std::string req = "GET " + target + " HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
    if (write(fd, req.data(), req.size()) == static_cast<ssize_t>(req.size())) {
      char buf[4096];
      for (ssize_t n; (n = read(fd, buf, sizeof buf)) > 0;) response.append(buf, static_cast<size_t>(n));
    }
  }
  close(fd);
  return response;
}

int PortOf(const std::string& out) {
  std::smatch m;
  return std::regex_search(out, m, std::regex("serving http://127\\.0\\.0\\.1:([0-9]+)/")) ? std::stoi(m[1]) : -1;
}

TEST(CliServe, ServesHealthAndTheWebRootThenStopsOnSigterm) {
  TempDir dir;
  WriteBytes(dir / "content" / "web" / "index.html", "<html>vitrine</html>");
  std::string health, index, traversal;
  const RunResult r = RunVitrineService(
      {"serve", "--content", (dir / "content").string(), "--port", "0", "--init-admin"}, "serving http://",
      [&](const std::string& out) {
        const int port = PortOf(out);
        ASSERT_GT(port, 0) << out;
        health = Get(port, "/api/v1/health");
        index = Get(port, "/");
        traversal = Get(port, "/../../etc/passwd");
      });
  ExpectSuccess(r);
  EXPECT_NE(health.find(" 200 "), std::string::npos) << health;
  EXPECT_NE(index.find("vitrine"), std::string::npos) << index;
  EXPECT_EQ(traversal.find("root:"), std::string::npos) << traversal;
  EXPECT_NE(r.out.find("one-time password"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(dir / "content" / "vitrine.db"));
  // The store is not new any more: no second admin password.
  const RunResult again = RunVitrineService({"serve", "--content", (dir / "content").string(), "--port", "0", "--init-admin"},
                                            "serving http://", [](const std::string&) {});
  ExpectSuccess(again);
  EXPECT_EQ(again.out.find("one-time password"), std::string::npos) << again.out;
}

TEST(CliServe, BadContentStoreAndOptionsAreRefused) {
  TempDir dir;
  ExpectRefusal(RunVitrine({"serve", "--content", (dir / "missing").string(), "--port", "0"}), 2, {"missing"});
  WriteBytes(dir / "c" / "web" / "index.html", "x");
  WriteBytes(dir / "notadb.db", "this is not an SQLite file, just text long enough to look like a header....");
  ExpectRefusal(RunVitrine({"serve", "--content", (dir / "c").string(), "--store", (dir / "notadb.db").string(), "--port", "0"}),
                2, {"notadb.db"});
  ExpectRefusal(RunVitrine({"serve", "--content", (dir / "c").string(), "--port", "70000"}), 3, {"--port"});
  ExpectRefusal(RunVitrine({"serve", "--content", (dir / "c").string(), "--port", "0", "--twin-source", "moon"}), 3,
                {"--twin-source"});
}

}  // namespace
}  // namespace vitrine::clitest

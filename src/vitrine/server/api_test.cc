// The REST API against a real server on loopback (ephemeral port).
#include <gtest/gtest.h>

#include <boost/beast/websocket.hpp>
#include <fstream>
#include <nlohmann/json.hpp>

#include "vitrine/server/server_test_util.h"
#include "vitrine/server/static_files.h"

namespace vitrine::server {
namespace {

using json = nlohmann::json;
using testing::Fetch;
using testing::RawExchange;
using testing::TestServer;

const std::map<std::string, std::string> kJson = {{"Content-Type", "application/json"}};

std::map<std::string, std::string> With(std::map<std::string, std::string> a, const std::map<std::string, std::string>& b) {
  a.insert(b.begin(), b.end());
  return a;
}

std::string Field(const testing::Reply& r) {
  const json j = json::parse(r.body, nullptr, false);
  return j.is_object() && j.contains("field") ? j["field"].get<std::string>() : "(no field: " + r.body + ")";
}

std::string PlyFile(int points) {
  std::string s = "ply\nformat ascii 1.0\nelement vertex " + std::to_string(points) +
                  "\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  for (int i = 0; i < points; ++i) s += std::to_string(i) + " 0 0\n";
  return s;
}

TEST(Api, HealthAnswersOnAnEphemeralPort) {
  TestServer server;
  ASSERT_GT(server.port(), 0);
  const auto r = Fetch(server.port(), "GET", "/api/v1/health");
  ASSERT_EQ(r.status, 200) << r.body;
  const json j = json::parse(r.body);
  EXPECT_EQ(j["status"], "ok");
  EXPECT_EQ(j["schema_version"], Store::LatestSchemaVersion());
  EXPECT_EQ(r.Header("content-type"), "application/json");
}

// Every route that writes, taken from the router itself (so a new endpoint is covered without editing
// this test): anonymous gets 401, a visit token 403 — except the few a visitor may use.
TEST(Api, EveryWriteEndpointIsRefusedForVisitors) {
  TestServer server;
  const auto visitor = server.Bearer(Role::kVisitor);
  const std::set<std::string> open_to_visitors = {"POST /api/v1/auth/login", "POST /api/v1/auth/logout",
                                                  "POST /api/v1/visits", "POST /api/v1/survey/responses"};
  int checked = 0;
  for (const std::string& route : server.router().Routes()) {
    const std::string method = route.substr(0, route.find(' '));
    std::string path = route.substr(route.find(' ') + 1);
    if (method == "GET" || open_to_visitors.count(route)) continue;
    for (size_t p; (p = path.find("{id}")) != std::string::npos;) path.replace(p, 4, "1");
    const auto anonymous = Fetch(server.port(), method, path, "{}", kJson);
    EXPECT_EQ(anonymous.status, 401) << route << ": " << anonymous.body;
    EXPECT_EQ(Field(anonymous), "authorization") << route;
    const auto as_visitor = Fetch(server.port(), method, path, "{}", With(kJson, visitor));
    EXPECT_EQ(as_visitor.status, 403) << route << ": " << as_visitor.body;
    EXPECT_EQ(Field(as_visitor), "authorization") << route;
    ++checked;
  }
  EXPECT_GE(checked, 9);
  // Admin-only routes are refused for curators too.
  const auto curator = server.Bearer(Role::kCurator);
  const auto r = Fetch(server.port(), "POST", "/api/v1/users", R"({"name":"x","password":"0123456789ab","role":"admin"})",
                       With(kJson, curator));
  EXPECT_EQ(r.status, 403) << r.body;
  // A forged or expired token is not a visitor.
  EXPECT_EQ(Fetch(server.port(), "GET", "/api/v1/twin/objects", "", {{"Authorization", "Bearer vt_forged"}}).status, 401);
  EXPECT_EQ(Fetch(server.port(), "GET", "/api/v1/twin/objects", "", visitor).status, 200);
}

TEST(Api, LoginIssuesTokensAndIsRateLimited) {
  TestServer server;
  server.auth().CreateUser("ada", "a long enough password", Role::kCurator);
  auto r = Fetch(server.port(), "POST", "/api/v1/auth/login", R"({"name":"ada","password":"a long enough password"})", kJson);
  ASSERT_EQ(r.status, 200) << r.body;
  const std::string token = json::parse(r.body)["token"];
  const auto me = Fetch(server.port(), "GET", "/api/v1/auth/me", "", {{"Authorization", "Bearer " + token}});
  EXPECT_EQ(json::parse(me.body)["name"], "ada");
  EXPECT_EQ(json::parse(me.body)["role"], "curator");
  for (int i = 0; i < 3; ++i) {
    r = Fetch(server.port(), "POST", "/api/v1/auth/login", R"({"name":"ada","password":"wrong password"})", kJson);
    EXPECT_EQ(r.status, 401) << r.body;
  }
  r = Fetch(server.port(), "POST", "/api/v1/auth/login", R"({"name":"ada","password":"a long enough password"})", kJson);
  EXPECT_EQ(r.status, 429) << r.body;
  EXPECT_FALSE(r.Header("retry-after").empty());
  // Logout ends the token.
  EXPECT_EQ(Fetch(server.port(), "POST", "/api/v1/auth/logout", "", {{"Authorization", "Bearer " + token}}).status, 204);
  EXPECT_EQ(Fetch(server.port(), "GET", "/api/v1/auth/me", "", {{"Authorization", "Bearer " + token}}).status, 401);
}

TEST(Api, ValidationNamesTheField) {
  TestServer server;
  const auto curator = With(kJson, server.Bearer(Role::kCurator));
  const int port = server.port();
  auto r = Fetch(port, "POST", "/api/v1/exhibits", R"({"title": "Vase",)", curator);
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(Field(r), "body");
  r = Fetch(port, "POST", "/api/v1/exhibits", "[1, 2]", curator);
  EXPECT_EQ(Field(r), "body");
  r = Fetch(port, "POST", "/api/v1/exhibits", R"({"title": 7})", curator);
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(Field(r), "title");
  r = Fetch(port, "POST", "/api/v1/exhibits", R"({"period": "Ming"})", curator);
  EXPECT_EQ(Field(r), "title");
  r = Fetch(port, "POST", "/api/v1/exhibits", R"({"title": "Vase", "positon": [1, 2, 3]})", curator);
  EXPECT_EQ(Field(r), "positon");  // unknown fields are refused, not ignored
  r = Fetch(port, "POST", "/api/v1/exhibits", R"({"title": "Vase", "position": [1, "2", 3]})", curator);
  EXPECT_EQ(Field(r), "position[1]");
  r = Fetch(port, "POST", "/api/v1/exhibits", R"({"title": "Vase", "yaw_deg": 1e9})", curator);
  EXPECT_EQ(Field(r), "yaw_deg");
  r = Fetch(port, "POST", "/api/v1/exhibits", R"({"title": "Vase", "zone_id": 99})", curator);
  EXPECT_EQ(Field(r), "zone_id");
  r = Fetch(port, "POST", "/api/v1/exhibits", R"({"title": "Vase", "media": ["nothex"]})", curator);
  EXPECT_EQ(Field(r), "media[0]");
  r = Fetch(port, "POST", "/api/v1/exhibits", R"({"title": "Vase\u0000"})", curator);
  EXPECT_EQ(Field(r), "title");
  r = Fetch(port, "POST", "/api/v1/zones", R"({"name": "A", "polygon": [[0,0],[1,0]]})", curator);
  EXPECT_EQ(Field(r), "polygon");
  r = Fetch(port, "GET", "/api/v1/exhibits/abc");
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(Field(r), "id");
  r = Fetch(port, "GET", "/api/v1/exhibits/12345");
  EXPECT_EQ(r.status, 404);
  r = Fetch(port, "GET", "/api/v1/nothing");
  EXPECT_EQ(r.status, 404);
  EXPECT_EQ(Field(r), "path");
  r = Fetch(port, "DELETE", "/api/v1/health");
  EXPECT_EQ(r.status, 405);
  r = Fetch(port, "POST", "/api/v1/exhibits", R"({"title": "Vase"})",
            With(server.Bearer(Role::kCurator), {{"Content-Type", "text/plain"}}));
  EXPECT_EQ(r.status, 415);
  EXPECT_EQ(Field(r), "content-type");
}

TEST(Api, OversizedAndMalformedRequestsAreRefused) {
  HttpServerOptions o;
  o.max_body_bytes = 4096;
  o.max_upload_bytes = 64 << 10;
  TestServer server(o);
  const auto curator = With(kJson, server.Bearer(Role::kCurator));
  // Content-Length over the limit: refused from the header.
  std::string big = R"({"title": ")" + std::string(5000, 'x') + "\"}";
  auto r = Fetch(server.port(), "POST", "/api/v1/exhibits", big, curator);
  EXPECT_EQ(r.status, 413) << r.body;
  EXPECT_EQ(Field(r), "body");
  // A chunked body over the limit: refused while reading.
  std::string chunked = "POST /api/v1/exhibits HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n"
                        "Content-Type: application/json\r\n\r\n";
  for (int i = 0; i < 6; ++i) chunked += "400\r\n" + std::string(1024, 'x') + "\r\n";
  chunked += "0\r\n\r\n";
  std::string raw = RawExchange(server.port(), chunked);
  EXPECT_EQ(raw.rfind("HTTP/1.1 413", 0), 0u) << raw.substr(0, 200);
  // Uploads have their own (larger) limit.
  r = Fetch(server.port(), "POST", "/api/v1/assets?name=big.ply", PlyFile(8000), server.Bearer(Role::kCurator));
  EXPECT_EQ(r.status, 413) << r.body.substr(0, 200);
  r = Fetch(server.port(), "POST", "/api/v1/assets?name=ok.ply", PlyFile(500), server.Bearer(Role::kCurator));
  EXPECT_EQ(r.status, 201) << r.body.substr(0, 200);
  // Garbage instead of HTTP, and a header block over the limit.
  raw = RawExchange(server.port(), "GARBAGE\x01\x02 / HTTP/9\r\n\r\n");
  EXPECT_EQ(raw.rfind("HTTP/1.1 400", 0), 0u) << raw.substr(0, 200);
  raw = RawExchange(server.port(), "GET / HTTP/1.1\r\nHost: x\r\nX-Big: " + std::string(20000, 'a') + "\r\n\r\n");
  EXPECT_EQ(raw.rfind("HTTP/1.1 431", 0), 0u) << raw.substr(0, 200);
  // The server still answers.
  EXPECT_EQ(Fetch(server.port(), "GET", "/api/v1/health").status, 200);
}

TEST(Api, ExhibitsCrudForCuratorsWithVersions) {
  TestServer server;
  const auto curator = With(kJson, server.Bearer(Role::kCurator));
  const int port = server.port();
  auto r = Fetch(port, "POST", "/api/v1/zones", R"({"name": "Hall", "polygon": [[0,0],[4,0],[4,3],[0,3]]})", curator);
  ASSERT_EQ(r.status, 201) << r.body;
  const int64_t zone = json::parse(r.body)["id"];
  const uint64_t seq_before = server.hub().sequence();
  r = Fetch(port, "POST", "/api/v1/exhibits",
            json({{"title", "Vase"}, {"facts", {"Blue", "Ming"}}, {"zone_id", zone}, {"position", {1, 2, 0.9}}}).dump(),
            curator);
  ASSERT_EQ(r.status, 201) << r.body;
  const json created = json::parse(r.body);
  EXPECT_EQ(created["version"], 1);
  EXPECT_EQ(r.Header("location"), "/api/v1/exhibits/" + std::to_string(created["id"].get<int64_t>()));
  EXPECT_GT(server.hub().sequence(), seq_before);  // published to the stream
  const std::string url = "/api/v1/exhibits/" + std::to_string(created["id"].get<int64_t>());
  r = Fetch(port, "GET", url);
  ASSERT_EQ(r.status, 200);
  EXPECT_EQ(json::parse(r.body)["facts"], json({"Blue", "Ming"}));
  EXPECT_EQ(json::parse(r.body)["zone_id"], zone);
  r = Fetch(port, "GET", "/api/v1/exhibits?zone=" + std::to_string(zone));
  EXPECT_EQ(json::parse(r.body)["exhibits"].size(), 1u);
  r = Fetch(port, "PUT", url, R"({"title": "Blue vase", "version": 1})", curator);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(json::parse(r.body)["version"], 2);
  r = Fetch(port, "PUT", url, R"({"title": "Stale edit", "version": 1})", curator);
  EXPECT_EQ(r.status, 409);
  EXPECT_EQ(Field(r), "version");
  EXPECT_EQ(Fetch(port, "DELETE", url, "", curator).status, 204);
  EXPECT_EQ(Fetch(port, "GET", url).status, 404);
  EXPECT_EQ(Fetch(port, "DELETE", url, "", curator).status, 404);
}

TEST(Api, AssetsAreTypeCheckedByContentAndServedWithEtagAndRange) {
  TestServer server;
  const auto curator = server.Bearer(Role::kCurator);
  const int port = server.port();
  // A text file named .glb is not a glb.
  auto r = Fetch(port, "POST", "/api/v1/assets?name=model.glb", "hello, I am text", curator);
  EXPECT_EQ(r.status, 415);
  EXPECT_EQ(Field(r), "body");
  r = Fetch(port, "POST", "/api/v1/assets", PlyFile(3), curator);
  EXPECT_EQ(Field(r), "name");
  // A glb header whose length field disagrees with the size is refused too.
  std::string glb = "glTF";
  auto put32 = [&](uint32_t v) {
    for (int i = 0; i < 4; ++i) glb += static_cast<char>((v >> (8 * i)) & 0xff);
  };
  put32(2);
  put32(40);
  glb += std::string(28, ' ');
  r = Fetch(port, "POST", "/api/v1/assets?name=m.glb", glb + "x", curator);
  EXPECT_EQ(r.status, 415);
  r = Fetch(port, "POST", "/api/v1/assets?name=m.glb", glb, curator);
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(json::parse(r.body)["media_type"], "model/gltf-binary");

  const std::string ply = PlyFile(100);
  r = Fetch(port, "POST", "/api/v1/assets?name=cloud.ply", ply, curator);
  ASSERT_EQ(r.status, 201) << r.body;
  const json asset = json::parse(r.body);
  EXPECT_EQ(asset["media_type"], "application/x-ply");
  EXPECT_EQ(asset["size"], ply.size());
  const std::string url = asset["url"];

  r = Fetch(port, "GET", url);
  ASSERT_EQ(r.status, 200);
  EXPECT_EQ(r.body, ply);
  const std::string etag = r.Header("etag");
  EXPECT_EQ(etag, "\"" + asset["id"].get<std::string>() + "\"");
  EXPECT_EQ(r.Header("accept-ranges"), "bytes");
  EXPECT_EQ(Fetch(port, "GET", url, "", {{"If-None-Match", etag}}).status, 304);
  EXPECT_EQ(Fetch(port, "GET", url, "", {{"If-None-Match", "\"other\""}}).status, 200);

  r = Fetch(port, "GET", url, "", {{"Range", "bytes=4-19"}});
  EXPECT_EQ(r.status, 206);
  EXPECT_EQ(r.body, ply.substr(4, 16));
  EXPECT_EQ(r.Header("content-range"), "bytes 4-19/" + std::to_string(ply.size()));
  r = Fetch(port, "GET", url, "", {{"Range", "bytes=-10"}});
  EXPECT_EQ(r.body, ply.substr(ply.size() - 10));
  r = Fetch(port, "GET", url, "", {{"Range", "bytes=10-"}});
  EXPECT_EQ(r.body, ply.substr(10));
  r = Fetch(port, "GET", url, "", {{"Range", "bytes=999999-"}});
  EXPECT_EQ(r.status, 416);
  EXPECT_EQ(r.Header("content-range"), "bytes */" + std::to_string(ply.size()));
  // HEAD: the length without the body.
  r = Fetch(port, "HEAD", url);
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.Header("content-length"), std::to_string(ply.size()));
  EXPECT_EQ(Fetch(port, "GET", "/api/v1/assets/" + std::string(64, 'a') + "/content").status, 404);
  EXPECT_EQ(Fetch(port, "GET", "/api/v1/assets/..%2F..%2Fstore.db/content").status, 404);
}

TEST(Api, StaticFilesCannotEscapeTheWebRoot) {
  vitrine::testing::TempDir outside;
  const auto root = outside / "web";
  std::filesystem::create_directories(root / "js");
  std::ofstream(root / "index.html") << "<h1>Vitrine</h1>";
  std::ofstream(root / "js" / "app.js") << "console.log(1)";
  std::ofstream(outside / "secret.txt") << "SECRET";
  std::filesystem::create_symlink(outside / "secret.txt", root / "link.txt");
  TestServer server({}, root);
  const int port = server.port();
  auto r = Fetch(port, "GET", "/");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.body, "<h1>Vitrine</h1>");
  EXPECT_EQ(r.Header("content-type"), "text/html; charset=utf-8");
  EXPECT_EQ(Fetch(port, "GET", "/js/app.js").body, "console.log(1)");
  EXPECT_EQ(Fetch(port, "GET", "/js/app.js", "", {{"If-None-Match", r.Header("etag")}}).status, 200);
  EXPECT_EQ(Fetch(port, "GET", "/", "", {{"If-None-Match", r.Header("etag")}}).status, 304);
  for (const std::string target :
       {"/../secret.txt", "/%2e%2e/secret.txt", "/%2E%2E%2Fsecret.txt", "/js/../../secret.txt", "/js/%2e%2e/%2e%2e/secret.txt",
        "/..%5csecret.txt", "/link.txt", "/%00/../secret.txt", "//..//secret.txt", "/js/..%2f..%2fsecret.txt"}) {
    r = Fetch(port, "GET", target);
    EXPECT_NE(r.status, 200) << target;
    EXPECT_EQ(r.body.find("SECRET"), std::string::npos) << target;
  }
  // And the resolver alone, with paths no HTTP client would send.
  EXPECT_FALSE(ResolveStaticPath(root, "/../secret.txt"));
  EXPECT_FALSE(ResolveStaticPath(root, "/js/../../secret.txt"));
  EXPECT_FALSE(ResolveStaticPath(root, "/link.txt"));
  EXPECT_FALSE(ResolveStaticPath(root, "relative"));
  EXPECT_TRUE(ResolveStaticPath(root, "/js/./app.js"));
  EXPECT_EQ(Fetch(port, "POST", "/index.html", "x").status, 405);
}

TEST(Api, SurveyOncePerVisitToken) {
  TestServer server;
  const int port = server.port();
  auto r = Fetch(port, "GET", "/api/v1/survey/questionnaire");
  ASSERT_EQ(r.status, 200);
  EXPECT_EQ(json::parse(r.body)["scale"]["max"], 5);
  r = Fetch(port, "POST", "/api/v1/visits");
  ASSERT_EQ(r.status, 201) << r.body;
  const auto visit = With(kJson, {{"Authorization", "Bearer " + json::parse(r.body)["token"].get<std::string>()}});
  r = Fetch(port, "POST", "/api/v1/survey/responses", R"({"answers": {"Q1": 9}})", visit);
  EXPECT_EQ(Field(r), "answers.Q1");
  r = Fetch(port, "POST", "/api/v1/survey/responses", R"({"answers": {"Q99": 3}})", visit);
  EXPECT_EQ(Field(r), "answers.Q99");
  r = Fetch(port, "POST", "/api/v1/survey/responses", R"({"answers": {"Q1": 4.5}})", visit);
  EXPECT_EQ(Field(r), "answers.Q1");
  r = Fetch(port, "POST", "/api/v1/survey/responses", R"({"answers": {"Q1": 4}, "demographics": {"age": -3}})", visit);
  EXPECT_EQ(Field(r), "demographics.age");
  r = Fetch(port, "POST", "/api/v1/survey/responses", R"({"answers": {"Q1": 4, "Q2": 5}, "demographics": {"age": 31}})",
            visit);
  EXPECT_EQ(r.status, 201) << r.body;
  r = Fetch(port, "POST", "/api/v1/survey/responses", R"({"answers": {"Q1": 1}})", visit);
  EXPECT_EQ(r.status, 409);
  // Curators read them.
  r = Fetch(port, "GET", "/api/v1/survey/responses", "", server.Bearer(Role::kCurator));
  ASSERT_EQ(r.status, 200);
  const json list = json::parse(r.body)["responses"];
  ASSERT_EQ(list.size(), 1u);
  EXPECT_EQ(list[0]["answers"]["Q2"], 5);
  EXPECT_EQ(list[0]["answers"]["age"], 31);
  EXPECT_EQ(Fetch(port, "GET", "/api/v1/survey/responses", "", visit).status, 403);
}

TEST(Api, WebSocketUpgradeIsHandedToTheStream) {
  TestServer server;
  server.hub().Publish({{"twin/1", R"({"class":"chair"})", false}});
  namespace beast = boost::beast;
  boost::asio::io_context ioc;
  beast::websocket::stream<beast::tcp_stream> ws(ioc);
  beast::get_lowest_layer(ws).expires_after(std::chrono::seconds(30));
  beast::get_lowest_layer(ws).connect(
      boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(server.port())));
  ws.handshake("127.0.0.1:" + std::to_string(server.port()), "/ws");
  beast::flat_buffer buffer;
  ws.read(buffer);
  const json first = json::parse(beast::buffers_to_string(buffer.data()));
  EXPECT_EQ(first["type"], "snapshot");
  EXPECT_TRUE(first["objects"].contains("twin/1"));
  beast::error_code ec;
  ws.close(beast::websocket::close_code::normal, ec);
  // Other upgrade targets are not WebSockets.
  beast::websocket::stream<beast::tcp_stream> other(ioc);
  beast::get_lowest_layer(other).connect(
      boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(server.port())));
  EXPECT_THROW(other.handshake("127.0.0.1", "/api/v1/health"), beast::system_error);
}

TEST(Router, RangesEtagsAndDecoding) {
  bool unsat = false;
  auto r = ParseByteRange("bytes=0-9", 100, &unsat);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->first, 0u);
  EXPECT_EQ(r->last, 9u);
  r = ParseByteRange("bytes=90-200", 100, &unsat);
  EXPECT_EQ(r->last, 99u);
  EXPECT_FALSE(ParseByteRange("bytes=100-", 100, &unsat));
  EXPECT_TRUE(unsat);
  EXPECT_FALSE(ParseByteRange("bytes=5-1", 100, &unsat));
  EXPECT_FALSE(unsat);
  EXPECT_FALSE(ParseByteRange("bytes=0-1,5-6", 100, &unsat));
  EXPECT_FALSE(ParseByteRange("items=0-1", 100, &unsat));
  EXPECT_FALSE(ParseByteRange("bytes=-0", 100, &unsat));
  EXPECT_TRUE(unsat);
  EXPECT_TRUE(EtagMatches("\"a\", W/\"b\"", "\"b\""));
  EXPECT_TRUE(EtagMatches("*", "\"b\""));
  EXPECT_FALSE(EtagMatches("\"a\"", "\"b\""));
  EXPECT_EQ(PercentDecode("%2e%2E/x"), "../x");
  EXPECT_FALSE(PercentDecode("%2"));
  EXPECT_FALSE(PercentDecode("%zz"));
  EXPECT_FALSE(PercentDecode("a%00b"));
  EXPECT_EQ(PercentDecode("a+b", true), "a b");
}

}  // namespace
}  // namespace vitrine::server

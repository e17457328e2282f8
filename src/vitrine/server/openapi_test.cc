// docs/api/openapi.yaml against the running server: every documented operation exists in the router
// and every route is documented; every documented GET answers 200 with the required fields (and types)
// of its schema, recursively; every other operation answers one of its documented statuses with the
// documented body.
#include <gtest/gtest.h>
#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <nlohmann/json.hpp>
#include <set>

#include "vitrine/server/server_test_util.h"
#include "vitrine/server/store_sink.h"

namespace vitrine::server {
namespace {

using json = nlohmann::json;
using testing::Fetch;
using testing::TestServer;

YAML::Node LoadSpec() { return YAML::LoadFile(std::string(VITRINE_SOURCE_DIR) + "/docs/api/openapi.yaml"); }

YAML::Node Resolve(const YAML::Node& spec, YAML::Node node) {
  for (int depth = 0; node && node["$ref"] && depth < 8; ++depth) {
    const std::string ref = node["$ref"].as<std::string>();
    EXPECT_EQ(ref.rfind("#/", 0), 0u) << ref;
    YAML::Node cur = YAML::Clone(spec);
    size_t i = 2;
    while (i <= ref.size()) {
      const size_t j = std::min(ref.find('/', i), ref.size());
      cur = cur[ref.substr(i, j - i)];
      EXPECT_TRUE(cur) << "unresolved " << ref;
      if (!cur) return cur;
      i = j + 1;
    }
    node = cur;
  }
  return node;
}

// Problems of `value` against `schema` (required fields, types, nested objects and arrays).
void Check(const YAML::Node& spec, YAML::Node schema, const json& value, const std::string& where,
           std::vector<std::string>& problems) {
  schema = Resolve(spec, schema);
  if (!schema) return;
  if (value.is_null()) {
    if (!(schema["nullable"] && schema["nullable"].as<bool>())) problems.push_back(where + ": null but not nullable");
    return;
  }
  const std::string type = schema["type"] ? schema["type"].as<std::string>() : "";
  const auto expect = [&](bool ok, const char* what) {
    if (!ok) problems.push_back(fmt::format("{}: expected {}, got {}", where, what, value.dump().substr(0, 80)));
    return ok;
  };
  if (type == "object" || schema["properties"] || schema["required"]) {
    if (!expect(value.is_object(), "an object")) return;
    if (schema["required"]) {
      for (const auto& r : schema["required"]) {
        const std::string name = r.as<std::string>();
        if (!value.contains(name)) problems.push_back(where + ": required field '" + name + "' missing");
      }
    }
    if (schema["properties"]) {
      for (const auto& p : schema["properties"]) {
        const std::string name = p.first.as<std::string>();
        if (value.contains(name)) Check(spec, p.second, value[name], where + "." + name, problems);
      }
    }
  } else if (type == "array") {
    if (!expect(value.is_array(), "an array")) return;
    for (size_t i = 0; i < value.size(); ++i) {
      Check(spec, schema["items"], value[i], fmt::format("{}[{}]", where, i), problems);
    }
  } else if (type == "string") {
    expect(value.is_string(), "a string");
    if (value.is_string() && schema["enum"]) {
      bool found = false;
      for (const auto& e : schema["enum"]) found = found || e.as<std::string>() == value.get<std::string>();
      expect(found, "one of the enum");
    }
  } else if (type == "integer") {
    expect(value.is_number_integer(), "an integer");
  } else if (type == "number") {
    expect(value.is_number(), "a number");
  } else if (type == "boolean") {
    expect(value.is_boolean(), "a boolean");
  }
}

TEST(OpenApi, DocumentMatchesTheRunningServer) {
  const YAML::Node spec = LoadSpec();
  ASSERT_TRUE(spec["paths"]);
  EXPECT_EQ(spec["openapi"].as<std::string>().rfind("3.", 0), 0u);
  TestServer server;
  const int port = server.port();

  // Content for every path parameter.
  const auto curator = server.Bearer(Role::kCurator);
  auto headers = curator;
  headers["Content-Type"] = "application/json";
  auto r = Fetch(port, "POST", "/api/v1/zones", R"({"name": "Hall", "polygon": [[0,0],[4,0],[4,3]]})", headers);
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string zone_id = std::to_string(json::parse(r.body)["id"].get<int64_t>());
  r = Fetch(port, "POST", "/api/v1/exhibits", R"({"title": "Vase", "zone_id": )" + zone_id + "}", headers);
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string exhibit_id = std::to_string(json::parse(r.body)["id"].get<int64_t>());
  r = Fetch(port, "POST", "/api/v1/assets?name=a.ply", "ply\nformat ascii 1.0\nend_header\n", curator);
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string asset_id = json::parse(r.body)["id"];
  StoreSink sink(server.store(), nullptr, "test");
  twin::TwinChange change;
  change.object.id = 1;
  change.object.object_class = "chair";
  sink.Publish({change}, 0);
  const auto admin = server.Bearer(Role::kAdmin);
  r = Fetch(port, "POST", "/api/v1/visits");
  const std::string visit = json::parse(r.body)["token"];
  ASSERT_EQ(Fetch(port, "POST", "/api/v1/survey/responses", R"({"answers": {"Q1": 3}})",
                  {{"Authorization", "Bearer " + visit}, {"Content-Type", "application/json"}})
                .status,
            201);

  std::set<std::string> documented;
  int gets = 0, others = 0;
  for (const auto& path_item : spec["paths"]) {
    const std::string pattern = path_item.first.as<std::string>();
    std::string path = pattern;
    const auto replace = [&](const std::string& value) {
      if (const size_t p = path.find("{id}"); p != std::string::npos) path.replace(p, 4, value);
    };
    if (pattern.find("/zones/") != std::string::npos) replace(zone_id);
    if (pattern.find("/exhibits/") != std::string::npos) replace(exhibit_id);
    if (pattern.find("/assets/") != std::string::npos) replace(asset_id);
    if (pattern.find("/twin/objects/") != std::string::npos) replace("1");
    ASSERT_EQ(path.find('{'), std::string::npos) << "no value for the parameter of " << pattern;
    for (const auto& op : path_item.second) {
      const std::string method_lower = op.first.as<std::string>();
      if (method_lower == "parameters") continue;
      std::string method = method_lower;
      for (char& c : method) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
      documented.insert(method + " " + pattern);
      const YAML::Node responses = op.second["responses"];
      ASSERT_TRUE(responses) << method << " " << pattern;
      testing::Reply reply;
      if (method == "GET") {
        reply = Fetch(port, "GET", path, "", admin);
        ++gets;
        EXPECT_EQ(reply.status, 200) << "GET " << path << ": " << reply.body.substr(0, 300);
      } else {
        // Without a token: the operation must answer a documented status (401 where it needs one).
        reply = Fetch(port, method, path, method == "DELETE" ? "" : "{}", {{"Content-Type", "application/json"}});
        ++others;
        EXPECT_TRUE(responses[std::to_string(reply.status)])
            << method << " " << path << " answered an undocumented " << reply.status << ": " << reply.body;
      }
      const YAML::Node documented_response = Resolve(spec, responses[std::to_string(reply.status)]);
      if (!documented_response) continue;
      const YAML::Node content = documented_response["content"];
      if (!content || !content["application/json"] || !content["application/json"]["schema"]) continue;
      const YAML::Node schema = content["application/json"]["schema"];
      const json body = json::parse(reply.body, nullptr, false);
      ASSERT_FALSE(body.is_discarded()) << method << " " << path << ": not JSON: " << reply.body.substr(0, 200);
      std::vector<std::string> problems;
      Check(spec, schema, body, method + " " + path, problems);
      for (const std::string& p : problems) ADD_FAILURE() << p;
    }
  }
  EXPECT_GE(gets, 14);
  EXPECT_GE(others, 12);
  // Both directions: nothing documented that the server lacks, nothing served undocumented.
  const auto routes = server.router().Routes();
  const std::set<std::string> served(routes.begin(), routes.end());
  for (const std::string& d : documented) EXPECT_TRUE(served.count(d)) << "documented but not served: " << d;
  for (const std::string& s : served) EXPECT_TRUE(documented.count(s)) << "served but not documented: " << s;
}

// The checker itself must be able to fail.
TEST(OpenApi, TheCheckerFindsMissingAndMistypedFields) {
  const YAML::Node spec = LoadSpec();
  const YAML::Node exhibit = spec["components"]["schemas"]["ExhibitList"];
  std::vector<std::string> problems;
  Check(spec, exhibit, json::parse(R"({"exhibits": [{"id": "7", "title": "x"}]})"), "e", problems);
  EXPECT_GE(problems.size(), 5u);
  bool id_type = false, period_missing = false;
  for (const auto& p : problems) {
    id_type = id_type || p.find("e.exhibits[0].id: expected an integer") != std::string::npos;
    period_missing = period_missing || p.find("'period' missing") != std::string::npos;
  }
  EXPECT_TRUE(id_type);
  EXPECT_TRUE(period_missing);
  problems.clear();
  Check(spec, spec["components"]["schemas"]["TwinObject"],
        json::parse(R"({"id":"twin/1","class":"c","mobility":"flying","x":0,"y":0,"yaw_deg":null,"first_seen":0,
                        "last_seen":0,"source":""})"),
        "t", problems);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_NE(problems[0].find("mobility"), std::string::npos);
}

}  // namespace
}  // namespace vitrine::server

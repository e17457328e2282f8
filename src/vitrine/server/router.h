#pragma once
// HTTP requests and responses as plain values, and the router that maps method + path patterns
// ("/api/v1/exhibits/{id}") to handlers. No network headers: the Beast listener (http_server.h) turns
// wire messages into these, so the REST handlers are plain functions, testable without sockets.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "vitrine/core/error.h"

namespace vitrine::server {

struct HttpRequest {
  std::string method;  // upper case; HEAD is routed as GET
  std::string target;  // as sent: "/api/v1/exhibits?x=1"
  std::string path;    // percent-decoded path without the query
  std::map<std::string, std::string> query;    // decoded; repeated keys: the last one
  std::map<std::string, std::string> headers;  // lower-case names
  std::map<std::string, std::string> params;   // from the route pattern's {name} segments
  std::string body;
  std::string remote;  // client address
  std::string Header(const std::string& lower_case_name) const;
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
  // When set, the response body is this whole file (sent without reading it into memory; `body` unused).
  std::filesystem::path file;
  uint64_t file_size = 0;
};

// Thrown by handlers: becomes {"error": message, "field": field} with this status.
class HttpError : public Error {
 public:
  HttpError(int status, std::string message, std::string field = "")
      : Error(std::move(message)), status_(status), field_(std::move(field)) {}
  int status() const { return status_; }
  const std::string& field() const { return field_; }

 private:
  int status_;
  std::string field_;
};

HttpResponse JsonResponse(int status, std::string json_text);
HttpResponse ErrorResponse(int status, const std::string& message, const std::string& field = "");
const char* StatusReason(int status);

// "%2e%2E/x" -> "../x"; nullopt for a malformed escape or an encoded NUL.
std::optional<std::string> PercentDecode(std::string_view text, bool plus_is_space = false);
// Splits a request target into the decoded path and query; throws HttpError 400 (field "target").
void ParseTarget(const std::string& target, std::string& path, std::map<std::string, std::string>& query);

// A single "bytes=a-b" / "bytes=a-" / "bytes=-n" range of a resource of `size` bytes as [first, last].
// nullopt: no usable single range (the caller answers 416 for a syntactically valid, unsatisfiable one:
// see `unsatisfiable`); multiple ranges are not supported and are answered with the whole resource.
struct ByteRange {
  uint64_t first = 0, last = 0;
};
std::optional<ByteRange> ParseByteRange(std::string_view header, uint64_t size, bool* unsatisfiable);

// Whether an If-None-Match header value matches `etag` (a quoted strong or weak tag, or *).
bool EtagMatches(std::string_view if_none_match, std::string_view etag);

using Handler = std::function<HttpResponse(HttpRequest&)>;

class Router {
 public:
  // `pattern`: literal segments and {name} segments (one path segment each).
  void Add(const std::string& method, const std::string& pattern, Handler handler);
  // Requests no route matches (any method) go here; without one they get 404.
  void SetFallback(Handler handler) { fallback_ = std::move(handler); }
  // Routes the request: the handler's response, 404 for an unknown path, 405 for a known path with
  // another method, and handler exceptions as JSON errors (HttpError: its status; InputError and
  // OptionsError: 400; anything else: 500 without details).
  HttpResponse Dispatch(HttpRequest& request) const;
  // Documented routes as "METHOD pattern" (for the OpenAPI check).
  std::vector<std::string> Routes() const;

 private:
  struct Route {
    std::string method;
    std::string pattern;
    std::vector<std::string> segments;
    Handler handler;
  };
  std::vector<Route> routes_;
  Handler fallback_;
};

}  // namespace vitrine::server

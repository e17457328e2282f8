#include "vitrine/server/static_files.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <map>

namespace vitrine::server {

std::optional<std::filesystem::path> ResolveStaticPath(const std::filesystem::path& root, const std::string& url_path) {
  namespace fs = std::filesystem;
  if (url_path.empty() || url_path[0] != '/') return std::nullopt;
  if (url_path.find('\0') != std::string::npos || url_path.find('\\') != std::string::npos) return std::nullopt;
  fs::path relative;
  size_t i = 0;
  while (i < url_path.size()) {
    const size_t j = url_path.find('/', i);
    const size_t end = j == std::string::npos ? url_path.size() : j;
    const std::string segment = url_path.substr(i, end - i);
    i = end + 1;
    if (segment.empty() || segment == ".") continue;
    if (segment == "..") return std::nullopt;
    relative /= segment;
  }
  std::error_code ec;
  const fs::path base = fs::canonical(root, ec);
  if (ec) return std::nullopt;
  fs::path candidate = base / relative;
  if (fs::is_directory(candidate, ec)) candidate /= "index.html";
  const fs::path resolved = fs::canonical(candidate, ec);  // follows links: must still be inside
  if (ec || !fs::is_regular_file(resolved, ec)) return std::nullopt;
  const auto [root_end, unused] = std::mismatch(base.begin(), base.end(), resolved.begin(), resolved.end());
  if (root_end != base.end()) return std::nullopt;
  return resolved;
}

std::string ContentTypeFor(const std::filesystem::path& file) {
  static const std::map<std::string, std::string> types = {
      {".html", "text/html; charset=utf-8"}, {".htm", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"}, {".mjs", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},   {".json", "application/json"},
      {".svg", "image/svg+xml"},             {".png", "image/png"},
      {".jpg", "image/jpeg"},                {".jpeg", "image/jpeg"},
      {".webp", "image/webp"},               {".ico", "image/x-icon"},
      {".glb", "model/gltf-binary"},         {".gltf", "model/gltf+json"},
      {".ply", "application/x-ply"},         {".wasm", "application/wasm"},
      {".txt", "text/plain; charset=utf-8"}, {".mp4", "video/mp4"},
      {".yaml", "application/yaml"},
  };
  std::string ext = file.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  const auto it = types.find(ext);
  return it == types.end() ? "application/octet-stream" : it->second;
}

HttpResponse ServeStaticFile(const std::filesystem::path& root, const HttpRequest& request) {
  if (request.method != "GET" && request.method != "HEAD") return ErrorResponse(405, "static files are read-only", "method");
  const auto file = root.empty() ? std::nullopt : ResolveStaticPath(root, request.path);
  if (!file) return ErrorResponse(404, "no such file: " + request.path, "path");
  std::error_code ec;
  const uint64_t size = std::filesystem::file_size(*file, ec);
  const auto mtime = std::filesystem::last_write_time(*file, ec);
  const std::string etag =
      fmt::format("\"{:x}-{:x}\"", size, static_cast<uint64_t>(mtime.time_since_epoch().count()));
  HttpResponse r;
  r.headers.push_back({"ETag", etag});
  r.headers.push_back({"Cache-Control", "no-cache"});
  if (EtagMatches(request.Header("if-none-match"), etag)) {
    r.status = 304;
    r.content_type.clear();
    return r;
  }
  r.content_type = ContentTypeFor(*file);
  r.file = *file;
  r.file_size = size;
  return r;
}

}  // namespace vitrine::server

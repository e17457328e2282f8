#pragma once
// Static files from a web root (the front-end), never outside it: ".." segments, backslashes, NULs
// and symbolic links that lead out of the root are refused.
#include <filesystem>
#include <optional>
#include <string>

#include "vitrine/server/router.h"

namespace vitrine::server {

// The file a decoded URL path names under `root` ("/" and folders: their index.html), or nullopt when
// there is none or the path would leave the root.
std::optional<std::filesystem::path> ResolveStaticPath(const std::filesystem::path& root, const std::string& url_path);

// Content type by file extension (application/octet-stream when unknown).
std::string ContentTypeFor(const std::filesystem::path& file);

// GET/HEAD of a static file: 200 with the file, ETag (size + modification time) and 304 for a
// matching If-None-Match; 404 JSON otherwise.
HttpResponse ServeStaticFile(const std::filesystem::path& root, const HttpRequest& request);

}  // namespace vitrine::server

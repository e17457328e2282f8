#pragma once
// The REST API under /api/v1/ (documented in docs/api/openapi.yaml) as a Router over the store.
//
// Rights: reads of the museum, zones, exhibits, assets and the questionnaire are public; twin reads
// need any token (a visit token is enough); a visit token may submit one survey response; curators
// edit the museum, zones and exhibits and upload assets; admins also manage users. Every body is
// validated (types, ranges, sizes, unknown fields) and refused with {"error", "field"} naming the field.
#include <filesystem>
#include <functional>
#include <memory>

#include "vitrine/server/auth.h"
#include "vitrine/server/router.h"
#include "vitrine/server/store.h"
#include "vitrine/server/metrics.h"
#include "vitrine/server/twin_stream.h"
#include "vitrine/survey/questionnaire.h"

namespace vitrine::server {

struct ApiContext {
  Store* store = nullptr;
  Auth* auth = nullptr;
  std::shared_ptr<StreamHub> hub;       // exhibit changes are published here too (may be null)
  survey::Questionnaire questionnaire;  // what survey responses are checked against
  std::filesystem::path web_root;       // static files for everything outside /api and /ws (empty: none)
  std::function<double()> now;          // unix seconds (default: the system clock)
  int max_visits_per_hour = 120;        // visit tokens per client address and hour
  std::shared_ptr<ServerMetrics> metrics;  // GET /metrics (absent: the route answers 404)
};

// The API's routes plus the static-file fallback.
std::shared_ptr<Router> MakeApiRouter(ApiContext context);

// The media type of an upload judged by its content (not its name): model/gltf-binary (glb v2 with a
// consistent length), application/x-ply, image/png, image/jpeg, image/webp, video/mp4; "" otherwise.
std::string DetectMediaType(const std::string& content);

}  // namespace vitrine::server

// PLY (cloud/ply_io): what `reconstruct`, `filter`, `mesh`, `measure` and `texture` read.
#include "fuzz_util.h"
#include "vitrine/cloud/ply_io.h"
#include "vitrine/cloud/texture_atlas.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  vitrine::cloud::ParsePly(text, "fuzz.ply");
  // The textured reading (per-face texcoords split into vertices); the texture file it then
  // looks for does not exist, which is an InputError after the splitting has run.
  vitrine::cloud::ParsePlyTexturedMesh(text, "fuzz.ply", "/nonexistent-vitrine-fuzz");
})

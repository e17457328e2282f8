// glTF binary (cloud/gltf_io): the container, accessors, Draco streams, embedded textures.
#include "fuzz_util.h"
#include "vitrine/cloud/gltf_io.h"
#include "vitrine/cloud/texture_atlas.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  vitrine::cloud::ParseGlbMesh(text, "fuzz.glb", "/nonexistent-vitrine-fuzz");
})

// SLAM map files (slam/map_io: map.vslam, what `vitrine slam --map` reloads). Each input is
// parsed as it is (magic, version, length, checksum) and once more resealed (payload length and
// checksum rewritten to fit its size), so mutations reach the section parser behind the
// checksum. A map that loads must write back to a file that loads again.
#include <cstdio>
#include <cstdlib>

#include "fuzz_util.h"
#include "vitrine/slam/map_io.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  try {
    vitrine::slam::ParseMap(text, "fuzz.vslam");
  } catch (const vitrine::InputError&) {
  }
  std::string sealed = text;
  vitrine::slam::ResealMapBytes(sealed);
  const vitrine::slam::LoadedMap loaded = vitrine::slam::ParseMap(sealed, "fuzz.vslam");
  const std::string rewritten = vitrine::slam::SerializeMap(loaded.map, loaded.info);
  try {
    vitrine::slam::ParseMap(rewritten, "rewritten.vslam");
  } catch (const vitrine::InputError& e) {
    std::fprintf(stderr, "a loaded map wrote a file it cannot read: %s\n", e.what());
    std::abort();
  }
})

// YOLO label files and class-name lists (detect/dataset), for a 640 x 480 image and three classes.
#include "fuzz_util.h"
#include "vitrine/detect/dataset.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  try {
    vitrine::detect::ParseYoloClassNames(text, "classes.txt");
  } catch (const vitrine::InputError&) {
  }
  vitrine::eval::CocoImage image;
  image.id = 7;
  image.width = 640;
  image.height = 480;
  vitrine::detect::ParseYoloLabels(text, "fuzz.txt", image, {1, 62, 67}, "classes.txt");
})

// CVAT for images 1.1 XML (detect/dataset).
#include "fuzz_util.h"
#include "vitrine/detect/dataset.h"

VITRINE_FUZZ_TARGET([](const std::string& text) { vitrine::detect::ParseCvatXml(text, "fuzz.xml"); })

#pragma once
// Reading untrusted YAML (and JSON, which yaml-cpp reads as YAML flow style) with yaml-cpp.
// Only the .cc files that read YAML include <yaml-cpp/yaml.h>; this header only declares.
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

namespace YAML {
class Node;
}  // namespace YAML

namespace vitrine {

// Larger files and deeper nesting are refused before yaml-cpp sees the text (its parser is recursive).
constexpr std::size_t kMaxYamlBytes = std::size_t{16} << 20;
constexpr int kMaxYamlNesting = 64;

// Parses `text` (the whole file) with yaml-cpp. A first line `%YAML:1.0` (OpenCV FileStorage's
// header, not YAML 1.2 directive syntax) or `%YAML 1.x` is dropped. Throws InputError naming
// `source` (and the line where known) for text over kMaxYamlBytes, flow ([ {) or block nesting
// deeper than kMaxYamlNesting, and every yaml-cpp error.
YAML::Node ParseUntrustedYaml(const std::string& text, const std::string& source);

// " (line N)" for messages about `node`, or "" when yaml-cpp does not know where it was.
std::string YamlLineSuffix(const YAML::Node& node);

// A scalar that is a decimal integer (optional sign); nullopt for anything else.
std::optional<std::int64_t> YamlInteger(const YAML::Node& node);
// A scalar that is a number: an integer, a real (`500.`, `1e-3`) or YAML's .inf / -.inf / .nan.
std::optional<double> YamlNumber(const YAML::Node& node);
// Whether a plain (unquoted) scalar reads as a number, as OpenCV's FileStorage typed it.
bool YamlIsPlainNumber(const YAML::Node& node);
// Whether the node is a scalar OpenCV's FileStorage read as a string (quoted, or not a number).
bool YamlIsString(const YAML::Node& node);

}  // namespace vitrine

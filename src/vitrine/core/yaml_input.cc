#include "vitrine/core/yaml_input.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <charconv>
#include <cmath>
#include <limits>
#include <string_view>
#include <vector>

#include "vitrine/core/error.h"

namespace vitrine {
namespace {

bool IsBlank(char c) { return c == ' ' || c == '\t'; }
bool IsEol(char c) { return c == '\n' || c == '\r'; }

// `%YAML:1.0` (OpenCV) or `%YAML 1.2`, optionally followed by blanks or a comment.
bool IsYamlHeader(std::string_view line) {
  if (line.rfind("%YAML", 0) != 0) return false;
  size_t i = 5;
  if (i >= line.size() || (line[i] != ':' && !IsBlank(line[i]))) return false;
  while (i < line.size() && (line[i] == ':' || IsBlank(line[i]))) ++i;
  if (i + 2 > line.size() || line[i] != '1' || line[i + 1] != '.') return false;
  i += 2;
  const size_t digits = i;
  while (i < line.size() && line[i] >= '0' && line[i] <= '9') ++i;
  if (i == digits) return false;
  while (i < line.size() && IsBlank(line[i])) ++i;
  return i == line.size() || line[i] == '#';
}

// A cheap over-estimate of yaml-cpp's recursion depth, so that deeply nested text is refused
// before its recursive parser runs: flow nesting counts the open [ and { outside quoted scalars
// and comments; block nesting the stack of indentation columns (a line's indentation plus the
// columns after its leading "- ", "? ", ": " indicators) of the lines outside flow collections.
void CheckNesting(std::string_view text, const std::string& source) {
  int flow = 0;
  char quote = 0;
  std::vector<size_t> block;
  size_t line = 1;
  auto refuse = [&](const char* what) {
    throw InputError(source, fmt::format("{} nesting deeper than {} levels (line {})", what, kMaxYamlNesting, line));
  };
  size_t i = 0;
  const size_t n = text.size();
  while (i < n) {
    const size_t start = i;
    if (flow == 0 && quote == 0) {
      size_t j = i;
      while (j < n && text[j] == ' ') ++j;
      if (j < n && !IsEol(text[j]) && text[j] != '#') {
        std::vector<size_t> cols{j - start};
        while (j < n && (text[j] == '-' || text[j] == '?' || text[j] == ':') &&
               (j + 1 == n || IsBlank(text[j + 1]) || IsEol(text[j + 1]))) {
          ++j;
          while (j < n && IsBlank(text[j])) ++j;
          if (j >= n || IsEol(text[j]) || text[j] == '#') break;
          cols.push_back(j - start);
        }
        while (!block.empty() && block.back() >= cols.front()) block.pop_back();
        block.insert(block.end(), cols.begin(), cols.end());
        if (block.size() > static_cast<size_t>(kMaxYamlNesting)) refuse("block");
      }
    }
    // The rest of the line: flow brackets, quoted scalars, comments.
    char prev_solid = 0;  // the last non-blank character on this line outside quotes (0: none)
    for (; i < n && text[i] != '\n'; ++i) {
      const char c = text[i];
      if (quote) {
        if (quote == '"' && c == '\\') {
          if (i + 1 < n && text[i + 1] != '\n') ++i;
        } else if (c == quote) {
          if (quote == '\'' && i + 1 < n && text[i + 1] == '\'') ++i;
          else quote = 0, prev_solid = c;
        }
        continue;
      }
      if (IsBlank(c) || c == '\r') continue;
      const bool token_start = prev_solid == 0 || std::string_view("[{,:-?").find(prev_solid) != std::string_view::npos;
      if (c == '#' && (i == start || IsBlank(text[i - 1]))) {
        while (i < n && text[i] != '\n') ++i;
        break;
      }
      if ((c == '"' || c == '\'') && token_start) {
        quote = c;
        continue;
      }
      if ((c == '[' || c == '{') && (flow > 0 || token_start)) {
        if (++flow > kMaxYamlNesting) refuse("flow ([ {)");
      } else if ((c == ']' || c == '}') && flow > 0) {
        --flow;
      }
      prev_solid = c;
    }
    if (i < n) ++i;  // the '\n'
    ++line;
  }
}

std::string_view Trimmed(const std::string& s) {
  std::string_view v(s);
  while (!v.empty() && IsBlank(v.front())) v.remove_prefix(1);
  while (!v.empty() && (IsBlank(v.back()) || IsEol(v.back()))) v.remove_suffix(1);
  return v;
}

}  // namespace

YAML::Node ParseUntrustedYaml(const std::string& text, const std::string& source) {
  if (text.size() > kMaxYamlBytes) {
    throw InputError(source, fmt::format("file of {} bytes is larger than the {} MiB limit", text.size(), kMaxYamlBytes >> 20));
  }
  std::string body;
  if (text.rfind("%YAML", 0) == 0) {
    const size_t eol = std::min(text.find('\n'), text.size());
    std::string_view header(text.data(), eol);
    if (!header.empty() && header.back() == '\r') header.remove_suffix(1);
    if (!IsYamlHeader(header)) {
      throw InputError(source, "cannot parse YAML (line 1): the first line is not a %YAML:1.0 header");
    }
    body = text.substr(eol);  // keeps the newline: yaml-cpp's line numbers stay the file's
  } else {
    body = text;
  }
  CheckNesting(body, source);
  try {
    return YAML::Load(body);
  } catch (const YAML::Exception& e) {
    if (e.mark.is_null()) throw InputError(source, fmt::format("cannot parse YAML: {}", e.msg));
    throw InputError(source, fmt::format("cannot parse YAML (line {}, column {}): {}", e.mark.line + 1,
                                         e.mark.column + 1, e.msg));
  } catch (const std::exception& e) {
    throw InputError(source, fmt::format("cannot parse YAML: {}", e.what()));
  }
}

std::string YamlLineSuffix(const YAML::Node& node) {
  if (!node.IsDefined()) return "";
  const YAML::Mark mark = node.Mark();
  return mark.is_null() ? std::string() : fmt::format(" (line {})", mark.line + 1);
}

std::optional<std::int64_t> YamlInteger(const YAML::Node& node) {
  if (!node.IsDefined() || !node.IsScalar()) return std::nullopt;
  std::string_view s = Trimmed(node.Scalar());
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  std::int64_t v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (s.empty() || ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return v;
}

std::optional<double> YamlNumber(const YAML::Node& node) {
  if (!node.IsDefined() || !node.IsScalar()) return std::nullopt;
  std::string_view s = Trimmed(node.Scalar());
  bool negative = false;
  if (!s.empty() && (s.front() == '+' || s.front() == '-')) {
    negative = s.front() == '-';
    s.remove_prefix(1);
  }
  if (s == ".inf" || s == ".Inf" || s == ".INF") {
    return negative ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::infinity();
  }
  if (s == ".nan" || s == ".NaN" || s == ".NAN" || s == ".Nan") return std::numeric_limits<double>::quiet_NaN();
  if (s.empty() || s.front() == '+' || s.front() == '-') return std::nullopt;
  double v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec == std::errc::result_out_of_range) {  // beyond double: OpenCV read +-inf (or 0 for underflow)
    return std::nullopt;
  }
  if (ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return negative ? -v : v;
}

bool YamlIsPlainNumber(const YAML::Node& node) {
  return node.IsDefined() && node.IsScalar() && node.Tag() == "?" && YamlNumber(node).has_value();
}

bool YamlIsString(const YAML::Node& node) {
  return node.IsDefined() && node.IsScalar() && !YamlIsPlainNumber(node);
}

}  // namespace vitrine

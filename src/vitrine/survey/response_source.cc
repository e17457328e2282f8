#include "vitrine/survey/response_source.h"

#include <fmt/format.h>

#include <algorithm>
#include <set>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"

namespace vitrine::survey {

int RawResponses::ColumnIndex(const std::string& column) const {
  const auto it = std::find(columns.begin(), columns.end(), column);
  return it == columns.end() ? -1 : static_cast<int>(it - columns.begin());
}

namespace {

std::string Trim(std::string s) {
  const auto not_space = [](unsigned char c) { return c != ' ' && c != '\t'; };
  s.erase(s.begin(), std::find_if(s.begin(), s.end(), not_space));
  s.erase(std::find_if(s.rbegin(), s.rend(), not_space).base(), s.end());
  return s;
}

char DetectDelimiter(const std::string& text) {
  int comma = 0, semicolon = 0, tab = 0;
  bool quoted = false;
  for (char c : text) {
    if (c == '"') quoted = !quoted;
    if (quoted) continue;
    if (c == '\n' || c == '\r') break;
    comma += c == ',';
    semicolon += c == ';';
    tab += c == '\t';
  }
  if (tab > comma && tab > semicolon) return '\t';
  if (semicolon > comma) return ';';
  return ',';
}

struct Record {
  int line = 0;  // 1-based line where the record starts
  std::vector<std::string> fields;
};

// Splits into records; a quoted field may span lines. Whitespace around unquoted fields is trimmed.
std::vector<Record> SplitRecords(const std::string& text, char delim, const std::string& source) {
  std::vector<Record> records;
  std::size_t i = 0;
  if (text.compare(0, 3, "\xEF\xBB\xBF") == 0) i = 3;
  int line = 1;
  while (i < text.size()) {
    Record rec;
    rec.line = line;
    std::string field;
    bool field_quoted = false, end_of_record = false;
    while (!end_of_record) {
      if (i >= text.size()) {
        end_of_record = true;
      } else if (text[i] == '"' && Trim(field).empty() && !field_quoted) {
        // Quoted field: runs to the closing quote; "" is a literal quote.
        field.clear();
        field_quoted = true;
        const int open_line = line;
        ++i;
        while (true) {
          if (i >= text.size()) {
            throw InputError(source, fmt::format("line {}: unterminated quoted field", open_line));
          }
          if (text[i] == '"') {
            if (i + 1 < text.size() && text[i + 1] == '"') {
              field += '"';
              i += 2;
              continue;
            }
            ++i;
            break;
          }
          if (text[i] == '\n') ++line;
          field += text[i++];
        }
        // Only blanks may follow the closing quote before the delimiter.
        while (i < text.size() && (text[i] == ' ' || text[i] == '\t') && text[i] != delim) ++i;
        if (i < text.size() && text[i] != delim && text[i] != '\n' && text[i] != '\r') {
          throw InputError(source, fmt::format("line {}: unexpected character '{}' after a closing quote", line,
                                               text[i]));
        }
      } else if (text[i] == delim) {
        rec.fields.push_back(field_quoted ? field : Trim(field));
        field.clear();
        field_quoted = false;
        ++i;
      } else if (text[i] == '\n' || text[i] == '\r') {
        if (text[i] == '\r' && i + 1 < text.size() && text[i + 1] == '\n') ++i;
        ++i;
        ++line;
        end_of_record = true;
      } else {
        if (field_quoted) {
          throw InputError(source, fmt::format("line {}: text after a closing quote", line));
        }
        field += text[i++];
      }
    }
    rec.fields.push_back(field_quoted ? field : Trim(field));
    const bool blank = rec.fields.size() == 1 && rec.fields[0].empty();
    if (!blank) records.push_back(std::move(rec));
  }
  return records;
}

}  // namespace

RawResponses ParseCsv(const std::string& text, const std::string& source, const CsvOptions& options) {
  const char delim = options.delimiter ? options.delimiter : DetectDelimiter(text);
  std::vector<Record> records = SplitRecords(text, delim, source);
  if (records.empty()) throw InputError(source, "empty file (expected a header line with the column names)");
  RawResponses raw;
  raw.source = source;
  raw.columns = records[0].fields;
  std::set<std::string> seen;
  for (std::size_t c = 0; c < raw.columns.size(); ++c) {
    if (raw.columns[c].empty()) {
      throw InputError(source, fmt::format("line {}: column {} has an empty name", records[0].line, c + 1));
    }
    if (!seen.insert(raw.columns[c]).second) {
      throw InputError(source, fmt::format("line {}: column '{}' appears twice", records[0].line, raw.columns[c]));
    }
  }
  for (std::size_t r = 1; r < records.size(); ++r) {
    Record& rec = records[r];
    // A trailing delimiter in every data line (common in spreadsheet exports) adds one empty field.
    if (rec.fields.size() == raw.columns.size() + 1 && rec.fields.back().empty()) rec.fields.pop_back();
    if (rec.fields.size() != raw.columns.size()) {
      throw InputError(source, fmt::format("line {}: {} fields, but the header has {} columns", rec.line,
                                           rec.fields.size(), raw.columns.size()));
    }
    raw.rows.push_back({fmt::format("row {} (line {})", r, rec.line), std::move(rec.fields)});
  }
  return raw;
}

RawResponses CsvResponseSource::Read() const { return ParseCsv(ReadFile(path_), path_.string(), options_); }

std::unique_ptr<ResponseSource> OpenResponseSource(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  if (ext == ".csv" || ext == ".txt") return std::make_unique<CsvResponseSource>(path);
  if (ext == ".tsv") return std::make_unique<CsvResponseSource>(path, CsvOptions{'\t'});
  throw InputError(path.string(), fmt::format("unknown response format '{}' (expected .csv or .tsv)", ext));
}

std::string ToCsv(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows) {
  auto cell = [](const std::string& s) {
    if (s.find_first_of(",;\"\n\r\t") == std::string::npos && (s.empty() || (s.front() != ' ' && s.back() != ' '))) {
      return s;
    }
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
  };
  std::string out;
  auto line = [&](const std::vector<std::string>& fields) {
    for (std::size_t i = 0; i < fields.size(); ++i) out += (i ? "," : "") + cell(fields[i]);
    out += "\n";
  };
  line(header);
  for (const auto& r : rows) line(r);
  return out;
}

}  // namespace vitrine::survey

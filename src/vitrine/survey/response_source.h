#pragma once
// Where questionnaire answers come from. Every source yields the same raw table (column
// names + one row of cell texts per respondent); turning cells into scores, checking the
// scale and handling missing answers is done once, in analysis.h, for all sources.
// Today: CSV files. Later: the web questionnaire's stored responses (a ResponseSource over
// the server's SQLite store), without touching the statistics.
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace vitrine::survey {

struct RawResponses {
  struct Row {
    std::string label;               // how messages name the row, e.g. "row 7 (line 8)"
    std::vector<std::string> cells;  // one per column; "" = no answer
  };
  std::string source;                // name used in messages (a path, a URL, a table name)
  std::vector<std::string> columns;  // unique, non-empty
  std::vector<Row> rows;

  // Index of `column`, or -1.
  int ColumnIndex(const std::string& column) const;
};

class ResponseSource {
 public:
  virtual ~ResponseSource() = default;
  // Name of the source for messages (e.g. the CSV path).
  virtual std::string Name() const = 0;
  // Reads all responses; throws InputError naming the source on malformed data.
  virtual RawResponses Read() const = 0;
};

struct CsvOptions {
  // 0 = detect from the header line: the most frequent of , ; and tab outside quotes.
  char delimiter = 0;
};

// RFC 4180 CSV: a header line with the column names, then one line per respondent.
// Quoted fields ("a, b", "say ""hi"""), CRLF/LF, a UTF-8 BOM and blank lines are handled.
// Errors (unterminated quote, wrong number of fields, empty/duplicate column names, no header)
// are InputError naming the source and the line.
RawResponses ParseCsv(const std::string& text, const std::string& source, const CsvOptions& options = {});

class CsvResponseSource : public ResponseSource {
 public:
  explicit CsvResponseSource(std::filesystem::path path, CsvOptions options = {})
      : path_(std::move(path)), options_(options) {}
  std::string Name() const override { return path_.string(); }
  RawResponses Read() const override;

 private:
  std::filesystem::path path_;
  CsvOptions options_;
};

// Picks a source by the file's extension (.csv, .tsv, .txt -> CSV); throws InputError otherwise.
std::unique_ptr<ResponseSource> OpenResponseSource(const std::filesystem::path& path);

// Writes a table as CSV (quoting cells that need it), the inverse of ParseCsv.
std::string ToCsv(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows);

}  // namespace vitrine::survey

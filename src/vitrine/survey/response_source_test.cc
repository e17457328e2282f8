#include "vitrine/survey/response_source.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>

#include "vitrine/core/error.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::survey {
namespace {

using ::testing::HasSubstr;

std::string ErrorOf(const std::string& csv) {
  try {
    ParseCsv(csv, "answers.csv");
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Csv, ParsesHeaderRowsQuotesAndLineEndings) {
  const RawResponses r = ParseCsv(
      "\xEF\xBB\xBFid,Q1,comment\r\n"
      "R1, 4 ,\"good, really\"\r\n"
      "\r\n"
      "R2,,\"said \"\"meh\"\"\nthen left\"\n"
      "R3,5,\n",
      "answers.csv");
  EXPECT_EQ(r.source, "answers.csv");
  ASSERT_EQ(r.columns, (std::vector<std::string>{"id", "Q1", "comment"}));
  ASSERT_EQ(r.rows.size(), 3u);
  EXPECT_EQ(r.rows[0].cells, (std::vector<std::string>{"R1", "4", "good, really"}));
  EXPECT_EQ(r.rows[1].cells, (std::vector<std::string>{"R2", "", "said \"meh\"\nthen left"}));
  EXPECT_EQ(r.rows[2].cells, (std::vector<std::string>{"R3", "5", ""}));
  EXPECT_EQ(r.rows[0].label, "row 1 (line 2)");
  EXPECT_EQ(r.rows[1].label, "row 2 (line 4)");  // the blank line 3 is skipped, numbering follows the file
  EXPECT_EQ(r.rows[2].label, "row 3 (line 6)");
  EXPECT_EQ(r.ColumnIndex("Q1"), 1);
  EXPECT_EQ(r.ColumnIndex("Q9"), -1);
}

TEST(Csv, DetectsSemicolonAndTabDelimiters) {
  const RawResponses semi = ParseCsv("id;Q1;Q2\nR1;3;4\n", "s.csv");
  EXPECT_EQ(semi.columns.size(), 3u);
  EXPECT_EQ(semi.rows[0].cells[2], "4");
  const RawResponses tab = ParseCsv("id\tQ1\nR1\t3\n", "t.csv");
  EXPECT_EQ(tab.columns, (std::vector<std::string>{"id", "Q1"}));
  const RawResponses forced = ParseCsv("a;b,c\n1;2,3\n", "f.csv", {','});
  EXPECT_EQ(forced.columns, (std::vector<std::string>{"a;b", "c"}));
}

TEST(Csv, AcceptsOneTrailingDelimiter) {
  const RawResponses r = ParseCsv("id,Q1\nR1,3,\nR2,4\n", "x.csv");
  EXPECT_EQ(r.rows[0].cells.size(), 2u);
}

TEST(Csv, ErrorsNameTheFileAndLine) {
  EXPECT_THAT(ErrorOf(""), HasSubstr("answers.csv: empty file"));
  EXPECT_THAT(ErrorOf("\n\n"), HasSubstr("empty file"));
  EXPECT_THAT(ErrorOf("id,Q1\nR1,3\nR2,3,4,5\n"), HasSubstr("answers.csv: line 3: 4 fields, but the header has 2"));
  EXPECT_THAT(ErrorOf("id,Q1\nR1\n"), HasSubstr("line 2: 1 fields"));
  EXPECT_THAT(ErrorOf("id,Q1,Q1\n"), HasSubstr("column 'Q1' appears twice"));
  EXPECT_THAT(ErrorOf("id,,Q2\n"), HasSubstr("line 1: column 2 has an empty name"));
  EXPECT_THAT(ErrorOf("id,Q1\nR1,\"3\n"), HasSubstr("line 2: unterminated quoted field"));
  EXPECT_THAT(ErrorOf("id,Q1\nR1,\"3\"x\n"), HasSubstr("line 2: unexpected character 'x' after a closing quote"));
}

TEST(Csv, SourceReadsFilesAndNamesMissingOnes) {
  vitrine::testing::TempDir dir;
  const auto path = dir / "r.csv";
  std::ofstream(path) << "id,Q1\nR1,2\n";
  const auto src = OpenResponseSource(path);
  EXPECT_EQ(src->Name(), path.string());
  EXPECT_EQ(src->Read().rows.size(), 1u);
  try {
    OpenResponseSource(dir / "missing.csv")->Read();
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("missing.csv"));
  }
  EXPECT_THROW(OpenResponseSource(dir / "r.xlsx"), InputError);
}

TEST(Csv, ToCsvRoundTrips) {
  const std::vector<std::string> header = {"a", "b c", "d"};
  const std::vector<std::vector<std::string>> rows = {{"1", "x, y", "say \"hi\""}, {"", " lead", "multi\nline"}};
  const RawResponses r = ParseCsv(ToCsv(header, rows), "rt.csv");
  EXPECT_EQ(r.columns, header);
  ASSERT_EQ(r.rows.size(), 2u);
  EXPECT_EQ(r.rows[0].cells, rows[0]);
  EXPECT_EQ(r.rows[1].cells, rows[1]);
}

}  // namespace
}  // namespace vitrine::survey

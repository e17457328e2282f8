#include "vitrine/detect/classes.h"

#include <gtest/gtest.h>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::detect {
namespace {

TEST(Classes, DefaultHasNineOfficeClassesWithMobility) {
  ClassConfig c = DefaultClassConfig();
  ASSERT_EQ(c.classes.size(), 9u);
  EXPECT_EQ(c.Find(1)->mobility, Mobility::kMovable);
  EXPECT_EQ(c.Find(62)->mobility, Mobility::kMovable);
  EXPECT_EQ(c.Find(72)->label, "monitor");
  EXPECT_EQ(c.Find(72)->mobility, Mobility::kPartiallyMovable);
  EXPECT_EQ(c.Find(76)->mobility, Mobility::kPartiallyMovable);
  EXPECT_EQ(c.Find(67)->label, "desk");
  EXPECT_EQ(c.Find(67)->mobility, Mobility::kImmovable);
  EXPECT_EQ(c.Find(82)->mobility, Mobility::kImmovable);
  EXPECT_EQ(c.Find(63)->mobility, Mobility::kImmovable);
  EXPECT_EQ(c.Find(3), nullptr);
  EXPECT_EQ(c.UpdatePeriod(Mobility::kPartiallyMovable), 300);
  EXPECT_EQ(c.UpdatePeriod(Mobility::kImmovable), 86400);
  // Model indices for the COCO-80 order: person 0, chair 56, tv 62, dining table 60 ...
  auto idx = c.ClassIndices(eval::Coco80Categories());
  EXPECT_EQ(idx.size(), 9u);
  EXPECT_EQ(idx[0], 0);
  EXPECT_EQ(idx[1], 56);
}

TEST(Classes, YamlAndJsonRoundTrip) {
  testing::TempDir tmp;
  ClassConfig c = DefaultClassConfig();
  c.classes[0].mobility = Mobility::kImmovable;
  c.partially_movable_period_s = 60;
  ModelThresholds t;
  t.default_threshold = 0.3f;
  t.per_class = {{1, 0.35f}, {67, 0.125f}};  // person, dining table (a name with a space)
  c.score_thresholds["yolox-nano-640"] = t;
  c.score_thresholds["other"] = ModelThresholds{0.5f, {}};
  for (const char* name : {"c.yaml", "c.json"}) {
    SaveClassConfig(tmp / name, c);
    ClassConfig r = LoadClassConfig(tmp / name);
    ASSERT_EQ(r.classes.size(), c.classes.size()) << name;
    for (size_t i = 0; i < c.classes.size(); ++i) {
      EXPECT_EQ(r.classes[i].category_id, c.classes[i].category_id);
      EXPECT_EQ(r.classes[i].label, c.classes[i].label);
      EXPECT_EQ(r.classes[i].mobility, c.classes[i].mobility);
    }
    EXPECT_EQ(r.partially_movable_period_s, 60);
    EXPECT_EQ(r.score_thresholds, c.score_thresholds) << name;
  }
}

TEST(Classes, HandWrittenYamlWithDarknetNames) {
  testing::TempDir tmp;
  WriteFileAtomically(tmp / "c.yaml",
                      "classes:\n  - { name: diningtable, label: desk, mobility: immovable }\n"
                      "  - { name: person, mobility: movable }\nupdate_period_s: { movable: 0.5 }\n");
  ClassConfig r = LoadClassConfig(tmp / "c.yaml");
  ASSERT_EQ(r.classes.size(), 2u);
  EXPECT_EQ(r.classes[0].category_id, 67);
  EXPECT_EQ(r.classes[1].label, "person");
  EXPECT_EQ(r.movable_period_s, 0.5);
  EXPECT_EQ(r.immovable_period_s, 86400);
}

TEST(Classes, ShippedConfigEqualsDefault) {
  ClassConfig shipped = LoadClassConfig(fs::path(VITRINE_TEST_SOURCE_DIR) / "data/detect/office_classes.yaml");
  ClassConfig def = DefaultClassConfig();
  ASSERT_EQ(shipped.classes.size(), def.classes.size());
  for (size_t i = 0; i < def.classes.size(); ++i) {
    EXPECT_EQ(shipped.classes[i].category_id, def.classes[i].category_id);
    EXPECT_EQ(shipped.classes[i].label, def.classes[i].label);
    EXPECT_EQ(shipped.classes[i].mobility, def.classes[i].mobility);
  }
  EXPECT_EQ(shipped.immovable_period_s, def.immovable_period_s);
  // Fitted thresholds for the default model are shipped (vitrine eval detect --fit-thresholds).
  EXPECT_TRUE(shipped.score_thresholds.count("yolox-nano-640"));
  EXPECT_EQ(LoadClassConfigOrDefault("").score_thresholds, shipped.score_thresholds);
}

TEST(Classes, MalformedConfigsNameFileAndProblem) {
  testing::TempDir tmp;
  auto expect = [&](const std::string& text, const std::string& needle) {
    WriteFileAtomically(tmp / "bad.yaml", text);
    try {
      LoadClassConfig(tmp / "bad.yaml");
      ADD_FAILURE() << text;
    } catch (const InputError& e) {
      std::string m = e.what();
      EXPECT_NE(m.find("bad.yaml"), std::string::npos) << m;
      EXPECT_NE(m.find(needle), std::string::npos) << m;
    }
  };
  expect("classes:\n  - { name: unicorn, mobility: movable }\n", "unicorn");
  expect("classes:\n  - { name: chair, mobility: flying }\n", "flying");
  expect("classes:\n  - { name: chair }\n", "no mobility");
  expect("classes: 3\n", "list");
  expect("- 1\n- 2\n", "top level");  // a list, not a map: was a raw cv::Exception (exit 1)
  expect("classes:\n  - { name: chair, mobility: movable }\n  - { id: 62, mobility: immovable }\n", "twice");
  // Found by fuzz/classes_fuzz: OpenCV's YAML parser throws std::length_error (not a cv::Exception)
  // on this text, which escaped as an internal error.
  expect("%YAML:1.\n   s:4\n   :", "cannot parse");
  const std::string one = "classes:\n  - { name: chair, mobility: movable }\n";
  expect(one + "score_thresholds: 0.3\n", "score_thresholds must be a mapping");
  expect(one + "score_thresholds:\n  m: { unicorn: 0.3 }\n", "unicorn");
  expect(one + "score_thresholds:\n  m: { chair: 1.5 }\n", "chair must be a number in [0, 1]");
  expect(one + "score_thresholds:\n  m: [0.3]\n", "score_thresholds.m");
  EXPECT_THROW(LoadClassConfig(tmp / "missing.yaml"), InputError);
}

// Read with yaml-cpp: OpenCV's "%YAML:1.0" header is accepted, and the class list may be a block list.
TEST(Classes, OpenCvHeaderAndBlockList) {
  const ClassConfig r = ParseClassConfig(
      "%YAML:1.0\n---\nclasses:\n  - name: chair\n    mobility: movable\n  - id: 72\n    label: seat\n"
      "    mobility: immovable\nupdate_period_s:\n  immovable: 3600\n",
      "c.yaml", false);
  ASSERT_EQ(r.classes.size(), 2u);
  EXPECT_EQ(r.classes[0].category_id, 62);
  EXPECT_EQ(r.classes[1].label, "seat");
  EXPECT_EQ(r.classes[1].mobility, Mobility::kImmovable);
  EXPECT_EQ(r.immovable_period_s, 3600);
  // Numbers are not names or mobilities; a numeric label falls back to the class name (as with FileStorage).
  EXPECT_THROW(ParseClassConfig("classes: [ { name: 5, mobility: movable } ]\n", "c.yaml", false), InputError);
  EXPECT_THROW(ParseClassConfig("classes: [ { id: \"1\", mobility: movable } ]\n", "c.yaml", false), InputError);
  EXPECT_EQ(ParseClassConfig("classes: [ { id: 1, label: 7, mobility: movable } ]\n", "c.yaml", false).classes[0].label,
            "person");
}

// Found by fuzz/classes_fuzz (/work/notes/fuzz_findings/classes_opencv_yaml_hang.yaml): OpenCV 4.6's
// FileStorage YAML parser never returned on this text. Deep nesting is refused before yaml-cpp's
// recursive parser sees it.
TEST(Classes, TextThatHungOpenCvAndDeepNestingAreInputErrors) {
  const std::string hang =
      "# Vitrine classes of interest \bCOCO names or ids) and how often the twin refreshes them.\n"
      "# mo: refrigerator, mobility: immovable }, label: desk, mobility: immovable }\n"
      "  - { name: refrigerator, label: refrigerator, mobility: immovable }\n"
      "&  - { name: couch, label name: dining table, label: desk, mobility: immovab]e }\n"
      "  - { name: refrigeratoR, label/movable: 86400 }\n";
  ASSERT_EQ(hang.size(), 366u);
  for (const bool json : {false, true}) {
    try {
      ParseClassConfig(hang, "hang.yaml", json);
      ADD_FAILURE() << "accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.input(), "hang.yaml");
    }
  }
  try {
    ParseClassConfig("classes: " + std::string(5000, '[') + "\n", "deep.yaml", false);
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.input(), "deep.yaml");
    EXPECT_NE(std::string(e.what()).find("nesting deeper than 64"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace vitrine::detect

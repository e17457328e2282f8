#include "vitrine/detect/dataset.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::detect {
namespace {

using eval::CocoDataset;
using vitrine::testing::SharedData;
using vitrine::testing::TempDir;

CocoDataset SharedGt() { return eval::ReadCocoDataset(SharedData("detection/coco_val2017_indoor/instances.json")); }

// Same images, same boxes per image and class (order-free), up to `tol` pixels.
void ExpectSameBoxes(const CocoDataset& a, const CocoDataset& b, double tol, bool skip_crowd = false) {
  ASSERT_EQ(a.images.size(), b.images.size());
  for (const auto& im : a.images) {
    const eval::CocoImage* other = b.FindImage(im.id);
    ASSERT_NE(other, nullptr) << im.id;
    EXPECT_EQ(other->file_name, im.file_name);
    EXPECT_EQ(other->width, im.width);
    EXPECT_EQ(other->height, im.height);
  }
  auto key = [](const eval::CocoAnnotation& x) { return std::make_pair(x.image_id, x.category_id); };
  std::vector<const eval::CocoAnnotation*> bs;
  for (const auto& x : b.annotations) bs.push_back(&x);
  size_t expected = 0;
  for (const auto& x : a.annotations) {
    if (skip_crowd && x.iscrowd) continue;
    ++expected;
    bool found = false;
    for (auto& y : bs) {
      if (!y || key(*y) != key(x)) continue;
      bool same = true;
      for (int k = 0; k < 4; ++k) same = same && std::abs(y->bbox[k] - x.bbox[k]) <= tol;
      if (same) {
        y = nullptr;
        found = true;
        break;
      }
    }
    EXPECT_TRUE(found) << "annotation " << x.id << " lost";
  }
  EXPECT_EQ(b.annotations.size(), expected);
}

TEST(Dataset, CocoCvatCocoRoundTrip) {
  TempDir tmp;
  CocoDataset gt = SharedGt();
  WriteCvatXml(tmp / "a.xml", gt);
  CocoDataset back = ReadCvatXml(tmp / "a.xml");
  ExpectSameBoxes(gt, back, 0.005 + 1e-9);
  // Label set = the 80 COCO names, so ids come back as COCO ids.
  EXPECT_EQ(back.categories.size(), gt.categories.size());
  EXPECT_EQ(back.FindCategory("dining table")->id, 67);
}

TEST(Dataset, CocoYoloCocoRoundTrip) {
  TempDir tmp;
  CocoDataset gt = SharedGt();
  WriteYoloDataset(tmp / "labels", gt);
  EXPECT_TRUE(fs::exists(tmp / "labels/classes.txt"));
  EXPECT_TRUE(fs::exists(tmp / "labels/000000491008.txt"));
  CocoDataset back = ReadYoloDataset(tmp / "labels", SharedData("detection/coco_val2017_indoor/images"));
  // 6 decimals of a normalised coordinate: < 1e-3 px at 640 px.
  ExpectSameBoxes(gt, back, 2e-3, /*skip_crowd=*/true);
}

TEST(Dataset, YoloCvatYoloKeepsEveryLine) {
  // YOLO -> CVAT -> YOLO keeps every line (custom, non-COCO class names).
  TempDir tmp;
  fs::create_directories(tmp / "y");
  cv::imwrite((tmp / "y/a.png").string(), cv::Mat(100, 200, CV_8UC3, cv::Scalar(1, 2, 3)));
  cv::imwrite((tmp / "y/b.png").string(), cv::Mat(50, 50, CV_8UC3, cv::Scalar(1, 2, 3)));
  WriteFileAtomically(tmp / "y/classes.txt", "desk\nmonitor\n");
  WriteFileAtomically(tmp / "y/a.txt", "1 0.5 0.5 0.25 0.5\n0 0.1 0.2 0.2 0.4\n");
  CocoDataset y = ReadYoloDataset(tmp / "y");
  ASSERT_EQ(y.images.size(), 2u);
  ASSERT_EQ(y.annotations.size(), 2u);
  EXPECT_EQ(y.categories[0].name, "desk");
  EXPECT_EQ(y.categories[1].id, 2);
  EXPECT_DOUBLE_EQ(y.annotations[0].bbox[0], 75);
  EXPECT_DOUBLE_EQ(y.annotations[0].bbox[3], 50);
  WriteCvatXml(tmp / "c.xml", y);
  CocoDataset c = ReadCvatXml(tmp / "c.xml");
  ExpectSameBoxes(y, c, 0.005);
  WriteYoloDataset(tmp / "y2", c);
  EXPECT_EQ(ReadFile(tmp / "y2/a.txt"), "1 0.500000 0.500000 0.250000 0.500000\n0 0.100000 0.200000 0.200000 0.400000\n");
  EXPECT_EQ(ReadFile(tmp / "y2/b.txt"), "");
  EXPECT_EQ(ReadFile(tmp / "y2/classes.txt"), "desk\nmonitor\n");
}

TEST(Dataset, FilterKeepsChosenClasses) {
  CocoDataset gt = SharedGt();
  FilterOptions o;
  o.category_ids = ParseClassList("interest", &gt);
  ASSERT_EQ(o.category_ids.size(), 9u);
  CocoDataset f = FilterDataset(gt, o);
  EXPECT_EQ(f.categories.size(), 9u);
  EXPECT_EQ(f.images.size(), gt.images.size());
  size_t n = 0;
  for (const auto& a : gt.annotations) n += std::count(o.category_ids.begin(), o.category_ids.end(), a.category_id) > 0;
  EXPECT_EQ(f.annotations.size(), n);
  EXPECT_EQ(f.licenses_json, gt.licenses_json);
  o.category_ids = ParseClassList("refrigerator, couch", &gt);
  o.drop_empty_images = true;
  o.remap_ids = true;
  CocoDataset g = FilterDataset(gt, o);
  EXPECT_EQ(g.categories.size(), 2u);
  EXPECT_EQ(g.categories[0].id, 1);
  EXPECT_LE(g.images.size(), 4u);
  for (const auto& a : g.annotations) EXPECT_TRUE(a.category_id == 1 || a.category_id == 2);
  EXPECT_THROW(ParseClassList("unicorn", &gt), OptionsError);
  EXPECT_EQ(ParseClassList("sofa,72"), (std::vector<int>{63, 72}));
}

TEST(Dataset, MalformedFilesNameFileAndProblem) {
  TempDir tmp;
  auto expect = [](auto&& fn, const std::string& file, const std::string& needle) {
    try {
      fn();
      ADD_FAILURE() << "no error, expected " << needle;
    } catch (const InputError& e) {
      std::string m = e.what();
      EXPECT_NE(m.find(file), std::string::npos) << m;
      EXPECT_NE(m.find(needle), std::string::npos) << m;
    }
  };
  WriteFileAtomically(tmp / "bad.xml", "<annotations><image id='0' name='a.jpg' width='10'></image></annotations>");
  expect([&] { ReadCvatXml(tmp / "bad.xml"); }, "bad.xml", "height");
  WriteFileAtomically(tmp / "bad2.xml", "<annotations><image id='0' name='a.jpg' width='10' height='10'>"
                                        "<box label='x' xtl='a' ytl='0' xbr='1' ybr='1'/></image></annotations>");
  expect([&] { ReadCvatXml(tmp / "bad2.xml"); }, "bad2.xml", "not a number");
  WriteFileAtomically(tmp / "bad3.xml", "<annotations><image");
  expect([&] { ReadCvatXml(tmp / "bad3.xml"); }, "bad3.xml", "XML");
  WriteFileAtomically(tmp / "bad4.xml", "<root/>");
  expect([&] { ReadCvatXml(tmp / "bad4.xml"); }, "bad4.xml", "annotations");
  // Numbers no int64/int holds: an id of 1e300 was cast (undefined behaviour, a garbage id) and
  // a width of 2^32 + 10 wrapped to 10.
  expect([&] { ParseCvatXml("<annotations><image id='1e300' name='a' width='9' height='9'/></annotations>", "big.xml"); },
         "big.xml", "out of range");
  expect([&] { ParseCvatXml("<annotations><image id='1' name='a' width='4294967306' height='9'/></annotations>", "wide.xml"); },
         "wide.xml", "bad size");

  fs::create_directories(tmp / "y");
  cv::imwrite((tmp / "y/a.png").string(), cv::Mat(10, 10, CV_8UC1, cv::Scalar(0)));
  WriteFileAtomically(tmp / "y/classes.txt", "a\n");
  WriteFileAtomically(tmp / "y/a.txt", "0 0.5 0.5 0.5\n");
  expect([&] { ReadYoloDataset(tmp / "y"); }, "a.txt", "line 1");
  WriteFileAtomically(tmp / "y/a.txt", "3 0.5 0.5 0.5 0.5\n");
  expect([&] { ReadYoloDataset(tmp / "y"); }, "a.txt", "class 3");
  WriteFileAtomically(tmp / "y/a.txt", "0 0.5 0.5 0.5 0.5\n0 1.5 0.5 0.5 0.5\n");
  expect([&] { ReadYoloDataset(tmp / "y"); }, "a.txt", "line 2");
  WriteFileAtomically(tmp / "y/a.txt", "");
  WriteFileAtomically(tmp / "y/orphan.txt", "0 0.5 0.5 0.5 0.5\n");
  expect([&] { ReadYoloDataset(tmp / "y"); }, "orphan.txt", "no image");
  fs::remove(tmp / "y/orphan.txt");
  fs::remove(tmp / "y/classes.txt");
  expect([&] { ReadYoloDataset(tmp / "y"); }, "y", "classes.txt");
}

}  // namespace
}  // namespace vitrine::detect

#include "vitrine/cloud/pcd_io.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <open3d/geometry/PointCloud.h>
#include <open3d/io/PointCloudIO.h>
#include <random>

#include "vitrine/cloud/cloud_test_util.h"
#include "vitrine/core/error.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::cloud {
namespace {

using test::ExpectSameCloud;
PointCloud RandomCloud(std::size_t n, bool normals, bool colors, unsigned seed = 1) { return test::RandomCloud(n, normals, colors, seed, true); }

TEST(Pcd, RoundTripBinaryAndAscii) {
  testing::TempDir dir;
  for (bool binary : {true, false}) {
    for (int attrs = 0; attrs < 4; ++attrs) {
      const PointCloud cloud = RandomCloud(1000 + attrs, attrs & 1, attrs & 2, attrs);
      const auto path = dir / fmt::format("c{}{}.pcd", binary, attrs);
      PcdWriteOptions o;
      o.binary = binary;
      o.viewpoint = {1.5, -2, 0.25};
      WritePcd(path, cloud, o);
      PcdInfo info;
      ExpectSameCloud(cloud, ReadPcd(path, &info));
      EXPECT_EQ(info.width, cloud.size());
      EXPECT_EQ(info.height, 1u);
      EXPECT_EQ(info.viewpoint, o.viewpoint);
    }
  }
  WritePcd(dir / "empty.pcd", PointCloud{});
  EXPECT_TRUE(ReadPcd(dir / "empty.pcd").empty());
  // The header lists the fields in PCL's PointXYZRGBNormal order.
  WritePcd(dir / "h.pcd", RandomCloud(3, true, true));
  EXPECT_NE(ReadFile(dir / "h.pcd").find("FIELDS x y z rgb normal_x normal_y normal_z\n"), std::string::npos);
}

TEST(Pcd, Open3DReadsOurFilesIdentically) {
  testing::TempDir dir;
  const PointCloud cloud = RandomCloud(70000, true, true, 42);  // more than one streamed chunk
  for (bool binary : {true, false}) {
    const auto path = dir / (binary ? "b.pcd" : "a.pcd");
    PcdWriteOptions o;
    o.binary = binary;
    WritePcd(path, cloud, o);
    open3d::geometry::PointCloud o3d;
    ASSERT_TRUE(open3d::io::ReadPointCloud(path.string(), o3d));
    ASSERT_EQ(o3d.points_.size(), cloud.size());
    ASSERT_EQ(o3d.colors_.size(), cloud.size());
    ASSERT_EQ(o3d.normals_.size(), cloud.size());
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      ASSERT_EQ(o3d.points_[i].cast<float>(), cloud.points[i]) << i;
      ASSERT_EQ(o3d.normals_[i].cast<float>(), cloud.normals[i]) << i;
      ASSERT_NEAR(o3d.colors_[i].x() * 255.0, cloud.colors[i].r, 1e-9) << i;
      ASSERT_NEAR(o3d.colors_[i].y() * 255.0, cloud.colors[i].g, 1e-9) << i;
      ASSERT_NEAR(o3d.colors_[i].z() * 255.0, cloud.colors[i].b, 1e-9) << i;
    }
  }
}

TEST(Pcd, ReadsOpen3DFilesIncludingBinaryCompressed) {
  testing::TempDir dir;
  const PointCloud cloud = RandomCloud(5000, true, true, 7);
  open3d::geometry::PointCloud o3d;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    o3d.points_.push_back(cloud.points[i].cast<double>());
    o3d.normals_.push_back(cloud.normals[i].cast<double>());
    o3d.colors_.emplace_back(cloud.colors[i].r / 255.0, cloud.colors[i].g / 255.0, cloud.colors[i].b / 255.0);
  }
  for (int mode = 0; mode < 3; ++mode) {
    const auto path = dir / fmt::format("o3d{}.pcd", mode);
    ASSERT_TRUE(open3d::io::WritePointCloud(path.string(), o3d, open3d::io::WritePointCloudOption(mode == 0, mode == 2)));
    if (mode == 2) {
      ASSERT_NE(ReadFile(path).find("DATA binary_compressed"), std::string::npos);
    }
    const PointCloud back = ReadPcd(path);
    ASSERT_EQ(back.size(), cloud.size()) << mode;
    ASSERT_EQ(back.colors, cloud.colors) << mode;
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      // Open3D's ASCII writer prints 10 significant digits; its binary files are exact.
      ASSERT_NEAR((back.points[i] - cloud.points[i]).norm(), 0.0, mode == 0 ? 1e-6 : 0.0) << mode << " " << i;
      ASSERT_NEAR((back.normals[i] - cloud.normals[i]).norm(), 0.0, mode == 0 ? 1e-6 : 0.0) << mode << " " << i;
    }
  }
}

TEST(Pcd, ReadsPclStyleLayouts) {
  // Doubles, a padding field, an unknown COUNT 2 field, rgb as PCL >= 1.8 writes it in ASCII
  // (the packed uint32, alpha 255), an organised 2x2 cloud with a NaN hole, CRLF lines.
  const std::string ascii =
      "# .PCD v0.7\r\nVERSION .7\r\nFIELDS x y z _ rgb hist\r\nSIZE 8 8 8 4 4 4\r\nTYPE F F F U F F\r\nCOUNT 1 1 1 1 1 2\r\n"
      "WIDTH 2\r\nHEIGHT 2\r\nVIEWPOINT 1 2 3 1 0 0 0\r\nPOINTS 4\r\nDATA ascii\r\n"
      "0.5 1 2 0 4294901760 9 9\r\n1 2 3 0 4278190335 0 0\r\nnan nan nan 0 0 0 0\r\n\r\n-1 -2 -3 0 4278255360 1 1\r\n";
  PcdInfo info;
  const PointCloud c = ParsePcd(ascii, "a.pcd", &info);
  ASSERT_EQ(c.size(), 3u);
  EXPECT_EQ(info.dropped_non_finite, 1u);
  EXPECT_EQ(info.width, 2u);
  EXPECT_EQ(info.height, 2u);
  EXPECT_EQ(info.viewpoint, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(c.points[0], Eigen::Vector3f(0.5f, 1, 2));
  EXPECT_EQ(c.points[2], Eigen::Vector3f(-1, -2, -3));
  EXPECT_EQ(c.colors[0], (Rgb{255, 0, 0}));
  EXPECT_EQ(c.colors[1], (Rgb{0, 0, 255}));
  EXPECT_EQ(c.colors[2], (Rgb{0, 255, 0}));
  EXPECT_FALSE(c.HasNormals());
  // The same in binary with an I2 field in front of x and U4 colours.
  std::string bin = "VERSION 0.7\nFIELDS ring x y z rgba\nSIZE 2 4 4 4 4\nTYPE I F F F U\nWIDTH 2\nHEIGHT 1\nDATA binary\n";
  auto put = [&](auto v) { bin.append(reinterpret_cast<const char*>(&v), sizeof(v)); };
  put(std::int16_t{-3}), put(1.0f), put(2.0f), put(3.0f), put(std::uint32_t{0xFF102030});
  put(std::int16_t{4}), put(4.0f), put(5.0f), put(6.0f), put(std::uint32_t{0x00000001});
  const PointCloud b = ParsePcd(bin, "b.pcd");
  ASSERT_EQ(b.size(), 2u);
  EXPECT_EQ(b.points[1], Eigen::Vector3f(4, 5, 6));
  EXPECT_EQ(b.colors[0], (Rgb{0x10, 0x20, 0x30}));
  EXPECT_EQ(b.colors[1], (Rgb{0, 0, 1}));
}

std::string ErrorOf(const std::string& content) {
  try {
    ParsePcd(content, "f.pcd");
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Pcd, MalformedHeadersGiveClearErrors) {
  const std::string good_tail = "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n";
  const std::string fields = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"", "empty file"},
      {"VERSION 0.7\n" + fields + "WIDTH 1\nHEIGHT 1\n", "no DATA line"},
      {"SIZE 4 4 4\n" + good_tail, "SIZE before FIELDS"},
      {"FIELDS x y z\nSIZE 4 4\nTYPE F F F\n" + good_tail, "SIZE has 2 entries for 3 fields"},
      {"FIELDS x y z\nSIZE 4 4 3\nTYPE F F F\n" + good_tail, "SIZE '3' is not 1, 2, 4 or 8"},
      {"FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\n" + good_tail, "TYPE 'Q' is not F, I or U"},
      {"FIELDS x y z\nSIZE 4 4 2\nTYPE F F F\n" + good_tail, "float of size 2"},
      {"FIELDS x y x\nSIZE 4 4 4\nTYPE F F F\n" + good_tail, "field 'x' listed twice"},
      {"FIELDS x y z\nTYPE F F F\n" + good_tail, "no SIZE line"},
      {"FIELDS x y z\nSIZE 4 4 4\n" + good_tail, "no TYPE line"},
      {fields + "COUNT 1 0 1\n" + good_tail, "COUNT '0'"},
      {fields + "WIDTH 2\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n", "POINTS 1 differs from WIDTH x HEIGHT = 2"},
      {fields + "WIDTH -1\nHEIGHT 1\nDATA ascii\n", "WIDTH needs one non-negative integer"},
      {fields + "HEIGHT 1\nDATA ascii\n", "needs WIDTH and HEIGHT"},
      {fields + "VIEWPOINT 0 0 0 1 0 0\n" + good_tail, "VIEWPOINT needs 7 numbers"},
      {fields + "WIDTH 1\nHEIGHT 1\nDATA zip\n", "unknown DATA format 'zip'"},
      {fields + "HELLO 1\n" + good_tail, "unknown keyword 'HELLO'"},
      {"FIELDS a b c\nSIZE 4 4 4\nTYPE F F F\n" + good_tail, "lack x, y or z"},
      {"FIELDS x y z rgb\nSIZE 4 4 4 2\nTYPE F F F U\n" + good_tail, "field 'rgb' has size 2"},
      {fields + "WIDTH 2\nHEIGHT 1\nDATA ascii\n1 2 3\n", "ends after 1 of 2 points"},
      {fields + good_tail + "", "(no error)"},
      {fields + "WIDTH 1\nHEIGHT 1\nDATA ascii\n1 2\n", "2 values, the fields need 3"},
      {fields + "WIDTH 1\nHEIGHT 1\nDATA ascii\n1 2 x\n", "bad value 'x' for field 'z'"},
      {fields + "WIDTH 1000000000\nHEIGHT 1000\nDATA binary\n", "(truncated?)"},
      {fields + "WIDTH 2\nHEIGHT 1\nDATA binary\n0123456789ab", "2 points need 24 bytes of data, the file has 12"},
      {fields + "WIDTH 1\nHEIGHT 1\nDATA binary_compressed\n\x05", "lacks its size words"},
  };
  for (const auto& [content, expected] : cases) {
    const std::string message = ErrorOf(content);
    EXPECT_NE(message.find(expected), std::string::npos) << "content:\n" << content << "\nmessage: " << message;
    if (expected != "(no error)") {
      EXPECT_EQ(message.rfind("f.pcd", 0), 0u) << message;  // names the input
    }
  }
}

TEST(Pcd, TruncatedOrGarbledFilesThrowInputErrorOnly) {
  testing::TempDir dir;
  const PointCloud cloud = RandomCloud(20, true, true, 3);
  for (bool binary : {true, false}) {
    PcdWriteOptions o;
    o.binary = binary;
    WritePcd(dir / "f.pcd", cloud, o);
    const std::string full = ReadFile(dir / "f.pcd");
    const std::size_t body = full.find("DATA ") + (binary ? 12 : 11);
    ASSERT_EQ(full[body - 1], '\n');
    // Every cut inside the header or the binary body must be reported; an ASCII cut may
    // end on a shorter but valid number, so it must either throw InputError or give 20 points.
    for (std::size_t cut = 0; cut < full.size(); ++cut) {
      const std::string part = full.substr(0, cut);
      try {
        const PointCloud c = ParsePcd(part, "cut.pcd");
        EXPECT_TRUE(!binary && cut > body && c.size() == cloud.size()) << "cut at " << cut << " of " << full.size();
      } catch (const InputError&) {
      } catch (const std::exception& e) {
        ADD_FAILURE() << "cut at " << cut << ": not an InputError: " << e.what();
      }
    }
    // Random byte garbling of the header (and some of the body): InputError or a consistent cloud.
    std::mt19937 rng(binary ? 11 : 12);
    using namespace std::string_literals;
    const std::string alphabet = "0123456789 -.\nxyzFIUrgb_#\r\tDATAWIDTHPOINTS\0\xff"s;
    std::uniform_int_distribution<std::size_t> at(0, body + 16), pick(0, alphabet.size() - 1), how_many(1, 4);
    int errors = 0;
    for (int trial = 0; trial < 3000; ++trial) {
      std::string g = full;
      for (std::size_t k = how_many(rng); k > 0; --k) g[std::min(at(rng), g.size() - 1)] = alphabet[pick(rng)];
      try {
        const PointCloud c = ParsePcd(g, "g.pcd");
        EXPECT_NO_THROW(c.Check());
        EXPECT_TRUE(c.colors.empty() || c.colors.size() == c.size());
        EXPECT_TRUE(c.normals.empty() || c.normals.size() == c.size());
      } catch (const InputError&) {
        ++errors;
      } catch (const std::exception& e) {
        ADD_FAILURE() << "trial " << trial << ": not an InputError: " << e.what();
      }
    }
    EXPECT_GT(errors, 100);  // the garbling does hit the header
  }
}

TEST(Pcd, CorruptCompressedDataIsRejected) {
  testing::TempDir dir;
  open3d::geometry::PointCloud o3d;
  for (int i = 0; i < 500; ++i) o3d.points_.emplace_back(i * 0.01, 0.5, -i * 0.02);
  ASSERT_TRUE(open3d::io::WritePointCloud((dir / "c.pcd").string(), o3d, open3d::io::WritePointCloudOption(false, true)));
  const std::string full = ReadFile(dir / "c.pcd");
  ASSERT_EQ(ParsePcd(full, "c.pcd").size(), 500u);
  const std::size_t body = full.find("binary_compressed\n") + 18;
  for (std::size_t cut = body; cut < full.size(); cut += 7) {
    EXPECT_THROW(ParsePcd(full.substr(0, cut), "c.pcd"), InputError) << cut;
  }
  std::mt19937 rng(5);
  for (int trial = 0; trial < 500; ++trial) {
    std::string g = full;
    g[body + 8 + rng() % (g.size() - body - 8)] = static_cast<char>(rng());
    try {
      ParsePcd(g, "c.pcd");  // may decode to other (finite or dropped) values
    } catch (const InputError&) {
    }
  }
}


TEST(Pcd, DataBeyondTheDeclaredPointsIsRefused) {
  const std::string head = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nPOINTS 1\n";
  EXPECT_EQ(ErrorOf(head + "DATA ascii\n1 2 3\n\n"), "(no error)");
  EXPECT_NE(ErrorOf(head + "DATA ascii\n1 2 3\n4 5 6\n").find("data after the 1 points"), std::string::npos);
  const std::string one(12, '\0');
  EXPECT_EQ(ErrorOf(head + "DATA binary\n" + one), "(no error)");
  EXPECT_EQ(ErrorOf(head + "DATA binary\n" + one + "\n"), "(no error)");
  const std::string message = ErrorOf(head + "DATA binary\n" + one + one);
  EXPECT_NE(message.find("12 bytes of data after the 1 points"), std::string::npos) << message;
  EXPECT_EQ(message.rfind("f.pcd", 0), 0u) << message;
}

}  // namespace
}  // namespace vitrine::cloud

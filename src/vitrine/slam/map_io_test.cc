#include "vitrine/slam/map_io.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <bit>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>

#include "vitrine/core/error.h"
#include "vitrine/core/output_transaction.h"
#include "vitrine/slam/slam_system.h"
#include "vitrine/synth/scene.h"
#include "vitrine/synth/sequence.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::slam {
namespace {

using vitrine::testing::TempDir;

template <typename F>
std::string InputErrorOf(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no InputError";
  return "";
}

// splitmix64: the same numbers with every standard library (the golden checksum below).
class Numbers {
 public:
  explicit Numbers(std::uint64_t seed) : state_(seed) {}
  std::uint64_t Next() {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * static_cast<double>(Next() >> 11) * 0x1.0p-53; }
  int Int(int n) { return static_cast<int>(Next() % static_cast<std::uint64_t>(n)); }

 private:
  std::uint64_t state_;
};

MapFileInfo TestInfo() {
  MapFileInfo info;
  info.mode = SensorMode::kRgbd;
  info.camera = {525.5, 524.25, 319.5, 239.75, 640, 480};
  info.distortion = {0.1, -0.25, 0.001, -0.002, 0.05};
  info.baseline = 0.08;
  info.scale_factor = 1.2;
  info.levels = 8;
  info.description = "hand-built test map";
  return info;
}

// Keyframes 0, 2, 3, 5 (ids with gaps), `keypoints` each; points observed by 2..3 keyframes,
// some keypoints without a point, some without depth (right_u NaN).
Map MakeMap(int keypoints = 24, int point_count = 30) {
  Numbers rnd(42);
  Map map;
  for (int id : {0, 2, 3, 5}) {
    auto f = std::make_shared<FrameFeatures>();
    f->width = 640, f->height = 480;
    f->min_u = -3.25, f->max_u = 643.5, f->min_v = -2.125, f->max_v = 482.0625;
    for (int i = 0; i < keypoints; ++i) {
      cv::KeyPoint k(static_cast<float>(rnd.Uniform(0, 640)), static_cast<float>(rnd.Uniform(0, 480)),
                     static_cast<float>(rnd.Uniform(7, 40)), static_cast<float>(rnd.Uniform(0, 360)),
                     static_cast<float>(rnd.Uniform(0, 1e-3)), rnd.Int(8), i % 5 == 0 ? 3 : -1);
      f->keypoints.push_back(k);
      f->pixels.emplace_back(k.pt.x + rnd.Uniform(-2, 2), k.pt.y + rnd.Uniform(-2, 2));
      const bool has_depth = i % 4 != 1;
      const float z = static_cast<float>(rnd.Uniform(0.3, 5));
      f->depth.push_back(has_depth ? z : -1.0f);
      f->right_u.push_back(has_depth ? static_cast<float>(f->pixels.back().x() - 42.0 / z)
                                     : std::numeric_limits<float>::quiet_NaN());
    }
    f->descriptors.create(keypoints, 32, CV_8U);
    for (int i = 0; i < keypoints; ++i) {
      for (int b = 0; b < 32; ++b) f->descriptors.at<unsigned char>(i, b) = static_cast<unsigned char>(rnd.Next());
    }
    f->BuildGrid();
    Keyframe kf;
    kf.id = id;
    kf.frame_index = 10 * id + 1;
    kf.timestamp = 1305031102.175304 + 0.1 * id;
    const Eigen::Vector3d axis = Eigen::Vector3d(rnd.Uniform(-1, 1), rnd.Uniform(-1, 1), rnd.Uniform(-1, 1)).normalized();
    kf.camera_from_world = Eigen::Isometry3d::Identity();
    kf.camera_from_world.linear() = Eigen::AngleAxisd(rnd.Uniform(-3, 3), axis).toRotationMatrix();
    kf.camera_from_world.translation() = Eigen::Vector3d(rnd.Uniform(-2, 2), rnd.Uniform(-2, 2), rnd.Uniform(-2, 2));
    kf.features = f;
    kf.points.assign(static_cast<std::size_t>(keypoints), -1);
    map.keyframes().emplace(id, std::move(kf));
  }
  const std::vector<int> kf_ids = {0, 2, 3, 5};
  for (int n = 0; n < point_count; ++n) {
    MapPoint mp;
    mp.id = 3 * n + 1;
    mp.position = {rnd.Uniform(-5, 5), rnd.Uniform(-5, 5), rnd.Uniform(0, 8)};
    for (auto& b : mp.descriptor) b = static_cast<unsigned char>(rnd.Next());
    mp.normal = Eigen::Vector3d(rnd.Uniform(-1, 1), rnd.Uniform(-1, 1), rnd.Uniform(-1, 1)).normalized();
    mp.max_distance = rnd.Uniform(2, 9);
    mp.min_distance = mp.max_distance / 3.5831808;
    mp.visible = 5 + rnd.Int(10);
    mp.found = 1 + rnd.Int(5);
    map.points().emplace(mp.id, mp);
    const int observers = 2 + n % 2;
    const int first = rnd.Int(4);
    for (int j = 0; j < observers; ++j) {
      const int kf_id = kf_ids[static_cast<std::size_t>((first + j) % 4)];
      Keyframe& kf = map.keyframes().at(kf_id);
      for (int attempt = 0; attempt < 3 * keypoints; ++attempt) {
        const int kp = rnd.Int(keypoints);
        if (kf.points[static_cast<std::size_t>(kp)] < 0) {
          map.AddObservation(kf_id, kp, mp.id);
          break;
        }
      }
    }
    MapPoint& stored = map.points().at(mp.id);
    stored.first_keyframe = stored.observations.begin()->first;
    stored.reference_keyframe = stored.observations.rbegin()->first;
  }
  map.SetNextIds(6, 3 * point_count + 1);
  for (int id : kf_ids) map.UpdateCovisibility(id);
  return map;
}

template <typename T>
bool SameBits(T a, T b) {
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}

// Every stored field, exactly (bit for bit for floats: NaN right_u included).
void ExpectSameMap(const Map& a, const Map& b) {
  EXPECT_EQ(a.next_keyframe(), b.next_keyframe());
  EXPECT_EQ(a.next_point(), b.next_point());
  ASSERT_EQ(a.keyframes().size(), b.keyframes().size());
  for (const auto& [id, ka] : a.keyframes()) {
    SCOPED_TRACE("keyframe " + std::to_string(id));
    auto it = b.keyframes().find(id);
    ASSERT_NE(it, b.keyframes().end());
    const Keyframe& kb = it->second;
    EXPECT_EQ(ka.id, kb.id);
    EXPECT_EQ(ka.frame_index, kb.frame_index);
    EXPECT_TRUE(SameBits(ka.timestamp, kb.timestamp));
    EXPECT_TRUE(ka.camera_from_world.matrix() == kb.camera_from_world.matrix());
    EXPECT_EQ(ka.points, kb.points);
    EXPECT_EQ(ka.covisibility, kb.covisibility);
    EXPECT_EQ(kb.images, nullptr);
    ASSERT_TRUE(kb.features);
    const FrameFeatures& fa = *ka.features;
    const FrameFeatures& fb = *kb.features;
    EXPECT_EQ(fa.width, fb.width);
    EXPECT_EQ(fa.height, fb.height);
    EXPECT_TRUE(SameBits(fa.min_u, fb.min_u) && SameBits(fa.max_u, fb.max_u));
    EXPECT_TRUE(SameBits(fa.min_v, fb.min_v) && SameBits(fa.max_v, fb.max_v));
    ASSERT_EQ(fa.size(), fb.size());
    for (std::size_t i = 0; i < fa.size(); ++i) {
      const cv::KeyPoint &p = fa.keypoints[i], &q = fb.keypoints[i];
      EXPECT_TRUE(SameBits(p.pt.x, q.pt.x) && SameBits(p.pt.y, q.pt.y) && SameBits(p.size, q.size) &&
                  SameBits(p.angle, q.angle) && SameBits(p.response, q.response))
          << "keypoint " << i;
      EXPECT_EQ(p.octave, q.octave);
      EXPECT_EQ(p.class_id, q.class_id);
      EXPECT_TRUE(SameBits(fa.pixels[i].x(), fb.pixels[i].x()) && SameBits(fa.pixels[i].y(), fb.pixels[i].y()));
      EXPECT_TRUE(SameBits(fa.depth[i], fb.depth[i]));
      EXPECT_TRUE(SameBits(fa.right_u[i], fb.right_u[i]));
    }
    ASSERT_EQ(fb.descriptors.rows, static_cast<int>(fa.size()));
    if (fa.size() > 0) {
      EXPECT_EQ(fb.descriptors.type(), CV_8U);
      EXPECT_EQ(cv::norm(fa.descriptors, fb.descriptors, cv::NORM_HAMMING), 0);
    }
    // The grid was built: area searches agree with the original's.
    for (std::size_t i = 0; i < fa.size(); i += 5) {
      const auto& px = fa.pixels[i];
      EXPECT_EQ(fa.InArea(px.x(), px.y(), 30), fb.InArea(px.x(), px.y(), 30));
    }
  }
  ASSERT_EQ(a.points().size(), b.points().size());
  for (const auto& [id, pa] : a.points()) {
    SCOPED_TRACE("point " + std::to_string(id));
    auto it = b.points().find(id);
    ASSERT_NE(it, b.points().end());
    const MapPoint& pb = it->second;
    EXPECT_EQ(pa.id, pb.id);
    EXPECT_TRUE(pa.position == pb.position);
    EXPECT_EQ(pa.descriptor, pb.descriptor);
    EXPECT_TRUE(pa.normal == pb.normal);
    EXPECT_TRUE(SameBits(pa.min_distance, pb.min_distance) && SameBits(pa.max_distance, pb.max_distance));
    EXPECT_EQ(pa.observations, pb.observations);
    EXPECT_EQ(pa.first_keyframe, pb.first_keyframe);
    EXPECT_EQ(pa.reference_keyframe, pb.reference_keyframe);
    EXPECT_EQ(pa.visible, pb.visible);
    EXPECT_EQ(pa.found, pb.found);
    EXPECT_FALSE(pb.bad);
  }
}

void ExpectSameInfo(const MapFileInfo& a, const MapFileInfo& b) {
  EXPECT_EQ(b.version, kMapFormatVersion);
  EXPECT_EQ(a.mode, b.mode);
  EXPECT_TRUE(SameBits(a.camera.fx, b.camera.fx) && SameBits(a.camera.fy, b.camera.fy) &&
              SameBits(a.camera.cx, b.camera.cx) && SameBits(a.camera.cy, b.camera.cy));
  EXPECT_EQ(a.camera.width, b.camera.width);
  EXPECT_EQ(a.camera.height, b.camera.height);
  EXPECT_EQ(a.distortion, b.distortion);
  EXPECT_TRUE(SameBits(a.baseline, b.baseline));
  EXPECT_TRUE(SameBits(a.scale_factor, b.scale_factor));
  EXPECT_EQ(a.levels, b.levels);
  EXPECT_EQ(a.description, b.description);
}

TEST(MapFile, RoundTripsEveryField) {
  TempDir dir("vitrine_map_io");
  const Map map = MakeMap();
  ASSERT_GT(map.points().size(), 20u);
  // Covisibility is not empty (the test would not see it recomputed otherwise).
  ASSERT_FALSE(map.keyframes().at(0).covisibility.empty());
  const MapFileInfo info = TestInfo();
  WriteMap(dir / "map.vslam", map, info);
  const LoadedMap loaded = ReadMap(dir / "map.vslam");
  ExpectSameInfo(info, loaded.info);
  ExpectSameMap(map, loaded.map);
  // Writing the loaded map gives the same bytes.
  EXPECT_EQ(SerializeMap(loaded.map, loaded.info), ReadFile(dir / "map.vslam"));
}

TEST(MapFile, StereoInfoAndEmptyMapRoundTrip) {
  MapFileInfo info = TestInfo();
  info.mode = SensorMode::kStereo;
  info.distortion.clear();
  info.baseline = 0.537;
  info.levels = 3;
  info.scale_factor = 1.5;
  info.description.clear();
  Map empty;
  empty.SetNextIds(0, 0);
  const LoadedMap loaded = ParseMap(SerializeMap(empty, info), "empty.vslam");
  ExpectSameInfo(info, loaded.info);
  EXPECT_TRUE(loaded.map.keyframes().empty());
  EXPECT_TRUE(loaded.map.points().empty());
}

// A small map from literal values only (no arithmetic, so every compiler and flag set gives
// the same numbers): the golden file of LayoutIsStable and the fuzzer's seed.
Map MakeGoldenMap() {
  Map map;
  const std::vector<cv::KeyPoint> keypoints = {{100.5f, 50.25f, 31.f, 12.5f, 0.001f, 0, -1},
                                               {200.75f, 120.5f, 37.2f, 270.f, 0.0005f, 1, -1},
                                               {30.125f, 400.f, 44.64f, 90.25f, 0.002f, 2, -1}};
  for (int id : {0, 1}) {
    auto f = std::make_shared<FrameFeatures>();
    f->width = 640, f->height = 480;
    f->min_u = -1.5, f->max_u = 641.25, f->min_v = -0.75, f->max_v = 480.5;
    f->keypoints = keypoints;
    f->pixels = {{100.25, 50.5}, {201.0, 120.125}, {29.5, 401.75}};
    f->depth = {1.25f, -1.0f, 3.5f};
    f->right_u = {60.75f, std::numeric_limits<float>::quiet_NaN(), 17.5f};
    f->descriptors.create(3, 32, CV_8U);
    for (int i = 0; i < 3; ++i) {
      for (int b = 0; b < 32; ++b) f->descriptors.at<unsigned char>(i, b) = static_cast<unsigned char>(id * 97 + i * 31 + b * 7);
    }
    f->BuildGrid();
    Keyframe kf;
    kf.id = id;
    kf.frame_index = id == 0 ? 0 : 15;
    kf.timestamp = id == 0 ? 1305031102.175304 : 1305031102.675204;
    kf.camera_from_world = Eigen::Isometry3d::Identity();
    if (id == 1) {
      kf.camera_from_world.linear() << 0, -1, 0, 1, 0, 0, 0, 0, 1;
      kf.camera_from_world.translation() << 0.25, -1.5, 2.0;
    }
    kf.features = f;
    kf.points.assign(3, -1);
    map.keyframes().emplace(id, std::move(kf));
  }
  for (int id : {0, 1}) {
    MapPoint mp;
    mp.id = id;
    mp.position = id == 0 ? Eigen::Vector3d(0.5, -0.25, 2.75) : Eigen::Vector3d(-1.125, 0.375, 4.5);
    for (int b = 0; b < 32; ++b) mp.descriptor[static_cast<std::size_t>(b)] = static_cast<unsigned char>(id * 53 + b * 11);
    mp.normal = id == 0 ? Eigen::Vector3d(0, 0, -1) : Eigen::Vector3d(0.6, 0, -0.8);
    mp.min_distance = 0.75, mp.max_distance = 2.6875;
    mp.first_keyframe = 0, mp.reference_keyframe = id;
    mp.visible = 4 + id, mp.found = 3;
    map.points().emplace(id, mp);
  }
  map.AddObservation(0, 0, 0);
  map.AddObservation(1, 2, 0);
  map.AddObservation(0, 2, 1);
  map.SetNextIds(2, 2);
  map.UpdateCovisibility(0);
  map.UpdateCovisibility(1);
  return map;
}

// The format is versioned: the same map must keep giving the same bytes. A change here means
// the layout changed: raise kMapFormatVersion and regenerate the fuzzer's seeds with
//   VITRINE_WRITE_MAP_SEEDS=fuzz/corpus/slam_map <build>/src/vitrine/slam/vitrine_slam_test --gtest_filter=MapFile.LayoutIsStable
TEST(MapFile, LayoutIsStable) {
  const Map golden = MakeGoldenMap();
  const std::string bytes = SerializeMap(golden, TestInfo());
  EXPECT_EQ(bytes.substr(0, 8), "VSLAMMAP");
  EXPECT_EQ(bytes.size(), 1316u);
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char c : bytes) h = (h ^ c) * 0x100000001b3ull;
  EXPECT_EQ(h, 2562397304442480943ull);  // FNV-1a 64 of the whole file
  ExpectSameMap(golden, ParseMap(bytes, "golden.vslam").map);
  if (const char* seeds = std::getenv("VITRINE_WRITE_MAP_SEEDS")) {
    WriteFileAtomically(fs::path(seeds) / "golden.vslam", bytes);
    WriteFileAtomically(fs::path(seeds) / "random_6x5.vslam", SerializeMap(MakeMap(6, 5), TestInfo()));
  }
}

TEST(MapFile, WriterDropsBadPointsAndOneSidedLinks) {
  Map map = MakeMap();
  // A bad point, a keyframe slot pointing at a point that does not list it, an observation of
  // a keypoint that points elsewhere, and a reference keyframe that is gone.
  auto it = map.points().begin();
  MapPoint& bad = it->second;
  bad.bad = true;
  const int bad_id = bad.id;
  MapPoint& other = (++it)->second;
  const auto [obs_kf, obs_kp] = *other.observations.begin();
  Keyframe& kf = map.keyframes().at(obs_kf);
  kf.points[static_cast<std::size_t>(obs_kp)] = -1;  // other still lists (obs_kf, obs_kp)
  other.reference_keyframe = 4;                       // no keyframe 4
  int free_slot = -1;
  for (std::size_t i = 0; i < kf.points.size(); ++i) {
    if (kf.points[i] < 0 && static_cast<int>(i) != obs_kp) free_slot = static_cast<int>(i);
  }
  ASSERT_GE(free_slot, 0);
  const int third_id = (++it)->second.id;
  kf.points[static_cast<std::size_t>(free_slot)] = third_id;  // third does not list it
  const LoadedMap loaded = ParseMap(SerializeMap(map, TestInfo()), "m.vslam");
  EXPECT_EQ(loaded.map.points().count(bad_id), 0u);
  const MapPoint& other_loaded = loaded.map.points().at(other.id);
  EXPECT_EQ(other_loaded.observations.count(obs_kf), 0u);
  EXPECT_EQ(other_loaded.reference_keyframe, -1);
  EXPECT_EQ(loaded.map.keyframes().at(obs_kf).points[static_cast<std::size_t>(free_slot)], -1);
  for (const auto& [id, k] : loaded.map.keyframes()) {
    for (int p : k.points) EXPECT_NE(p, bad_id);
  }
}

// ---------------------------------------------------------------- bad files

struct SectionSpan {
  std::size_t body = 0, length = 0;
};

std::uint64_t Load64(const std::string& s, std::size_t at) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(static_cast<unsigned char>(s[at + i])) << (8 * i);
  return v;
}
void Store32(std::string& s, std::size_t at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) s[at + i] = static_cast<char>((v >> (8 * i)) & 0xff);
}
void Store64(std::string& s, std::size_t at, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) s[at + i] = static_cast<char>((v >> (8 * i)) & 0xff);
}

SectionSpan FindSection(const std::string& bytes, std::string_view tag) {
  std::size_t pos = 24;
  while (pos + 12 <= bytes.size() - 8) {
    const std::size_t length = Load64(bytes, pos + 4);
    if (std::string_view(bytes).substr(pos, 4) == tag) return {pos + 12, length};
    pos += 12 + length;
  }
  ADD_FAILURE() << "no section " << tag;
  return {};
}

class BadMapFile : public ::testing::Test {
 protected:
  BadMapFile() : good_(SerializeMap(MakeMap(), TestInfo())) {}
  // Writes `bytes` as a file and returns the InputError of reading it (which must name it).
  std::string ErrorReading(const std::string& bytes) {
    const fs::path path = dir_ / "bad.vslam";
    WriteFileAtomically(path, bytes);
    const std::string e = InputErrorOf([&] { ReadMap(path); });
    EXPECT_NE(e.find(path.string()), std::string::npos) << e;
    return e;
  }
  std::string Resealed(std::string bytes) {
    ResealMapBytes(bytes);
    return bytes;
  }
  TempDir dir_{"vitrine_map_io_bad"};
  std::string good_;
};

TEST_F(BadMapFile, TruncatedAtAnyOffsetIsRefused) {
  for (std::size_t size : {std::size_t{1}, std::size_t{7}, std::size_t{8}, std::size_t{20}, std::size_t{31}, std::size_t{32},
                           std::size_t{100}, good_.size() / 2, good_.size() - 9, good_.size() - 1}) {
    SCOPED_TRACE(size);
    const std::string e = ErrorReading(good_.substr(0, size));
    EXPECT_NE(e.find("truncated at byte " + std::to_string(size)), std::string::npos) << e;
  }
  EXPECT_NE(ErrorReading("").find("empty file"), std::string::npos);
}

TEST_F(BadMapFile, FlippedByteFailsTheChecksum) {
  for (std::size_t at : {std::size_t{30}, std::size_t{200}, good_.size() / 2, good_.size() - 9, good_.size() - 1}) {
    SCOPED_TRACE(at);
    std::string bytes = good_;
    bytes[at] = static_cast<char>(bytes[at] ^ 0x10);
    EXPECT_NE(ErrorReading(bytes).find("checksum mismatch"), std::string::npos);
  }
}

TEST_F(BadMapFile, WrongMagicAndNewerVersion) {
  std::string bytes = good_;
  bytes[3] = 'X';
  EXPECT_NE(ErrorReading(bytes).find("not a Vitrine map"), std::string::npos);
  EXPECT_NE(ErrorReading("ply\nformat ascii 1.0\nend_header\n").find("not a Vitrine map"), std::string::npos);
  bytes = good_;
  Store32(bytes, 8, 7);
  EXPECT_NE(ErrorReading(bytes).find("version 7; this build reads up to 1"), std::string::npos) << ErrorReading(bytes);
  Store32(bytes, 8, 0);
  EXPECT_NE(ErrorReading(bytes).find("version 0"), std::string::npos);
  bytes = good_ + "extra";
  EXPECT_NE(ErrorReading(bytes).find("5 unexpected bytes"), std::string::npos);
}

TEST_F(BadMapFile, CountsBeyondTheBytesLeftAreRefusedBeforeAllocating) {
  const SectionSpan kf = FindSection(good_, "KFRM");
  std::string bytes = good_;
  Store32(bytes, kf.body, 0xffffffffu);  // keyframe count
  std::string e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("4294967295 keyframes need at least"), std::string::npos) << e;
  bytes = good_;
  Store32(bytes, kf.body + 4 + 152, 200000000u);  // the first keyframe's keypoint count
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("200000000 keyframe 0 keypoints need at least"), std::string::npos) << e;
  const SectionSpan mp = FindSection(good_, "MPNT");
  bytes = good_;
  Store32(bytes, mp.body + 4 + 116, 0x7fffffffu);  // the first point's observation count
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("observations need at least"), std::string::npos) << e;
  bytes = good_;
  Store64(bytes, kf.body - 8, 1ull << 40);  // the section length
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("section KFRM at byte"), std::string::npos) << e;
  EXPECT_NE(e.find("announces 1099511627776 bytes"), std::string::npos) << e;
}

TEST_F(BadMapFile, DanglingReferencesAreRefused) {
  const SectionSpan mp = FindSection(good_, "MPNT");
  const std::size_t first_point = mp.body + 4;
  const std::size_t observations = first_point + 116;
  const std::uint32_t count = static_cast<std::uint32_t>(Load64(good_, observations) & 0xffffffffu);
  ASSERT_GE(count, 2u);
  const std::size_t last = observations + 4 + 8 * (count - 1);
  std::string bytes = good_;
  Store32(bytes, last, 1000);  // keyframe 1000 (kept in increasing order)
  std::string e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("observed by keyframe 1000, which is not in the map"), std::string::npos) << e;
  bytes = good_;
  Store32(bytes, last + 4, 5000);  // keypoint index
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("keypoint 5000 of keyframe"), std::string::npos) << e;
  EXPECT_NE(e.find("out of range"), std::string::npos) << e;
  bytes = good_;
  Store32(bytes, first_point, 2);  // the first point's id (1 -> 2): its keyframes point at 1
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("refers to map point"), std::string::npos) << e;
  bytes = good_;
  Store32(bytes, first_point + 4 + 24 + 32 + 24 + 16, 4);  // first keyframe: 4 (no such keyframe)
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("keyframe 4 is not in the map"), std::string::npos) << e;
  // A keyframe slot naming a point that is not in the map.
  const SectionSpan kf = FindSection(good_, "KFRM");
  const std::size_t kf0_points = kf.body + 4 + 156 + 24 * (28 + 16 + 32 + 4 + 4);
  bytes = good_;
  Store32(bytes, kf0_points, 999);
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("keyframe 0 keypoint 0 refers to map point 999"), std::string::npos) << e;
  // The next ids must stay above the ids in use.
  const SectionSpan info = FindSection(good_, "INFO");
  bytes = good_;
  Store32(bytes, info.body + info.length - 8, 5);  // next keyframe id 5, keyframe 5 exists
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("keyframe id 5 is not below the next keyframe id 5"), std::string::npos) << e;
}

TEST_F(BadMapFile, NonFiniteValuesAreRefused) {
  const SectionSpan kf = FindSection(good_, "KFRM");
  std::string bytes = good_;
  Store64(bytes, kf.body + 4 + 16, std::bit_cast<std::uint64_t>(std::numeric_limits<double>::quiet_NaN()));
  std::string e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("keyframe 0 pose is not finite"), std::string::npos) << e;
  bytes = good_;
  Store64(bytes, kf.body + 4 + 16, std::bit_cast<std::uint64_t>(3.0));  // R(0,0) = 3
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("keyframe 0 pose is not a rotation"), std::string::npos) << e;
  const SectionSpan mp = FindSection(good_, "MPNT");
  bytes = good_;
  Store64(bytes, mp.body + 4 + 4 + 8, std::bit_cast<std::uint64_t>(std::numeric_limits<double>::infinity()));
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("map point 1 position is not finite"), std::string::npos) << e;
  bytes = good_;
  const std::size_t first_keypoint = kf.body + 4 + 156;
  Store32(bytes, first_keypoint, std::bit_cast<std::uint32_t>(std::numeric_limits<float>::quiet_NaN()));
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("keypoint is not finite"), std::string::npos) << e;
  bytes = good_;
  Store32(bytes, first_keypoint + 20, 8);  // octave 8 of an 8-level pyramid
  e = ErrorReading(Resealed(bytes));
  EXPECT_NE(e.find("octave 8 is outside the 8 pyramid levels"), std::string::npos) << e;
}

TEST(MapFile, HostileSizesAreRefusedCheaply) {
  // Many keyframes sharing one (empty) feature set: small in the file, a grid each in memory.
  auto features = std::make_shared<FrameFeatures>();
  features->width = 64, features->height = 48, features->max_u = 64, features->max_v = 48;
  Map many;
  for (int id = 0; id < 10001; ++id) {
    Keyframe kf;
    kf.id = id;
    kf.features = features;
    many.keyframes().emplace(id, std::move(kf));
  }
  many.SetNextIds(10001, 0);
  std::string e = InputErrorOf([&] { ParseMap(SerializeMap(many, TestInfo()), "many.vslam"); });
  EXPECT_NE(e.find("10001 keyframes (at most 10000)"), std::string::npos) << e;

  // One point seen by 4500 keyframes: a complete covisibility graph of 20 million pairs.
  auto one = std::make_shared<FrameFeatures>(*features);
  one->keypoints.emplace_back(10.f, 10.f, 7.f);
  one->pixels.emplace_back(10, 10);
  one->descriptors = cv::Mat::zeros(1, 32, CV_8U);
  one->depth.push_back(1);
  one->right_u.push_back(5);
  Map dense;
  MapPoint mp;
  mp.id = 0;
  for (int id = 0; id < 4500; ++id) {
    Keyframe kf;
    kf.id = id;
    kf.features = one;
    kf.points = {0};
    dense.keyframes().emplace(id, std::move(kf));
    mp.observations.emplace(id, 0);
  }
  dense.points().emplace(0, mp);
  dense.SetNextIds(4500, 1);
  e = InputErrorOf([&] { ParseMap(SerializeMap(dense, TestInfo()), "dense.vslam"); });
  EXPECT_NE(e.find("covisibility graph would have over"), std::string::npos) << e;
}

// ---------------------------------------------------------------- writing

TEST(MapFile, FailedWriteLeavesTheExistingFile) {
  TempDir dir("vitrine_map_io_write");
  const fs::path path = dir / "map.vslam";
  WriteFileAtomically(path, "previous content");
  // Inconsistent features (a bug): nothing is written.
  Map broken = MakeMap();
  auto f = std::make_shared<FrameFeatures>(*broken.keyframes().at(2).features);
  f->depth.pop_back();
  broken.keyframes().at(2).features = f;
  EXPECT_THROW(WriteMap(path, broken, TestInfo()), std::invalid_argument);
  EXPECT_EQ(ReadFile(path), "previous content");
  // A folder in place of the file.
  fs::create_directory(dir / "folder.vslam");
  const std::string e = InputErrorOf([&] { WriteMap(dir / "folder.vslam", MakeMap(), TestInfo()); });
  EXPECT_NE(e.find("folder.vslam"), std::string::npos) << e;
  EXPECT_TRUE(fs::is_directory(dir / "folder.vslam"));
  // A read-only folder (not for root, who may write anywhere).
  if (geteuid() != 0) {
    fs::permissions(dir.path(), fs::perms::owner_read | fs::perms::owner_exec);
    const std::string e2 = InputErrorOf([&] { WriteMap(path, MakeMap(), TestInfo()); });
    fs::permissions(dir.path(), fs::perms::owner_all);
    EXPECT_NE(e2.find("map.vslam"), std::string::npos) << e2;
    EXPECT_EQ(ReadFile(path), "previous content");
  }
  // A command that fails after writing the map (its output transaction rolls back).
  {
    OutputTransaction transaction;
    WriteMap(path, MakeMap(), TestInfo());
    EXPECT_EQ(ReadFile(path), "previous content");  // staged until the commit
  }
  EXPECT_EQ(ReadFile(path), "previous content");
  int entries = 0;
  for ([[maybe_unused]] const auto& entry : fs::directory_iterator(dir.path())) ++entries;
  EXPECT_EQ(entries, 2);  // map.vslam and folder.vslam, no temporaries
  // And a good write replaces it.
  WriteMap(path, MakeMap(), TestInfo());
  EXPECT_EQ(ParseMap(ReadFile(path), "map").map.keyframes().size(), 4u);
}

// ---------------------------------------------------------------- a real map

TEST(MapFile, MapOfASlamRunRoundTrips) {
  TempDir dir("vitrine_map_io_slam");
  synth::SequenceOptions so;
  so.frames = 12;
  so.width = 320;
  so.height = 240;
  so.focal = 260;
  so.render.shadows = false;
  so.fps = 5;  // wide steps: the view changes enough for new keyframes
  synth::SceneOptions scene;
  scene.seed = 3;
  synth::WriteSequence(dir / "seq", synth::MakeScene(scene), so);
  SequenceOptions seq;
  seq.kind = DatasetKind::kSynth;
  seq.mode = SensorMode::kRgbd;
  seq.path = dir / "seq";
  auto sequence = OpenSequence(seq);
  SlamOptions options;
  options.deterministic = true;
  options.dense_enabled = false;
  options.tracker.features.features = 500;
  options.tracker.max_frames_between_keyframes = 3;  // several keyframes in 12 frames
  SlamSystem system(sequence->info(), options);
  while (auto frame = sequence->Next()) system.AddFrame(*frame);
  system.Finish();
  const Map& map = system.map();
  ASSERT_GE(map.keyframes().size(), 3u);
  ASSERT_GE(map.points().size(), 100u);
  const MapFileInfo info = MakeMapFileInfo(sequence->info(), options.tracker.features, options.tracker.rgbd_virtual_baseline);
  EXPECT_EQ(info.camera.width, 320);
  EXPECT_EQ(info.baseline, options.tracker.rgbd_virtual_baseline);
  WriteMap(dir / "map.vslam", map, info);
  const LoadedMap loaded = ReadMap(dir / "map.vslam");
  ExpectSameInfo(info, loaded.info);
  // The mapper's map holds links both ways and no bad points: it comes back whole.
  ExpectSameMap(map, loaded.map);
}

}  // namespace
}  // namespace vitrine::slam

#include "vitrine/twin/twin_pipeline.h"

#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/videoio.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/detect/models.h"
#include "vitrine/mapping/mapping_model.h"
#include "vitrine/pose/plane_camera_io.h"
#include "vitrine/testing/test_utils.h"
#include "vitrine/twin/frame_source.h"
#include "vitrine/twin/twin_sink.h"

// In the sanitizer build: no leak check for this binary. The frame-source tests probe videos and cameras
// through OpenCV's videoio, whose dynamically loaded backends leak from libraries they unload again (so
// LeakSanitizer cannot name them to suppress); ASan and UBSan still stop the tests.
#if defined(__has_feature)
#if __has_feature(address_sanitizer)
extern "C" const char* __asan_default_options() { return "detect_leaks=0"; }
#endif
#elif defined(__SANITIZE_ADDRESS__)
extern "C" const char* __asan_default_options() { return "detect_leaks=0"; }
#endif

namespace vitrine::twin {
namespace {

SyntheticOfficeOptions SmallOffice(double duration, double interval) {
  SyntheticOfficeOptions o;
  o.camera.width = 320;
  o.camera.height = 240;
  o.camera.supersample = 1;
  o.camera.noise_sigma = 1;
  o.duration_s = duration;
  o.frame_interval_s = interval;
  return o;
}

Eigen::Vector2d ProjectWorld(const pose::PlaneCamera& g, const Eigen::Vector3d& p) {
  return g.camera.Project(g.plane_from_camera.inverse() * p);
}

TEST(OfficeWorld, DeterministicAndInsideTheRoom) {
  OfficeWorld a, b;
  const Eigen::Vector2d room = a.RoomSize();
  for (double t = 0; t <= 3600; t += 5) {
    a.StepTo(t);
    b.StepTo(t);
    const auto ia = a.Items(), ib = b.Items();
    ASSERT_EQ(ia.size(), ib.size());
    for (std::size_t i = 0; i < ia.size(); ++i) {
      EXPECT_EQ(ia[i].id, ib[i].id);
      EXPECT_EQ(ia[i].position, ib[i].position);
      EXPECT_GE(ia[i].position.x(), 0);
      EXPECT_LE(ia[i].position.x(), room.x());
      EXPECT_GE(ia[i].position.y(), -0.5);
      EXPECT_LE(ia[i].position.y(), room.y());
    }
  }
  EXPECT_THROW(a.StepTo(10), std::invalid_argument);
  EXPECT_THROW(OfficeWorld(OfficeWorldOptions{0}), OptionsError);
}

TEST(OfficeRenderer, TruthBoxesContainTheProjectedObjects) {
  OfficeWorld world;
  OfficeCameraOptions co;
  co.width = 320, co.height = 240, co.supersample = 1;
  OfficeRenderer r(world.RoomSize(), co);
  const auto items = world.Items();
  const OfficeFrame f = r.Render(items);
  ASSERT_EQ(f.image.size(), cv::Size(320, 240));
  int desks = 0;
  for (const auto& b : f.boxes) {
    const auto it = std::find_if(items.begin(), items.end(), [&](const WorldItem& w) { return w.id == b.item_id; });
    ASSERT_NE(it, items.end());
    EXPECT_EQ(it->object_class, b.object_class);
    EXPECT_GE(b.pixels, co.min_visible_pixels);
    if (b.object_class == "dining table") {
      desks++;
      // The desk top's centre projects inside its box.
      const Eigen::Vector2d px = ProjectWorld(r.floor_camera(), {it->position.x(), it->position.y(), 0.76});
      EXPECT_TRUE(cv::Rect2f(b.box.x - 1, b.box.y - 1, b.box.width + 2, b.box.height + 2).contains(cv::Point2f(px.x(), px.y()))) << px.transpose();
    }
  }
  EXPECT_EQ(desks, 4);
}

TEST(FloorMapper, CameraGeometryInvertsProjectionAtEverySupportHeight) {
  OfficeWorld world;
  OfficeRenderer r(world.RoomSize());
  const FloorMapper m(r.floor_camera());
  for (double h : {0.0, 0.75}) {
    for (const Eigen::Vector2d& xy : {Eigen::Vector2d(1.0, 1.0), Eigen::Vector2d(3.3, 4.2), Eigen::Vector2d(2.0, 5.5)}) {
      const Eigen::Vector2d px = ProjectWorld(r.floor_camera(), {xy.x(), xy.y(), h});
      Placement p;
      p.support_height = h;
      const Eigen::Vector2d got = m.Map(cv::Rect2f(px.x(), px.y(), 0, 0), p);  // zero-size box: bottom centre = px
      EXPECT_LT((got - xy).norm(), 1e-6) << got.transpose();
      // The footprint radius pushes the point away from the camera's foot, by exactly that much.
      p.footprint_radius = 0.3;
      const Eigen::Vector2d pushed = m.Map(cv::Rect2f(px.x(), px.y(), 0, 0), p);
      const Eigen::Vector2d foot = r.floor_camera().plane_from_camera.translation().head<2>();
      EXPECT_NEAR((pushed - got).norm(), 0.3, 1e-9);
      EXPECT_GT((pushed - foot).norm(), (got - foot).norm());
    }
  }
  // Above the horizon: no floor point.
  Placement p;
  EXPECT_FALSE(m.Map(cv::Rect2f(160, -5000, 0, 0), p).allFinite());
}

TEST(FloorMapper, FittedHomographyAgreesWithTheGeometry) {
  OfficeWorld world;
  OfficeRenderer r(world.RoomSize());
  mapping::Correspondences data;
  for (double x = 0.5; x < 5.5; x += 0.5) {
    for (double y = 0.5; y < 6.0; y += 0.5) {
      const Eigen::Vector2d px = ProjectWorld(r.floor_camera(), {x, y, 0});
      data.push_back({px, {x, y}});
    }
  }
  std::shared_ptr<mapping::MappingModel> model = mapping::CreateMappingModel("homography");
  model->Fit(data);
  const FloorMapper by_model(model), by_geometry(r.floor_camera());
  Placement p;
  const cv::Rect2f box(300, 250, 40, 60);
  EXPECT_LT((by_model.Map(box, p) - by_geometry.Map(box, p)).norm(), 1e-3);
  EXPECT_FALSE(by_model.has_geometry());
}

TEST(TwinPipeline, SyntheticOfficeWithExactBoxesBuildsTheTwin) {
  SyntheticOfficeOptions so = SmallOffice(60, 10);
  so.camera.width = 640, so.camera.height = 480;  // keyboards need ~50 px for their outline
  auto source = OpenSyntheticOffice(so);
  ASSERT_TRUE(source->has_truth());
  TwinState state;
  JsonLinesSink sink;
  state.SetSink(&sink);
  TwinPipeline pipeline(nullptr, FloorMapper(*source->floor_camera()), state);
  std::vector<WorldItem> world;
  int frames = 0;
  while (auto f = source->Next()) {
    const FrameReport r = pipeline.Process(*f);
    EXPECT_FALSE(r.observations.empty());
    for (const auto& fo : r.observations) {
      // Yaw is only estimated for classes with yaw whose update is due (partially movable: t = 0 here).
      if (fo.observation.object_class == "keyboard" && f->time_s > 0) {
        EXPECT_FALSE(fo.yaw_ok);
      }
    }
    world = f->world;
    frames++;
  }
  EXPECT_EQ(frames, 7);
  EXPECT_GT(sink.count(), 10);
  const auto acc = EvaluateAgainstWorld(state, world);
  std::map<std::string, ClassAccuracy> by;
  for (const auto& a : acc) by[a.object_class] = a;
  EXPECT_EQ(by["dining table"].twin, 4);
  EXPECT_EQ(by["dining table"].matched, 4);
  EXPECT_LT(by["dining table"].mean_error_m, 0.4);
  EXPECT_EQ(by["chair"].matched, 4);
  EXPECT_LT(by["chair"].mean_error_m, 0.4);
  EXPECT_GE(by["keyboard"].matched, 1);
  EXPECT_LT(by["keyboard"].mean_error_m, 0.1);
  EXPECT_LT(by["keyboard"].mean_yaw_error_deg, 3.0);
  EXPECT_GE(by["laptop"].matched, 2);
  EXPECT_LT(by["laptop"].mean_yaw_error_deg, 5.0);
  const cv::Mat plan = RenderFloorPlan(state, {0, 0}, world.empty() ? Eigen::Vector2d(6, 6) : OfficeWorld().RoomSize(), 40, &world);
  EXPECT_FALSE(plan.empty());
}

TEST(TwinPipeline, RealDetectorOnRealImagesFeedsTheTwin) {
  // Shared COCO indoor photos as an image sequence, a plausible ceiling camera for the floor.
  const auto dir = vitrine::testing::SharedData("detection/coco_val2017_indoor/images");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  files.resize(std::min<std::size_t>(files.size(), 6));
  auto source = OpenImageSource(files, {1.0, 1, 0});
  detect::Detector detector(detect::DefaultModelOptions());
  pose::PlaneCamera g;
  g.camera = {500, 500, 320, 240, 640, 480};
  g.plane_from_camera = Eigen::Isometry3d(Eigen::AngleAxisd(-M_PI / 2 - 0.5, Eigen::Vector3d::UnitX()));  // looking along +Y, 30 deg down
  g.plane_from_camera.translation() = Eigen::Vector3d(0, 0, 2.5);
  TwinState state;
  TwinPipeline pipeline(&detector, FloorMapper(g), state);
  int observations = 0;
  while (auto f = source->Next()) observations += static_cast<int>(pipeline.Process(*f).observations.size());
  EXPECT_GT(observations, 3);
  EXPECT_FALSE(state.objects().empty());
}

TEST(FrameSource, VideoFileRoundTripWithTimesAndStride) {
  vitrine::testing::TempDir tmp;
  const fs::path video = tmp / "office.avi";
  cv::VideoWriter writer(video.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10.0, {160, 120});
  if (!writer.isOpened()) GTEST_SKIP() << "OpenCV has no MJPG/AVI writer here";
  for (int i = 0; i < 12; ++i) writer.write(cv::Mat(120, 160, CV_8UC3, cv::Scalar(i * 20, 100, 200 - i * 10)));
  writer.release();
  auto all = OpenVideoSource(video);
  std::vector<double> times;
  while (auto f = all->Next()) {
    EXPECT_EQ(f->image.size(), cv::Size(160, 120));
    times.push_back(f->time_s);
  }
  ASSERT_EQ(times.size(), 12u);
  for (std::size_t i = 0; i < times.size(); ++i) EXPECT_NEAR(times[i], i / 10.0, 1e-3);
  auto strided = OpenVideoSource(video, {0, 3, 0});
  int n = 0;
  while (auto f = strided->Next()) EXPECT_EQ(f->index, 3 * n++);
  EXPECT_EQ(n, 4);
  EXPECT_NE(all->Describe().find("10 fps"), std::string::npos);
}

TEST(FrameSource, BadSourcesGiveClearErrors) {
  vitrine::testing::TempDir tmp;
  EXPECT_THROW(OpenFrameSource((tmp / "missing.mp4").string(), {}, {}), InputError);
  {
    std::ofstream(tmp / "garbage.mp4") << "this is not a video";
  }
  EXPECT_THROW(OpenFrameSource((tmp / "garbage.mp4").string(), {}, {}), InputError);
  EXPECT_THROW(OpenFrameSource("camera:abc", {}, {}), InputError);
  fs::create_directories(tmp / "empty");
  EXPECT_THROW(OpenFrameSource((tmp / "empty").string(), {}, {}), InputError);
  {
    std::ofstream(tmp / "broken.png") << "not a png";
  }
  auto images = OpenFrameSource((tmp / "broken.png").string(), {}, {});
  EXPECT_THROW(images->Next(), InputError);
  EXPECT_THROW(OpenVideoSource(tmp / "x.avi", {-1, 1, 0}), OptionsError);
}

TEST(TwinPipeline, NoDetectorNeedsTruthBoxesAndEmptyFramesAreErrors) {
  TwinState state;
  pose::PlaneCamera g;
  g.camera = {500, 500, 320, 240, 640, 480};
  TwinPipeline pipeline(nullptr, FloorMapper(g), state);
  Frame f;
  f.name = "frame 0";
  EXPECT_THROW(pipeline.Process(f), InputError);  // empty image
  f.image = cv::Mat(480, 640, CV_8UC3, cv::Scalar::all(90));
  EXPECT_THROW(pipeline.Process(f), InputError);  // no truth, no detector
  TwinPipelineOptions bad;
  bad.min_score = 2;
  EXPECT_THROW(TwinPipeline(nullptr, FloorMapper(g), state, bad), OptionsError);
}

TEST(PlaneCameraIo, RoundTripAndMalformedFiles) {
  vitrine::testing::TempDir tmp;
  OfficeRenderer r(OfficeWorld().RoomSize());
  pose::WritePlaneCamera(tmp / "cam.json", r.floor_camera());
  const pose::PlaneCamera back = pose::ReadPlaneCamera(tmp / "cam.json");
  EXPECT_DOUBLE_EQ(back.camera.fx, r.floor_camera().camera.fx);
  EXPECT_LT((back.plane_from_camera.matrix() - r.floor_camera().plane_from_camera.matrix()).norm(), 1e-12);
  WriteFileAtomically(tmp / "bad.json", "{\"fx\": 500}");
  EXPECT_THROW(pose::ReadPlaneCamera(tmp / "bad.json"), InputError);
  WriteFileAtomically(tmp / "skew.json",
                      "{\"fx\":1,\"fy\":1,\"cx\":0,\"cy\":0,\"plane_from_camera\":[2,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}");
  EXPECT_THROW(pose::ReadPlaneCamera(tmp / "skew.json"), InputError);
  EXPECT_THROW(pose::ReadPlaneCamera(tmp / "none.json"), InputError);
}

}  // namespace
}  // namespace vitrine::twin

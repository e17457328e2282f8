// Bad inputs and options for the commands outside the cloud pipeline: calibrate, rectify, split,
// stereo, eval stereo|detect, detect, dataset, mapping, yaw, twin. Each case expects a clean
// refusal (exit 2 bad input / 3 bad option) naming the file or the flag, and outputs left as they were.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "cli_test_util.h"
#include "vitrine/core/file_util.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::clitest {
namespace {

using vitrine::testing::TempDir;

std::string Encoded(const std::string& ext, const cv::Mat& image) {
  std::vector<uchar> buf;
  EXPECT_TRUE(cv::imencode(ext, image, buf));
  return std::string(buf.begin(), buf.end());
}

cv::Mat Noise(int w, int h, int seed = 7) {
  cv::Mat m(h, w, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 255);
  return m;
}

// A textured, rectified 80x64 pair.
void WritePair(const fs::path& left, const fs::path& right) {
  const cv::Mat big = Noise(96, 64);
  WriteBytes(left, Encoded(".png", big(cv::Rect(8, 0, 80, 64))));
  WriteBytes(right, Encoded(".png", big(cv::Rect(4, 0, 80, 64))));
}

// A valid calibration YAML for 80x64 views, with the image size given.
std::string CalibrationYaml(int width, int height) {
  const std::string K = "!!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [60., 0., 40., 0., 60., 32., 0., 0., 1.]\n";
  const std::string D = "!!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [0., 0., 0., 0., 0.]\n";
  const std::string R = "!!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [1., 0., 0., 0., 1., 0., 0., 0., 1.]\n";
  const std::string T = "!!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [-0.1, 0., 0.]\n";
  return "%YAML:1.0\n---\nimage_width: " + std::to_string(width) + "\nimage_height: " + std::to_string(height) +
         "\nK1: " + K + "D1: " + D + "K2: " + K + "D2: " + D + "R: " + R + "T: " + T;
}

TEST(CliMiscCalibration, HugeImageSizeInTheYamlIsRefusedNotAllocated) {
  TempDir dir;
  WritePair(dir / "l.png", dir / "r.png");
  WriteBytes(dir / "big.yaml", CalibrationYaml(100000, 100000));
  WriteBytes(dir / "d.pfm", "previous");
  const DirSnapshot before(dir.path());
  ExpectRefusal(RunVitrine({"stereo", (dir / "l.png").string(), (dir / "r.png").string(), "-o", (dir / "d.pfm").string(),
                            "--calib", (dir / "big.yaml").string()}),
                2, {"big.yaml", "beyond the limit"});
  ExpectRefusal(RunVitrine({"rectify", "--left", (dir / "l.png").string(), "--right", (dir / "r.png").string(), "--calib",
                            (dir / "big.yaml").string(), "-o", (dir / "rect").string()}),
                2, {"big.yaml", "beyond the limit"});
  EXPECT_EQ(before.DiffTo(DirSnapshot(dir.path())), "");
}

TEST(CliMiscCalibration, YamlWhoseTopLevelIsAListNamesTheFile) {
  TempDir dir;
  WritePair(dir / "l.png", dir / "r.png");
  WriteBytes(dir / "list.yaml", "%YAML:1.0\n---\n- 1\n- 2\n");
  ExpectRefusal(RunVitrine({"stereo", (dir / "l.png").string(), (dir / "r.png").string(), "-o", (dir / "d.pfm").string(),
                            "--calib", (dir / "list.yaml").string()}),
                2, {"list.yaml"});
  ExpectRefusal(RunVitrine({"rectify", "--left", (dir / "l.png").string(), "--right", (dir / "r.png").string(), "--calib",
                            (dir / "list.yaml").string(), "-o", (dir / "rect").string()}),
                2, {"list.yaml"});
  EXPECT_FALSE(fs::exists(dir / "d.pfm"));
  EXPECT_FALSE(fs::exists(dir / "rect"));
}

TEST(CliMiscCalibration, NonFiniteAndOutOfRangeOptionsNameTheFlag) {
  TempDir dir;
  WritePair(dir / "l.png", dir / "r.png");
  WriteBytes(dir / "calib.yaml", "previous");
  const DirSnapshot before(dir.path());
  const std::vector<std::string> base = {"calibrate", "--left", (dir / "l.png").string(), "--right",
                                         (dir / "r.png").string(), "-o", (dir / "calib.yaml").string()};
  auto with = [&](std::vector<std::string> extra) {
    std::vector<std::string> args = base;
    args.insert(args.end(), extra.begin(), extra.end());
    return RunVitrine(args);
  };
  ExpectRefusal(with({"--square", "inf"}), 3, {"--square"});
  ExpectRefusal(with({"--square", "nan"}), 3, {"--square"});
  ExpectRefusal(with({"--board", "100000x99999"}), 3, {"--board"});
  ExpectRefusal(with({"--threads", "-1"}), 3, {"--threads"});
  ExpectRefusal(with({"--min-views", "1"}), 3, {"--min-views"});
  ExpectRefusal(with({"--alpha", "2"}), 3, {"--alpha"});
  ExpectRefusal(with({"--subpix-window", "0"}), 3, {"--subpix-window"});
  ExpectRefusal(with({"--max-view-rms", "nan"}), 3, {"--max-view-rms"});
  ExpectRefusal(RunVitrine({"split", (dir / "l.png").string(), "--split-at", "-5", "-o", (dir / "split").string()}), 3,
                {"--split-at"});
  EXPECT_EQ(before.DiffTo(DirSnapshot(dir.path())), "");
}

TEST(CliMiscStereo, TinyImageMessageNamesTheFile) {
  TempDir dir;
  WriteBytes(dir / "tiny_l.png", Encoded(".png", Noise(1, 1)));
  WriteBytes(dir / "tiny_r.png", Encoded(".png", Noise(1, 1)));
  ExpectRefusal(RunVitrine({"stereo", (dir / "tiny_l.png").string(), (dir / "tiny_r.png").string(), "-o",
                            (dir / "d.pfm").string()}),
                2, {"tiny_l.png", "too small"});
  EXPECT_FALSE(fs::exists(dir / "d.pfm"));
}

TEST(CliMiscStereo, BadParamsFileIsABadInputNamingIt) {
  TempDir dir;
  WritePair(dir / "l.png", dir / "r.png");
  const std::string l = (dir / "l.png").string(), r = (dir / "r.png").string(), o = (dir / "d.pfm").string();
  WriteBytes(dir / "preset.yaml", "preset: bogus\n");
  ExpectRefusal(RunVitrine({"stereo", l, r, "-o", o, "--params", (dir / "preset.yaml").string()}), 2, {"preset.yaml"});
  WriteBytes(dir / "list.yaml", "- 1\n- 2\n");
  ExpectRefusal(RunVitrine({"stereo", l, r, "-o", o, "--params", (dir / "list.yaml").string()}), 2, {"list.yaml"});
  WriteBytes(dir / "nan.yaml", "descriptor_scale: .nan\n");
  ExpectRefusal(RunVitrine({"stereo", l, r, "-o", o, "--params", (dir / "nan.yaml").string()}), 2, {"nan.yaml"});
  ExpectRefusal(RunVitrine({"stereo", l, r, "-o", o, "--set", "descriptor_scale=inf"}), 3, {"descriptor_scale"});
  EXPECT_FALSE(fs::exists(dir / "d.pfm"));
}

// A COCO instances file with one image and one category.
std::string Gt(const std::string& images = R"([{"id":1,"file_name":"a.jpg","width":64,"height":48}])",
               const std::string& rest = R"("annotations":[],"categories":[{"id":1,"name":"person"}])") {
  return R"({"images":)" + images + "," + rest + "}";
}

TEST(CliMiscEvalDetect, MalformedCocoFilesNameTheFileAndField) {
  TempDir dir;
  const std::string det = R"([{"image_id":1,"category_id":1,"bbox":[1,2,3,4],"score":0.5}])";
  WriteBytes(dir / "gt.json", Gt());
  WriteBytes(dir / "det.json", det);
  WriteBytes(dir / "report.json", "previous");
  const DirSnapshot before(dir.path());
  auto eval = [&](const std::string& gt, const std::string& pred) {
    return RunVitrine({"eval", "detect", "--gt", (dir / gt).string(), "--pred", (dir / pred).string(), "-o",
                       (dir / "report.json").string()});
  };
  WriteBytes(dir / "huge_number.json", R"([{"image_id":1,"category_id":1,"bbox":[1e309,2,3,4],"score":0.5}])");
  ExpectRefusal(eval("gt.json", "huge_number.json"), 2, {"huge_number.json"});
  WriteBytes(dir / "no_annotations.json", Gt(R"([{"id":1}])", R"("categories":[])"));
  ExpectRefusal(eval("no_annotations.json", "det.json"), 2, {"no_annotations.json", "annotations"});
  WriteBytes(dir / "no_categories.json", Gt(R"([{"id":1}])", R"("annotations":[])"));
  ExpectRefusal(eval("no_categories.json", "det.json"), 2, {"no_categories.json", "categories"});
  WriteBytes(dir / "negative_width.json", Gt(R"([{"id":1,"width":-5,"height":48}])"));
  ExpectRefusal(eval("negative_width.json", "det.json"), 2, {"negative_width.json", "images[0].width"});
  WriteBytes(dir / "other_image.json", R"([{"image_id":7,"category_id":1,"bbox":[1,2,3,4],"score":0.5}])");
  ExpectRefusal(eval("gt.json", "other_image.json"), 2, {"other_image.json", "[0]", "image_id 7", "gt.json"});
  fs::remove(dir / "huge_number.json");
  fs::remove(dir / "no_annotations.json");
  fs::remove(dir / "no_categories.json");
  fs::remove(dir / "negative_width.json");
  fs::remove(dir / "other_image.json");
  EXPECT_EQ(before.DiffTo(DirSnapshot(dir.path())), "");
  ExpectSuccess(eval("gt.json", "det.json"));
}

TEST(CliMiscEvalDetect, OptionErrorsUseFlagNames) {
  TempDir dir;
  WriteBytes(dir / "gt.json", Gt());
  WriteBytes(dir / "det.json", "[]");
  ExpectRefusal(RunVitrine({"eval", "detect", "--gt", (dir / "gt.json").string(), "--pred", (dir / "det.json").string(),
                            "--score", "nan"}),
                3, {"--score"});
  ExpectRefusal(RunVitrine({"eval", "detect", "--gt", (dir / "gt.json").string(), "--pred", (dir / "det.json").string(),
                            "--iou", "0"}),
                3, {"--iou"});
}

TEST(CliMiscDetect, HugeInputSizeAndBatchAreRefusedUpFront) {
  TempDir dir;
  WriteBytes(dir / "a.png", Encoded(".png", Noise(64, 48)));
  const std::string a = (dir / "a.png").string(), o = (dir / "det.json").string();
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--input-size", "100000"}), 3, {"--input-size"});
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--input-size", "-32"}), 3, {"--input-size"});
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--input-size", "4096", "--batch", "64", "--tiles", "6"}), 3,
                {"--batch"});
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--conf", "2"}), 3, {"--conf"});
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--nms", "0"}), 3, {"--nms"});
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--max-dets", "-1"}), 3, {"--max-dets"});
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--tiles", "99"}), 3, {"--tiles"});
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--threads", "-1"}), 3, {"--threads"});
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--video-stride", "0"}), 3, {"--video-stride"});
  EXPECT_FALSE(fs::exists(dir / "det.json"));
}

TEST(CliMiscDetect, BadModelDescriptionsNameTheFile) {
  TempDir dir;
  WriteBytes(dir / "a.png", Encoded(".png", Noise(64, 48)));
  const std::string a = (dir / "a.png").string(), o = (dir / "det.json").string();
  WriteBytes(dir / "bad.json", "{\"name\": ");
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--model", (dir / "bad.json").string()}), 2, {"bad.json", "JSON"});
  WriteBytes(dir / "nofile.json", R"({"name": "m", "onnx": "gone.onnx", "decoder": "yolox"})");
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--model", (dir / "nofile.json").string()}), 2, {"nofile.json", "gone.onnx"});
  WriteBytes(dir / "m.onnx", "not a protobuf");
  WriteBytes(dir / "m.json", R"({"name": "m", "onnx": "m.onnx", "decoder": "yolox", "input": {"width": 416}})");
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--model", (dir / "m.json").string()}), 2, {"m.onnx"});
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--model", (dir / "m.json").string(), "--weights", "w"}), 3, {"--weights"});
  EXPECT_FALSE(fs::exists(dir / "det.json"));
}

TEST(CliMiscEvalDetect, SweepFitAndSavedThresholds) {
  TempDir dir;
  WriteBytes(dir / "gt.json",
             Gt(R"([{"id":1,"file_name":"a.jpg","width":64,"height":48},{"id":2,"file_name":"b.jpg","width":64,"height":48}])",
                R"("annotations":[{"id":1,"image_id":1,"category_id":1,"bbox":[0,0,20,20],"area":400,"iscrowd":0},)"
                R"({"id":2,"image_id":2,"category_id":1,"bbox":[0,0,20,20],"area":400,"iscrowd":0}],)"
                R"("categories":[{"id":1,"name":"person"}])"));
  WriteBytes(dir / "det.json", R"([{"image_id":1,"category_id":1,"bbox":[0,0,20,20],"score":0.8},)"
                               R"({"image_id":2,"category_id":1,"bbox":[0,0,20,20],"score":0.7},)"
                               R"({"image_id":2,"category_id":1,"bbox":[40,20,20,20],"score":0.3}])");
  const std::vector<std::string> base{"eval", "detect", "--gt", (dir / "gt.json").string(), "--pred", (dir / "det.json").string()};
  auto with = [&](std::vector<std::string> extra) {
    std::vector<std::string> args = base;
    args.insert(args.end(), extra.begin(), extra.end());
    return RunVitrine(args);
  };
  ExpectRefusal(with({"--fit-thresholds", "--save-thresholds", (dir / "c.yaml").string()}), 3, {"--model-name"});
  ExpectRefusal(with({"--save-thresholds", (dir / "c.yaml").string(), "--model-name", "m"}), 3, {"--fit-thresholds"});
  ExpectRefusal(with({"--fit-thresholds", "--folds", "9"}), 3, {"--folds"});
  ExpectRefusal(with({"--sweep", "--min-support", "-1"}), 3, {"--min-support"});
  EXPECT_FALSE(fs::exists(dir / "c.yaml"));
  const RunResult r = with({"--sweep", "--fit-thresholds", "--folds", "2", "--save-thresholds", (dir / "c.yaml").string(),
                            "--model-name", "m"});
  ExpectSuccess(r);
  EXPECT_NE(r.out.find("| 0.35 | 1.000 | 1.000 | 1.000 | 2 | 0 | 0 |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("2-fold cross-validation"), std::string::npos) << r.out;
  const std::string saved = vitrine::ReadFile(dir / "c.yaml");
  EXPECT_NE(saved.find("score_thresholds"), std::string::npos) << saved;
  EXPECT_NE(saved.find("\"m\""), std::string::npos) << saved;
}

TEST(CliMiscDataset, FuseNeedsTwoResultFiles) {
  TempDir dir;
  WriteBytes(dir / "a.json", R"([{"image_id":1,"category_id":1,"bbox":[0,0,20,20],"score":0.8}])");
  WriteBytes(dir / "b.json", R"([{"image_id":1,"category_id":1,"bbox":[1,0,20,20],"score":0.6}])");
  const std::string a = (dir / "a.json").string(), b = (dir / "b.json").string(), o = (dir / "f.json").string();
  ExpectRefusal(RunVitrine({"dataset", "fuse", a, "-o", o}), 3, {"two or more"});
  ExpectRefusal(RunVitrine({"dataset", "fuse", a, b, "-o", o, "--weights", "1"}), 3, {"weights"});
  ExpectRefusal(RunVitrine({"dataset", "fuse", a, b, "-o", o, "--fusion-iou", "0"}), 3, {"--fusion-iou"});
  WriteBytes(dir / "bad.json", "[{]");
  ExpectRefusal(RunVitrine({"dataset", "fuse", a, (dir / "bad.json").string(), "-o", o}), 2, {"bad.json"});
  EXPECT_FALSE(fs::exists(dir / "f.json"));
  ExpectSuccess(RunVitrine({"dataset", "fuse", a, b, "-o", o}));
  EXPECT_NE(vitrine::ReadFile(dir / "f.json").find("0.7"), std::string::npos);
}

TEST(CliMiscDetect, TruncatedImageIsABadInputAndAnnotatedFolderIsRolledBack) {
  TempDir dir;
  WriteBytes(dir / "a.jpg", Encoded(".jpg", Noise(64, 48, 1)));
  WriteBytes(dir / "b.jpg", Encoded(".jpg", Noise(64, 48, 2)));
  const std::string whole = Encoded(".jpg", Noise(64, 48, 3));
  WriteBytes(dir / "cut.jpg", whole.substr(0, whole.size() * 2 / 3));
  const std::string png = Encoded(".png", Noise(64, 48, 4));
  WriteBytes(dir / "broken.png", png.substr(0, png.size() / 2));
  WriteBytes(dir / "det.json", "previous");
  const DirSnapshot before(dir.path());
  ExpectRefusal(RunVitrine({"detect", (dir / "cut.jpg").string(), "-o", (dir / "det.json").string()}), 2,
                {"cut.jpg", "truncated"});
  // The first two images are annotated before the third fails: nothing may stay, not even the folder.
  ExpectRefusal(RunVitrine({"detect", (dir / "a.jpg").string(), (dir / "b.jpg").string(), (dir / "broken.png").string(),
                            "-o", (dir / "det.json").string(), "--annotated", (dir / "ann").string()}),
                2, {"broken.png"});
  EXPECT_FALSE(fs::exists(dir / "ann"));
  EXPECT_EQ(before.DiffTo(DirSnapshot(dir.path())), "");
}

TEST(CliMiscDetect, FilesThatAreNotModelsOrVideosAreBadInputs) {
  TempDir dir;
  WriteBytes(dir / "a.png", Encoded(".png", Noise(64, 48)));
  const std::string a = (dir / "a.png").string(), o = (dir / "det.json").string();
  WriteBytes(dir / "model.onnx", "not a model");
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--onnx", (dir / "model.onnx").string()}), 2, {"model.onnx"});
  WriteBytes(dir / "empty.onnx", "");
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--onnx", (dir / "empty.onnx").string()}), 2, {"empty.onnx"});
  WriteBytes(dir / "net.cfg", "[net]\nwidth=416\nheight=416\n[convolutional]\nfilters=16\nsize=3\n");
  WriteBytes(dir / "net.weights", std::string(7, '\0'));
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--model", (dir / "net.cfg").string(), "--weights",
                            (dir / "net.weights").string()}),
                2, {"net"});
  WriteBytes(dir / "huge.cfg", "[net]\nwidth=100000\nheight=100000\n[convolutional]\nfilters=16\nsize=3\n");
  ExpectRefusal(RunVitrine({"detect", a, "-o", o, "--model", (dir / "huge.cfg").string(), "--weights",
                            (dir / "net.weights").string()}),
                2, {"huge.cfg"});
  WriteBytes(dir / "clip.mp4", "not a video at all");
  ExpectRefusal(RunVitrine({"detect", (dir / "clip.mp4").string(), "-o", o}), 2, {"clip.mp4"});
  EXPECT_FALSE(fs::exists(dir / "det.json"));
}

TEST(CliMiscDetect, ClassConfigWhoseTopLevelIsAListNamesTheFile) {
  TempDir dir;
  WriteBytes(dir / "a.png", Encoded(".png", Noise(64, 48)));
  WriteBytes(dir / "classes.yaml", "- 1\n- 2\n");
  ExpectRefusal(RunVitrine({"detect", (dir / "a.png").string(), "-o", (dir / "det.json").string(), "--class-config",
                            (dir / "classes.yaml").string()}),
                2, {"classes.yaml"});
}

TEST(CliMiscSynth, SizesThatWouldExhaustMemoryOrTimeAreRefused) {
  TempDir dir;
  const std::string out = (dir / "s").string();
  ExpectRefusal(RunVitrine({"synth", "stereo", "-o", out, "--width", "16384", "--height", "16384"}), 3, {"--width"});
  ExpectRefusal(RunVitrine({"synth", "stereo", "-o", out, "--width", "4096", "--height", "4096", "--supersample", "8"}),
                3, {"--supersample"});
  ExpectRefusal(RunVitrine({"synth", "sequence", "-o", out, "--frames", "0"}), 3, {"--frames"});
  ExpectRefusal(RunVitrine({"synth", "sequence", "-o", out, "--width", "100000"}), 3, {"--width"});
  ExpectRefusal(RunVitrine({"twin", "run", "--source", "synth", "--width", "8192", "--height", "8192"}), 3, {"--width"});
  EXPECT_FALSE(fs::exists(dir / "s"));
}

TEST(CliMiscTwin, OutOfRangeOptionsNameTheFlag) {
  TempDir dir;
  WriteBytes(dir / "a.png", Encoded(".png", Noise(64, 48)));
  ExpectRefusal(RunVitrine({"twin", "simulate", "--desks", "100000"}), 3, {"--desks"});
  ExpectRefusal(RunVitrine({"twin", "simulate", "--periods", "1,2"}), 3, {"--periods"});
  ExpectRefusal(RunVitrine({"twin", "run", "--source", "synth", "--periods", "1,nan,3"}), 3, {"--periods"});
  ExpectRefusal(RunVitrine({"yaw", "estimate", (dir / "a.png").string(), "--box", "nan,0,5,5"}), 3, {"--box"});
  ExpectRefusal(RunVitrine({"yaw", "estimate", (dir / "a.png").string(), "--box", "1,2"}), 3, {"--box"});
  ExpectRefusal(RunVitrine({"yaw", "eval", "--synthetic", "2000000000"}), 3, {"--synthetic"});
  ExpectRefusal(RunVitrine({"mapping", "synth", "-o", (dir / "m.csv").string(), "--points", "2000000000"}), 3,
                {"--points"});
  EXPECT_FALSE(fs::exists(dir / "m.csv"));
}

TEST(CliMiscEvalStereo, SceneAskingForAHugeSearchRangeIsABadInput) {
  TempDir dir;
  ExpectSuccess(RunVitrine({"synth", "stereo", "-o", (dir / "scene").string(), "--width", "64", "--height", "48"}));
  WriteBytes(dir / "scene" / "meta.json", R"({"gt": "gt.pfm", "gt_scale": 1, "max_disp": 60000})");
  ExpectRefusal(RunVitrine({"eval", "stereo", (dir / "scene").string(), "--method", "sgbm"}), 2, {"meta.json", "max_disp"});
  WriteBytes(dir / "scene" / "meta.json", R"({"gt": "gt.pfm", "gt_scale": 1e309})");
  ExpectRefusal(RunVitrine({"eval", "stereo", (dir / "scene").string(), "--method", "sgbm"}), 2, {"meta.json"});
}

TEST(CliMiscMapping, EmptyOrUnsortedGroundTruthPosesSayWhatIsWrong) {
  TempDir dir;
  const fs::path tum = dir / "tum";
  WriteBytes(tum / "meta.json", R"({"calibration":{"fx":500,"fy":500,"cx":32,"cy":24,"width":64,"height":48}})");
  WriteBytes(tum / "rgb.txt", "1.0 rgb/1.png\n");
  WriteBytes(tum / "depth.txt", "1.0 depth/1.png\n");
  WriteBytes(tum / "groundtruth.txt", "# timestamp tx ty tz qx qy qz qw\n");
  ExpectRefusal(RunVitrine({"mapping", "tum", tum.string(), "-o", (dir / "c.csv").string()}), 2,
                {"groundtruth.txt", "no poses"});
  WriteBytes(tum / "groundtruth.txt", "2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n");
  ExpectRefusal(RunVitrine({"mapping", "tum", tum.string(), "-o", (dir / "c.csv").string()}), 2,
                {"groundtruth.txt", "line 2", "not after"});
  EXPECT_FALSE(fs::exists(dir / "c.csv"));
}

}  // namespace
}  // namespace vitrine::clitest

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "vitrine/core/error.h"
#include "vitrine/mapping/evaluation.h"
#include "vitrine/mapping/hybrid_mlp.h"
#include "vitrine/mapping/mapping_data.h"
#include "vitrine/mapping/mapping_model.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::mapping {
namespace {

Correspondences Quadratic(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 640), v(0, 480);
  Correspondences d;
  for (int i = 0; i < n; ++i) {
    const double a = u(rng), b = v(rng);
    d.push_back({{a, b}, {0.3 + 0.01 * a - 0.002 * b + 1e-5 * a * a - 2e-5 * a * b + 3e-6 * b * b, -1 + 0.004 * a + 0.02 * b - 4e-6 * a * a + 1e-5 * b * b}});
  }
  return d;
}

TEST(CorrespondenceCsv, ParsesHeaderInAnyOrderWithExtraColumns) {
  const auto d = ParseCorrespondencesCsv("# comment\nid,X,Y,u,v\n1, 2.5, -1, 10, 20\n\n2,3,4,5,6\n", "t.csv");
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0].image, Eigen::Vector2d(10, 20));
  EXPECT_EQ(d[0].floor, Eigen::Vector2d(2.5, -1));
  EXPECT_EQ(d[1].floor, Eigen::Vector2d(3, 4));
}

TEST(CorrespondenceCsv, MalformedInputNamesFileAndLine) {
  auto message = [](const std::string& text) {
    try {
      ParseCorrespondencesCsv(text, "corr.csv");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("1,2,3,4\n").find("header"), std::string::npos);
  EXPECT_NE(message("u,v,X\n1,2,3\n").find("u,v,X,Y"), std::string::npos);
  EXPECT_NE(message("u,v,X,Y\n1,2,3,4\n1,2,x,4\n").find("corr.csv: line 3"), std::string::npos);
  EXPECT_NE(message("u,v,X,Y\n1,2,3\n").find("line 2: expected 4"), std::string::npos);
  EXPECT_NE(message("u,v,X,Y\n1,2,3,nan\n").find("line 2"), std::string::npos);
  EXPECT_NE(message("u,v,X,Y\n1,2,3,4e\n").find("line 2"), std::string::npos);
  EXPECT_NE(message("u,v,X,Y\n").find("no correspondences"), std::string::npos);
  EXPECT_NE(message("").find("empty"), std::string::npos);
  EXPECT_NE(message("u,v,X,Y,u\n").find("twice"), std::string::npos);
}

TEST(CorrespondenceCsv, WriteReadRoundTripIsExact) {
  testing::TempDir tmp;
  const auto d = Quadratic(20, 3);
  WriteCorrespondencesCsv(tmp / "c.csv", d);
  const auto back = ReadCorrespondencesCsv(tmp / "c.csv");
  ASSERT_EQ(back.size(), d.size());
  for (std::size_t i = 0; i < d.size(); ++i) {
    EXPECT_EQ(back[i].image, d[i].image);
    EXPECT_EQ(back[i].floor, d[i].floor);
  }
}

TEST(Polynomial, DegreeTwoFitsQuadraticExactlyAndDegreeOneDoesNot) {
  const auto train = Quadratic(60, 1), test = Quadratic(50, 2);
  auto p2 = CreateMappingModel("poly2");
  p2->Fit(train);
  auto p1 = CreateMappingModel("poly1");
  p1->Fit(train);
  const auto s2 = ComputeErrorStats(test, p2->PredictAll(test));
  const auto s1 = ComputeErrorStats(test, p1->PredictAll(test));
  EXPECT_LT(s2.max, 1e-9);
  EXPECT_GT(s1.mean, 1e-2);
  auto p3 = CreateMappingModel("poly3");
  p3->Fit(train);
  EXPECT_LT(ComputeErrorStats(test, p3->PredictAll(test)).max, 1e-8);
}

TEST(Homography, ExactOnNoiselessPlanarData) {
  SyntheticFloorOptions o;
  o.num_points = 200;
  const auto floor = GenerateSyntheticFloor(o);
  auto h = CreateMappingModel("homography");
  h->Fit(floor.noiseless);
  EXPECT_LT(ComputeErrorStats(floor.noiseless, h->PredictAll(floor.noiseless)).max, 1e-6);
  // Quadratic regression cannot represent the perspective division exactly.
  auto p2 = CreateMappingModel("poly2");
  p2->Fit(floor.noiseless);
  EXPECT_GT(ComputeErrorStats(floor.noiseless, p2->PredictAll(floor.noiseless)).mean, 1e-3);
}

TEST(Homography, RansacIgnoresOutliersAndIsReproducible) {
  SyntheticFloorOptions o;
  o.num_points = 300;
  o.noise_px = 0;
  o.outlier_fraction = 0.2;
  const auto floor = GenerateSyntheticFloor(o);
  auto a = CreateMappingModel("homography"), b = CreateMappingModel("homography");
  a->Fit(floor.data);
  b->Fit(floor.data);
  const auto pa = a->PredictAll(floor.noiseless), pb = b->PredictAll(floor.noiseless);
  // Outliers that happen to fall inside the inlier band bias it by far less than a millimetre.
  EXPECT_LT(ComputeErrorStats(floor.noiseless, pa).max, 2e-3);
  auto p1 = CreateMappingModel("poly3");
  p1->Fit(floor.data);
  EXPECT_GT(ComputeErrorStats(floor.noiseless, p1->PredictAll(floor.noiseless)).mean, 0.02);
  for (std::size_t i = 0; i < pa.size(); ++i) EXPECT_EQ(pa[i], pb[i]);
}

TEST(Models, DegenerateCorrespondencesAreInputErrors) {
  Correspondences line;
  for (int i = 0; i < 30; ++i) line.push_back({{10.0 * i, 5.0 * i}, {0.1 * i, 0.3 * i}});
  Correspondences few(line.begin(), line.begin() + 3);
  for (const auto& name : MappingModelNames()) {
    auto m = CreateMappingModel(name);
    EXPECT_THROW(m->Fit(line), InputError) << name;
    EXPECT_THROW(m->Fit(few), InputError) << name;
  }
  EXPECT_THROW(CreateMappingModel("poly9"), OptionsError);
  EXPECT_THROW(CreateMappingModel("nope"), OptionsError);
}

TEST(Models, SaveLoadRoundTripGivesIdenticalPredictions) {
  testing::TempDir tmp;
  SyntheticFloorOptions o;
  o.num_points = 150;
  const auto floor = GenerateSyntheticFloor(o);
  MappingModelOptions mo;
  mo.mlp.epochs = 200;
  for (const auto& name : MappingModelNames()) {
    auto m = CreateMappingModel(name, mo);
    m->Fit(floor.data);
    m->Save(tmp / (name + ".json"));
    const auto loaded = LoadMappingModel(tmp / (name + ".json"));
    EXPECT_EQ(loaded->Name(), name);
    for (const auto& c : floor.noiseless) EXPECT_EQ(m->Predict(c.image), loaded->Predict(c.image)) << name;
  }
}

TEST(Models, LoadRejectsMalformedFiles) {
  testing::TempDir tmp;
  WriteFileAtomically(tmp / "a.json", "{not json");
  WriteFileAtomically(tmp / "b.json", R"({"model": "poly2", "format_version": 1, "degree": 2})");
  WriteFileAtomically(tmp / "c.json", R"({"model": "warp", "format_version": 1})");
  WriteFileAtomically(tmp / "d.json", R"({"model": "homography", "format_version": 1, "H": [1,0,0,0,1,0,0,0], "ransac_threshold": 0.1})");
  for (const char* f : {"a.json", "b.json", "c.json", "d.json"}) {
    try {
      LoadMappingModel(tmp / f);
      ADD_FAILURE() << f << " loaded";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(f), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(LoadMappingModel(tmp / "missing.json"), InputError);
}

// Integer fields given as huge floats were cast to int unchecked (undefined behaviour; on x86 a
// version of 1e300 read as INT_MIN). They are refused as what they are.
TEST(Models, IntegerFieldsOutOfRangeAreRefused) {
  for (const char* text : {R"({"model": "poly2", "format_version": 1e300})", R"({"model": "poly2", "format_version": 1.5})",
                           R"({"model": "poly2", "format_version": 1, "degree": 4294967298})"}) {
    try {
      ParseMappingModel(text, "m.json");
      ADD_FAILURE() << text << " loaded";
    } catch (const InputError& e) {
      EXPECT_EQ(e.input(), "m.json");
      EXPECT_NE(std::string(e.what()).find("must be an integer"), std::string::npos) << e.what();
    }
  }
}

TEST(Svr, RbfAndPolynomialKernelsFitSmoothMapping) {
  SyntheticFloorOptions o;
  o.num_points = 300;
  o.noise_px = 0;
  o.outlier_fraction = 0;
  const auto floor = GenerateSyntheticFloor(o);
  for (const char* name : {"svr_rbf", "svr_poly"}) {
    auto m = CreateMappingModel(name);
    m->Fit(floor.data);
    const auto s = ComputeErrorStats(floor.data, m->PredictAll(floor.data));
    EXPECT_GT(s.r2, 0.99) << name;
    EXPECT_LT(s.mean, 0.15) << name;
  }
}

TEST(HybridMlp, GradientMatchesFiniteDifferences) {
  std::mt19937 rng(4);
  std::normal_distribution<double> n(0, 1);
  Eigen::MatrixXd x(2, 7), y(2, 7);
  for (int i = 0; i < x.size(); ++i) {
    x(i) = n(rng);
    y(i) = n(rng);
  }
  const Eigen::VectorXd p = HybridMlpModel::InitialParameters(3);
  Eigen::VectorXd g;
  HybridMlpModel::LossAndGradient(p, x, y, &g);
  ASSERT_EQ(g.size(), HybridMlpModel::kParameterCount);
  for (int i = 0; i < g.size(); ++i) {
    Eigen::VectorXd a = p, b = p;
    a(i) += 1e-6;
    b(i) -= 1e-6;
    const double numeric = (HybridMlpModel::LossAndGradient(a, x, y, nullptr) - HybridMlpModel::LossAndGradient(b, x, y, nullptr)) / 2e-6;
    EXPECT_NEAR(g(i), numeric, 1e-6 + 1e-4 * std::abs(numeric)) << "parameter " << i;
  }
}

TEST(HybridMlp, DeterministicAndReducesLoss) {
  SyntheticFloorOptions o;
  o.num_points = 200;
  const auto floor = GenerateSyntheticFloor(o);
  MlpOptions mo;
  mo.epochs = 800;
  HybridMlpModel a(mo), b(mo);
  a.Fit(floor.data);
  b.Fit(floor.data);
  ASSERT_EQ(a.loss_history().size(), 800u);
  EXPECT_LT(a.loss_history().back(), 0.02 * a.loss_history().front());
  EXPECT_EQ(a.loss_history(), b.loss_history());
  for (const auto& c : floor.noiseless) EXPECT_EQ(a.Predict(c.image), b.Predict(c.image));
  mo.seed = 2;
  HybridMlpModel other(mo);
  other.Fit(floor.data);
  EXPECT_NE(other.loss_history().back(), a.loss_history().back());
}

TEST(CrossValidation, HomographyBeatsRegressorsOnSyntheticFloor) {
  SyntheticFloorOptions o;
  o.num_points = 300;
  const auto floor = GenerateSyntheticFloor(o);
  CrossValidationOptions cv;
  cv.folds = 3;
  const auto scores = CrossValidate(floor.data, {"poly1", "poly2", "poly3", "homography"}, {}, cv);
  ASSERT_EQ(scores.size(), 4u);
  const auto& h = scores.back().stats;
  EXPECT_LT(h.mean, 0.05);
  EXPECT_GT(h.r2, 0.999);
  for (int i = 0; i < 3; ++i) EXPECT_GT(scores[i].stats.mean, h.mean) << scores[i].model;
  for (const auto& s : scores) EXPECT_EQ(s.stats.count + s.failures, 300);
  EXPECT_THROW(CrossValidate(floor.data, {"poly1"}, {}, CrossValidationOptions{1, 1}), OptionsError);
  const cv::Mat plot = RenderScatterPlots(floor.data, scores);
  EXPECT_EQ(plot.type(), CV_8UC3);
  EXPECT_GT(plot.cols, 0);
}

// With a dozen calibration points (a site survey of floor markers) the exact model
// generalises and every regressor does not: the homography beats all of them.
TEST(CrossValidation, HomographyBeatsEveryRegressorFromTwelvePoints) {
  SyntheticFloorOptions o;
  o.num_points = 300;
  const auto floor = GenerateSyntheticFloor(o);
  CrossValidationOptions cv;
  cv.folds = 3;
  cv.max_train = 12;
  MappingModelOptions mo;
  mo.mlp.epochs = 800;
  const auto scores = CrossValidate(floor.data, MappingModelNames(), mo, cv);
  ASSERT_EQ(scores.size(), 7u);
  ASSERT_EQ(scores.back().model, "homography");
  const auto& h = scores.back().stats;
  EXPECT_LT(h.mean, 0.1);
  for (std::size_t i = 0; i + 1 < scores.size(); ++i) EXPECT_GT(scores[i].stats.mean, 1.5 * h.mean) << scores[i].model;
  EXPECT_THROW(CrossValidate(floor.data, {"poly1"}, {}, CrossValidationOptions{3, 1, -1}), OptionsError);
}

TEST(Homography, FromCameraCalibrationMatchesTheSyntheticCamera) {
  SyntheticFloorOptions o;
  o.num_points = 50;
  const auto floor = GenerateSyntheticFloor(o);
  const auto model = HomographyFromCamera(floor.camera, floor.floor_from_camera);
  ASSERT_TRUE(model->fitted());
  for (const auto& c : floor.noiseless) EXPECT_LT((model->Predict(c.image) - c.floor).norm(), 1e-6);
  // In the floor plane itself there is no mapping.
  Eigen::Isometry3d flat = Eigen::Isometry3d(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()));
  EXPECT_THROW(HomographyFromCamera(floor.camera, flat), InputError);
}

TEST(RgbdPlane, TumFrameGivesPlanarCorrespondences) {
  RgbdPlaneOptions o;
  o.max_points = 600;
  const auto r = ExtractRgbdPlaneCorrespondences(testing::SharedData("slam/tum_fr3_long_office_household"), o);
  EXPECT_EQ(r.data.size(), 600u);
  EXPECT_GT(r.inliers, 10000);
  EXPECT_LT(r.rms_distance, 0.01);
  EXPECT_GT(r.normal.z(), std::cos(20 * M_PI / 180));
  auto h = CreateMappingModel("homography");
  h->Fit(r.data);
  const auto s = ComputeErrorStats(r.data, h->PredictAll(r.data));
  EXPECT_LT(s.mean, 0.05);
  EXPECT_GT(s.r2, 0.99);
  EXPECT_THROW(ExtractRgbdPlaneCorrespondences(testing::SharedData("slam/tum_fr3_long_office_household") / "rgb", o), InputError);
}

}  // namespace
}  // namespace vitrine::mapping

#include "vitrine/eval/trajectory_metrics.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <fstream>

#include "vitrine/core/error.h"
#include "vitrine/eval/trajectory_report.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::eval {
namespace {

using vitrine::testing::SharedData;

StampedPose Pose(double t, const Eigen::Vector3d& p, const Eigen::Matrix3d& R = Eigen::Matrix3d::Identity()) {
  StampedPose s;
  s.timestamp = t;
  s.world_from_camera.linear() = R;
  s.world_from_camera.translation() = p;
  return s;
}

// A wiggly 3-D path with changing orientation, 10 Hz.
Trajectory Wiggle(int n) {
  Trajectory t;
  for (int k = 0; k < n; ++k) {
    const double a = 0.1 * k;
    const Eigen::Vector3d p(2 * std::cos(a), 1.5 * std::sin(1.3 * a), 0.3 * std::sin(0.7 * a) + 0.05 * k);
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(0.2 * std::sin(a), Eigen::Vector3d::UnitX()))
                                  .toRotationMatrix();
    t.push_back(Pose(100 + 0.1 * k, p, R));
  }
  return t;
}

TrajectoryEvalOptions Opts(TrajectoryAlignment align) {
  TrajectoryEvalOptions o;
  o.align = align;
  return o;
}

TEST(ErrorStats, HandComputedEvenAndOdd) {
  const ErrorStats s = ComputeErrorStats({4, 1, 3, 2});
  EXPECT_EQ(s.count, 4u);
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.median, 2.5);
  EXPECT_DOUBLE_EQ(s.sse, 30);
  EXPECT_DOUBLE_EQ(s.rmse, std::sqrt(7.5));
  EXPECT_DOUBLE_EQ(s.std, std::sqrt(1.25));  // population std, as numpy's np.std
  EXPECT_DOUBLE_EQ(s.min, 1);
  EXPECT_DOUBLE_EQ(s.max, 4);
  EXPECT_DOUBLE_EQ(ComputeErrorStats({5, 1, 3}).median, 3);
  EXPECT_THROW(ComputeErrorStats({}), Error);
}

TEST(Associate, NearestWithinMaxDiffWalkingTheShorter) {
  // Equal length: evo walks the second trajectory.
  const Association a = AssociateTrajectories({0, 1, 2, 3}, {0.005, 1.5, 2.01, 10}, 0.02, 0);
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(a.first, (std::vector<std::size_t>{0, 2}));
  EXPECT_EQ(a.second, (std::vector<std::size_t>{0, 2}));
  // max_diff is inclusive.
  EXPECT_EQ(AssociateTrajectories({0, 1}, {0.25}, 0.25, 0).size(), 1u);
}

TEST(Associate, DuplicatesKeptAndTiesGoToTheEarlierPose) {
  // Two poses of the shorter trajectory nearest the same pose of the longer one: both pairs kept.
  const Association d = AssociateTrajectories({0, 1, 2, 3, 4}, {1.001, 1.002}, 0.01, 0);
  EXPECT_EQ(d.first, (std::vector<std::size_t>{1, 1}));
  EXPECT_EQ(d.second, (std::vector<std::size_t>{0, 1}));
  // 0.5 is as near 0 as 1: numpy's argmin takes the first.
  const Association t = AssociateTrajectories({0, 1, 2, 3}, {0.5}, 1.0, 0);
  EXPECT_EQ(t.first, (std::vector<std::size_t>{0}));
}

TEST(Associate, OffsetShiftsTheSecondTrajectoryWhicheverIsLonger) {
  const Association a = AssociateTrajectories({10, 11}, {0, 1, 2, 3}, 0.01, 10);
  EXPECT_EQ(a.first, (std::vector<std::size_t>{0, 1}));
  EXPECT_EQ(a.second, (std::vector<std::size_t>{0, 1}));
  const Association b = AssociateTrajectories({10, 11, 12}, {0, 1}, 0.01, 10);
  EXPECT_EQ(b.first, (std::vector<std::size_t>{0, 1}));
  EXPECT_EQ(b.second, (std::vector<std::size_t>{0, 1}));
  EXPECT_EQ(AssociateTrajectories({10, 11, 12}, {0, 1}, 0.01, 0).size(), 0u);
}

TEST(Evaluate, Sim3TransformedCopyGivesZeroAteAndRecoversTheScale) {
  const Trajectory gt = Wiggle(80);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(3, -1, 2);
  const double s = 2.5;
  // est = S^-1 * gt, so that aligning est onto gt needs exactly S = (s, R, t).
  Trajectory est;
  for (const auto& p : gt) {
    est.push_back(Pose(p.timestamp, R.transpose() * (p.world_from_camera.translation() - t) / s,
                       R.transpose() * p.world_from_camera.linear()));
  }
  const TrajectoryEvalResult r = EvaluateTrajectory(gt, est, Opts(TrajectoryAlignment::kSim3), "gt", "est");
  EXPECT_EQ(r.association.size(), 80u);
  EXPECT_NEAR(r.alignment.scale, s, 1e-9);
  EXPECT_LT((r.alignment.rotation - R).norm(), 1e-9);
  EXPECT_LT((r.alignment.translation - t).norm(), 1e-9);
  EXPECT_LT(r.ate.max, 1e-9);
  EXPECT_LT(r.rpe_trans.max, 1e-9);
  EXPECT_LT(r.rpe_rot_deg.max, 1e-5);
  // Without scale the error cannot vanish.
  EXPECT_GT(EvaluateTrajectory(gt, est, Opts(TrajectoryAlignment::kSe3), "gt", "est").ate.rmse, 0.1);
}

TEST(Evaluate, ShiftedCopyHandComputed) {
  const Trajectory gt = Wiggle(30);
  Trajectory est;
  for (const auto& p : gt) {
    est.push_back(Pose(p.timestamp + 0.003, p.world_from_camera.translation() + Eigen::Vector3d(0, 0.6, 0.8),
                       p.world_from_camera.linear()));
  }
  const TrajectoryEvalResult none = EvaluateTrajectory(gt, est, Opts(TrajectoryAlignment::kNone), "gt", "est");
  EXPECT_EQ(none.association.size(), 30u);
  EXPECT_NEAR(none.ate.rmse, 1.0, 1e-12);
  EXPECT_NEAR(none.ate.std, 0.0, 1e-12);
  EXPECT_NEAR(none.ate.sse, 30.0, 1e-9);
  EXPECT_LT(none.rpe_trans.max, 1e-12);  // a rigid shift leaves relative poses unchanged
  EXPECT_LT(EvaluateTrajectory(gt, est, Opts(TrajectoryAlignment::kSe3), "gt", "est").ate.max, 1e-9);
  EXPECT_LT(EvaluateTrajectory(gt, est, Opts(TrajectoryAlignment::kOrigin), "gt", "est").ate.max, 1e-9);
}

TEST(Evaluate, RpeHandComputed) {
  // Ground truth: 1 m steps along x; estimate: 1.1 m steps, turning 1 degree per step.
  Trajectory gt, est;
  for (int k = 0; k < 6; ++k) {
    gt.push_back(Pose(k, Eigen::Vector3d(k, 0, 0)));
    est.push_back(Pose(k, Eigen::Vector3d(1.1 * k, 0, 0),
                       Eigen::AngleAxisd(k * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix()));
  }
  TrajectoryEvalOptions o = Opts(TrajectoryAlignment::kNone);
  const TrajectoryEvalResult r = EvaluateTrajectory(gt, est, o, "gt", "est");
  ASSERT_EQ(r.rpe_pairs.size(), 5u);
  for (double e : r.rpe_rot_errors_deg) EXPECT_NEAR(e, 1.0, 1e-9);
  // E = Q_rel^-1 P_rel: translation R_i^T (1.1, 0, 0) - (1, 0, 0) (rotation of Q_rel is identity).
  for (std::size_t k = 0; k < 5; ++k) {
    const double a = static_cast<double>(k) * M_PI / 180;
    const Eigen::Vector3d expected = Eigen::Vector3d(1.1 * std::cos(a), -1.1 * std::sin(a), 0) - Eigen::Vector3d(1, 0, 0);
    EXPECT_NEAR(r.rpe_trans_errors[k], expected.norm(), 1e-12);
  }
  o.rpe_delta = 2;
  EXPECT_EQ(EvaluateTrajectory(gt, est, o, "gt", "est").rpe_pairs.size(), 2u);  // (0,2), (2,4)
  for (double e : EvaluateTrajectory(gt, est, o, "gt", "est").rpe_rot_errors_deg) EXPECT_NEAR(e, 2.0, 1e-9);
}

TEST(RpePairs, FramesAndPathConsecutiveAndAll) {
  std::vector<Eigen::Matrix4d> poses;
  for (int k = 0; k < 10; ++k) {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m(0, 3) = k;
    poses.push_back(m);
  }
  using P = std::vector<std::pair<std::size_t, std::size_t>>;
  EXPECT_EQ(RpePairs(poses, 3, RpeUnit::kFrames, false, 0.1), (P{{0, 3}, {3, 6}, {6, 9}}));
  EXPECT_EQ(RpePairs(poses, 3, RpeUnit::kFrames, true, 0.1).size(), 7u);
  // evo's consecutive path pairs: a pose is kept when the path since the last kept one reaches
  // delta; the first pose is not kept.
  EXPECT_EQ(RpePairs(poses, 2.5, RpeUnit::kMetres, false, 0.1), (P{{3, 6}, {6, 9}}));
  const P all = RpePairs(poses, 2, RpeUnit::kMetres, true, 0.1);
  ASSERT_EQ(all.size(), 8u);
  for (std::size_t i = 0; i < all.size(); ++i) EXPECT_EQ(all[i], (std::pair<std::size_t, std::size_t>{i, i + 2}));
  // 2.5 m lies between two poses, 0.5 m from each: the earlier is taken, and only within tolerance.
  EXPECT_TRUE(RpePairs(poses, 2.5, RpeUnit::kMetres, true, 0.1).empty());
  EXPECT_EQ(RpePairs(poses, 2.5, RpeUnit::kMetres, true, 0.2).front(), (std::pair<std::size_t, std::size_t>{0, 2}));
}

TEST(Evaluate, BadInputsNameTheFile) {
  const Trajectory gt = Wiggle(20);
  Trajectory late;
  for (const auto& p : gt) late.push_back(Pose(p.timestamp + 50, p.world_from_camera.translation()));
  try {
    EvaluateTrajectory(gt, late, Opts(TrajectoryAlignment::kSe3), "gt.txt", "est.txt");
    FAIL() << "no overlap accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.input(), "est.txt");
    EXPECT_NE(std::string(e.what()).find("--max-dt"), std::string::npos);
  }
  const Trajectory two(gt.begin(), gt.begin() + 2);
  EXPECT_THROW(EvaluateTrajectory(gt, two, Opts(TrajectoryAlignment::kSe3), "gt.txt", "est.txt"), InputError);
  EXPECT_NO_THROW(EvaluateTrajectory(gt, two, Opts(TrajectoryAlignment::kNone), "gt.txt", "est.txt"));
  // Collinear positions cannot fix a rotation about their line.
  Trajectory line_gt, line_est;
  for (int k = 0; k < 10; ++k) {
    line_gt.push_back(Pose(k, Eigen::Vector3d(k, 0, 0)));
    line_est.push_back(Pose(k, Eigen::Vector3d(0, k, 0)));
  }
  EXPECT_THROW(EvaluateTrajectory(line_gt, line_est, Opts(TrajectoryAlignment::kSim3), "g", "e"), InputError);
  TrajectoryEvalOptions far = Opts(TrajectoryAlignment::kNone);
  far.rpe_delta = 100;
  EXPECT_THROW(EvaluateTrajectory(gt, gt, far, "g", "e"), OptionsError);
}

TEST(Options, CheckNamesTheFlags) {
  auto message = [](const TrajectoryEvalOptions& o) {
    try {
      o.Check();
    } catch (const OptionsError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  TrajectoryEvalOptions o;
  EXPECT_EQ(message(o), "");
  o.max_dt = std::nan("");
  EXPECT_NE(message(o).find("--max-dt"), std::string::npos);
  o = {};
  o.rpe_delta = 1.5;
  EXPECT_NE(message(o).find("--rpe-delta"), std::string::npos);
  o.rpe_unit = RpeUnit::kMetres;
  EXPECT_EQ(message(o), "");
  o.offset = INFINITY;
  EXPECT_NE(message(o).find("--offset"), std::string::npos);
  EXPECT_THROW(ParseTrajectoryAlignment("se4"), OptionsError);
  EXPECT_THROW(ParseRpeUnit("km"), OptionsError);
  EXPECT_EQ(ParseTrajectoryAlignment("origin"), TrajectoryAlignment::kOrigin);
}

TEST(Readers, EurocCsvTimestampsInSecondsQuaternionWFirst) {
  const std::string text =
      "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []\n"
      "1403715523912143104, 1, 2, 3, 0.7071067811865476, 0, 0, 0.7071067811865476, 9, 9\n"
      "1403715523917143040,1.5,2,3,1,0,0,0\n";
  const Trajectory t = ParseEurocTrajectory(text, "data.csv");
  ASSERT_EQ(t.size(), 2u);
  EXPECT_DOUBLE_EQ(t[0].timestamp, 1403715523912143104.0 / 1e9);
  EXPECT_NEAR(t[1].timestamp - t[0].timestamp, 0.005, 1e-6);
  EXPECT_EQ(t[0].world_from_camera.translation(), Eigen::Vector3d(1, 2, 3));
  EXPECT_NEAR((t[0].world_from_camera.linear() * Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitY()).norm(), 0, 1e-12);
  for (const std::string bad : {"1, 2, 3\n", "1, nan, 2, 3, 1, 0, 0, 0\n", "1, x, 2, 3, 1, 0, 0, 0\n",
                                "2e9,0,0,0,1,0,0,0\n1e9,0,0,0,1,0,0,0\n", "1,0,0,0,2,0,0,0\n", "# only a comment\n"}) {
    try {
      ParseEurocTrajectory(bad, "data.csv");
      ADD_FAILURE() << "accepted: " << bad;
    } catch (const InputError& e) {
      EXPECT_EQ(e.input(), "data.csv") << bad;
    }
  }
}

TEST(Readers, FormatDetectionAndKittiTimes) {
  vitrine::testing::TempDir dir;
  std::ofstream(dir / "tum.txt") << "# comment\n1.0 0 0 0 0 0 0 1\n2.0 1 0 0 0 0 0 1\n";
  std::ofstream(dir / "kitti.txt") << "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n";
  std::ofstream(dir / "times.txt") << "0.5\n0.6\n";
  std::ofstream(dir / "times3.txt") << "0.5\n0.6\n0.7\n";
  std::ofstream(dir / "odd.txt") << "1 2 3\n";
  EXPECT_EQ(DetectTrajectoryFormat(dir / "tum.txt"), TrajectoryFormat::kTum);
  EXPECT_EQ(DetectTrajectoryFormat(dir / "kitti.txt"), TrajectoryFormat::kKitti);
  EXPECT_THROW(DetectTrajectoryFormat(dir / "odd.txt"), InputError);
  EXPECT_THROW(DetectTrajectoryFormat(dir / "missing.txt"), InputError);
  const LoadedTrajectory k = LoadTrajectory(dir / "kitti.txt");
  EXPECT_TRUE(k.index_stamps);
  EXPECT_EQ(k.poses[1].timestamp, 1.0);
  const LoadedTrajectory kt = LoadTrajectory(dir / "kitti.txt", dir / "times.txt");
  EXPECT_FALSE(kt.index_stamps);
  EXPECT_EQ(kt.poses[1].timestamp, 0.6);
  // Repeated timestamps (as in TUM fr2_desk's ground truth) are read, as evo reads them; the core
  // reader's default still refuses them, and decreasing ones are refused either way.
  std::ofstream(dir / "repeat.txt") << "1.0 0 0 0 0 0 0 1\n1.0 1 0 0 0 0 0 1\n2.0 2 0 0 0 0 0 1\n";
  std::ofstream(dir / "back.txt") << "1.0 0 0 0 0 0 0 1\n0.5 1 0 0 0 0 0 1\n";
  EXPECT_EQ(LoadTrajectory(dir / "repeat.txt").poses.size(), 3u);
  EXPECT_THROW(ReadTumTrajectory(dir / "repeat.txt"), InputError);
  EXPECT_THROW(LoadTrajectory(dir / "back.txt"), InputError);
  // Association pairs the first of the repeated poses (numpy argmin).
  const Association a = AssociateTrajectories({1.0, 1.0, 2.0}, {1.001}, 0.01, 0);
  EXPECT_EQ(a.first, (std::vector<std::size_t>{0}));
  try {
    LoadTrajectory(dir / "kitti.txt", dir / "times3.txt");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.input(), (dir / "times3.txt").string());
  }
}

TEST(Report, TableJsonAndPlot) {
  const Trajectory gt = Wiggle(50);
  Trajectory est;
  for (const auto& p : gt) {
    est.push_back(Pose(p.timestamp, p.world_from_camera.translation() + 0.01 * Eigen::Vector3d(std::sin(p.timestamp), 0, 0),
                       p.world_from_camera.linear()));
  }
  const TrajectoryEvalResult r = EvaluateTrajectory(gt, est, Opts(TrajectoryAlignment::kSe3), "gt.txt", "est.txt");
  const std::string table = FormatTrajectoryEvalTable(r);
  EXPECT_NE(table.find("ATE"), std::string::npos);
  EXPECT_NE(table.find(fmt::format("{:.6f}", r.ate.rmse)), std::string::npos);
  const std::string json = TrajectoryEvalJson(r);
  EXPECT_NE(json.find("\"rmse\""), std::string::npos);
  EXPECT_NE(json.find("est.txt"), std::string::npos);
  const cv::Mat plot = RenderTrajectoryPlot(r);
  EXPECT_EQ(plot.cols, 1000);
  EXPECT_EQ(plot.rows, 800);
  EXPECT_EQ(plot.type(), CV_8UC3);
  // Something other than white and grey was drawn (the coloured estimate).
  int coloured = 0;
  for (int y = 0; y < plot.rows; ++y) {
    for (int x = 0; x < plot.cols; ++x) {
      const cv::Vec3b c = plot.at<cv::Vec3b>(y, x);
      coloured += (std::abs(c[0] - c[1]) > 60 || std::abs(c[1] - c[2]) > 60);
    }
  }
  EXPECT_GT(coloured, 1000);
}

// --- evo's reference numbers (../shared/data/slam/evo_test_trajectories/meta.json) ---------------

struct EvoStats {
  std::size_t count;
  double rmse, mean, median, std, min, max, sse;
};

void ExpectStats(const ErrorStats& s, const EvoStats& e, const std::string& what) {
  SCOPED_TRACE(what);
  EXPECT_EQ(s.count, e.count);
  EXPECT_NEAR(s.rmse, e.rmse, 1e-4);
  EXPECT_NEAR(s.mean, e.mean, 1e-4);
  EXPECT_NEAR(s.median, e.median, 1e-4);
  EXPECT_NEAR(s.std, e.std, 1e-4);
  EXPECT_NEAR(s.min, e.min, 1e-4);
  EXPECT_NEAR(s.max, e.max, 1e-4);
  EXPECT_NEAR(s.sse, e.sse, 1e-4 * e.sse);
}

template <typename T>
std::size_t DistinctCount(std::vector<T> v) {
  std::sort(v.begin(), v.end());
  return static_cast<std::size_t>(std::unique(v.begin(), v.end()) - v.begin());
}

TrajectoryEvalResult Evo(const std::string& gt, const std::string& est, TrajectoryEvalOptions o) {
  const fs::path dir = SharedData("slam/evo_test_trajectories");
  const LoadedTrajectory g = LoadTrajectory(dir / gt), e = LoadTrajectory(dir / est);
  return EvaluateTrajectory(g.poses, e.poses, o, gt, est);
}

// res_files/{orb,sptam}_ape.zip: `evo_ape kitti KITTI_00_gt.txt KITTI_00_{ORB,SPTAM}.txt -a`
// (APE translation, SE(3) Umeyama), stats.json and the error array's length.
TEST(EvoReference, Kitti00ApeSe3) {
  const TrajectoryEvalResult orb = Evo("KITTI_00_gt.txt", "KITTI_00_ORB.txt", Opts(TrajectoryAlignment::kSe3));
  ExpectStats(orb.ate,
              {4541, 1.3034497145650266, 1.1569971285389768, 1.065624769555848, 0.6002822693968323, 0.06931322021483087,
               3.587949120678954, 7715.073440292808},
              "ORB APE");
  const TrajectoryEvalResult sptam = Evo("KITTI_00_gt.txt", "KITTI_00_SPTAM.txt", Opts(TrajectoryAlignment::kSe3));
  ExpectStats(sptam.ate,
              {4541, 3.738487907582613, 3.4909766330848684, 3.6425846417432637, 1.3376748418045645, 0.694787347406252,
               7.7689774065713175, 63466.34122337722},
              "S-PTAM APE");
  // The first and last error of evo's error_array.npz.
  EXPECT_NEAR(orb.ate_errors.front(), 3.587949120678954, 1e-6);
  EXPECT_NEAR(sptam.ate_errors.front(), 4.129965514451713, 1e-6);
}

// res_files/{orb,sptam}_rpe.zip: `evo_rpe kitti ... --delta 10 --delta_unit m` (translation,
// consecutive pairs, not aligned): 353 and 355 pairs.
TEST(EvoReference, Kitti00RpeDelta10m) {
  TrajectoryEvalOptions o = Opts(TrajectoryAlignment::kNone);
  o.rpe_delta = 10;
  o.rpe_unit = RpeUnit::kMetres;
  ExpectStats(Evo("KITTI_00_gt.txt", "KITTI_00_ORB.txt", o).rpe_trans,
              {353, 0.22626134329310163, 0.16901737200653275, 0.13848432516645606, 0.1504238127053164,
               0.025322719660754993, 1.2722090778658726, 18.07155100048597},
              "ORB RPE");
  ExpectStats(Evo("KITTI_00_gt.txt", "KITTI_00_SPTAM.txt", o).rpe_trans,
              {355, 0.27607109043606004, 0.22284797909537604, 0.1783338691210611, 0.16295405851853487,
               0.01875232105572263, 1.2065944255781629, 27.05641267596711},
              "S-PTAM RPE");
  // SE(3) alignment does not change the RPE.
  o.align = TrajectoryAlignment::kSe3;
  EXPECT_NEAR(Evo("KITTI_00_gt.txt", "KITTI_00_ORB.txt", o).rpe_trans.rmse, 0.22626134329310163, 1e-9);
}

// meta.json "computed_here": TUM association within 0.02 s, SE(3) or Sim(3) alignment; 4 decimals.
TEST(EvoReference, TumAndEurocAte) {
  {
    const TrajectoryEvalResult r =
        Evo("freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", Opts(TrajectoryAlignment::kSe3));
    EXPECT_EQ(r.association.size(), 786u);
    EXPECT_NEAR(r.ate.rmse, 0.0135, 1e-4);
    EXPECT_NEAR(r.ate.mean, 0.0120, 1e-4);
    EXPECT_NEAR(r.ate.median, 0.0112, 1e-4);
    EXPECT_NEAR(r.ate.max, 0.0347, 1e-4);
  }
  {
    const TrajectoryEvalResult r = Evo("fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", Opts(TrajectoryAlignment::kSe3));
    // meta.json's 2223 pairs come from TUM's one-to-one association; evo pairs two ground-truth
    // poses twice (2225 pairs, 2223 distinct ground-truth poses). The statistics agree to 1e-4.
    EXPECT_EQ(r.association.size(), 2225u);
    EXPECT_EQ(DistinctCount(r.association.first), 2223u);
    EXPECT_NEAR(r.ate.rmse, 0.0081, 1e-4);
    EXPECT_NEAR(r.ate.mean, 0.0075, 1e-4);
    EXPECT_NEAR(r.ate.median, 0.0074, 1e-4);
    EXPECT_NEAR(r.ate.max, 0.0243, 1e-4);
  }
  {
    const TrajectoryEvalResult r =
        Evo("fr2_desk_groundtruth.txt", "fr2_desk_ORB_kf_mono.txt", Opts(TrajectoryAlignment::kSim3));
    EXPECT_EQ(r.association.size(), 122u);
    EXPECT_NEAR(r.ate.rmse, 0.0079, 1e-4);
    EXPECT_NEAR(r.alignment.scale, 2.2283, 1e-4);
  }
  {
    const TrajectoryEvalResult r =
        Evo("freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt", Opts(TrajectoryAlignment::kSim3));
    EXPECT_EQ(r.association.size(), 32u);
    EXPECT_NEAR(r.ate.rmse, 0.0098, 1e-4);
    EXPECT_NEAR(r.alignment.scale, 1.1056, 1e-4);
  }
  {
    const TrajectoryEvalResult se3 = Evo("V102_groundtruth.csv", "V102.txt", Opts(TrajectoryAlignment::kSe3));
    // V102.txt repeats 4 timestamps: evo keeps both poses of each (798 pairs), TUM's reader keeps
    // the last one (meta.json's 794; each repeat is paired with the same ground-truth pose).
    EXPECT_EQ(se3.association.size(), 798u);
    EXPECT_EQ(DistinctCount(se3.association.first), 794u);
    EXPECT_NEAR(se3.ate.rmse, 0.0917, 1e-4);
    const TrajectoryEvalResult sim3 = Evo("V102_groundtruth.csv", "V102.txt", Opts(TrajectoryAlignment::kSim3));
    EXPECT_EQ(sim3.association.size(), 798u);
    EXPECT_NEAR(sim3.ate.rmse, 0.0838, 1e-4);
    EXPECT_NEAR(sim3.alignment.scale, 0.9797, 1e-4);
  }
}

}  // namespace
}  // namespace vitrine::eval

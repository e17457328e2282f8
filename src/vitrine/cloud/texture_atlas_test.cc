#include "vitrine/cloud/texture_atlas.h"

#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "vitrine/cloud/preview_render.h"
#include "vitrine/cloud/rgbd_frames.h"
#include "vitrine/cloud/texture_test_util.h"
#include "vitrine/cloud/tsdf.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/trajectory_io.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::cloud {
namespace {

using test::BoxScene;
using test::BoxViews;
using test::ProceduralColor;

constexpr std::size_t kGroundTriangles = 800, kTopTriangles = 48, kBottomTriangles = 48;

struct ColourErrors {
  double atlas = 0, vertex = 0;  // mean absolute error per channel (grey levels)
  std::size_t samples = 0;
};

// Samples random surface points of the textured triangles `which` and compares the atlas
// (at the interpolated UV) and the interpolated vertex colours with the true pattern.
ColourErrors SurfaceErrors(const TexturedMesh& tm, const std::vector<std::size_t>& which, int per_triangle = 24) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0, 1);
  ColourErrors e;
  for (std::size_t t : which) {
    const auto& tri = tm.mesh.triangles[t];
    for (int s = 0; s < per_triangle; ++s) {
      float a = u(rng), b = u(rng);
      if (a + b > 1) {
        a = 1 - a;
        b = 1 - b;
      }
      const float c = 1 - a - b;
      const Eigen::Vector3f p = a * tm.mesh.vertices[tri[0]] + b * tm.mesh.vertices[tri[1]] + c * tm.mesh.vertices[tri[2]];
      const Eigen::Vector2f uv = a * tm.uvs[tri[0]] + b * tm.uvs[tri[1]] + c * tm.uvs[tri[2]];
      auto rgb = [&](std::uint32_t v) {
        const Rgb& q = tm.mesh.colors[v];
        return Eigen::Vector3f(q.r, q.g, q.b);
      };
      const Eigen::Vector3f truth = ProceduralColor(p);
      const Eigen::Vector3f vertex = a * rgb(tri[0]) + b * rgb(tri[1]) + c * rgb(tri[2]);
      e.atlas += (SampleTexture(tm.atlas, uv) - truth).cwiseAbs().mean();
      e.vertex += (vertex - truth).cwiseAbs().mean();
      ++e.samples;
    }
  }
  if (e.samples) {
    e.atlas /= e.samples;
    e.vertex /= e.samples;
  }
  return e;
}

std::vector<std::size_t> Textured(const TexturedMesh& tm) {
  std::vector<std::size_t> out;
  for (std::size_t t = 0; t < tm.triangle_views.size(); ++t) {
    if (tm.triangle_views[t] >= 0) out.push_back(t);
  }
  return out;
}

// Does the segment from the camera centre to p pass through the box (slab test)?
bool BoxOccludes(const Eigen::Vector3d& eye, const Eigen::Vector3d& p) {
  const Eigen::Vector3d lo(-0.3, -0.2, 0), hi(0.3, 0.2, 0.4), d = p - eye;
  double t0 = 0, t1 = 1 - 1e-6;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-12) {
      if (eye[k] < lo[k] || eye[k] > hi[k]) return false;
      continue;
    }
    double a = (lo[k] - eye[k]) / d[k], b = (hi[k] - eye[k]) / d[k];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
    if (t0 > t1) return false;
  }
  return true;
}

TEST(TextureAtlas, SyntheticBoxIsReproducedByTheAtlasNotByVertexColours) {
  const TriangleMesh mesh = BoxScene();
  for (bool with_depth : {false, true}) {
    SCOPED_TRACE(with_depth ? "with depth" : "mesh z-buffer only");
    const auto views = BoxViews(mesh, with_depth);
    const auto t0 = std::chrono::steady_clock::now();
    const TexturedMesh tm = BuildTextureAtlas(mesh, views);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_NO_THROW(tm.Check());
    ASSERT_EQ(tm.mesh.triangles.size(), mesh.triangles.size());
    ASSERT_EQ(tm.uvs.size(), tm.mesh.vertices.size());
    ASSERT_EQ(tm.source_vertices.size(), tm.mesh.vertices.size());
    for (std::size_t i = 0; i < tm.mesh.vertices.size(); ++i) {
      ASSERT_EQ(tm.mesh.vertices[i], mesh.vertices[tm.source_vertices[i]]);
    }
    const auto textured = Textured(tm);
    const ColourErrors e = SurfaceErrors(tm, textured);
    std::printf("[ synthetic %s ] atlas %dx%d, %d charts, textured %.1f %% of the area (%zu / %zu triangles), "
                "views %zu/%zu/%zu; colour MAE atlas %.2f vs vertex colours %.2f; %.0f ms\n",
                with_depth ? "depth" : "zbuf", tm.atlas.cols, tm.atlas.rows, tm.stats.charts, 100 * tm.stats.textured_fraction,
                tm.stats.textured_triangles, mesh.triangles.size(), tm.stats.triangles_per_view[0],
                tm.stats.triangles_per_view[1], tm.stats.triangles_per_view[2], e.atlas, e.vertex, ms);
    EXPECT_GT(tm.stats.textured_fraction, 0.5);
    EXPECT_GT(e.samples, 10000u);
    EXPECT_LT(e.atlas, 4.0);
    EXPECT_GT(e.vertex, 30.0);
    // Every textured triangle on its own is right too (a wrong, occluded view would give the box's colours).
    for (std::size_t t : textured) {
      const ColourErrors one = SurfaceErrors(tm, {t}, 12);
      ASSERT_LT(one.atlas, 12.0) << "triangle " << t << " from view " << tm.triangle_views[t];
    }
    // Charts are not confetti: far fewer charts than triangles.
    EXPECT_LT(tm.stats.charts, 40);
    EXPECT_EQ(tm.stats.texel_scale, 1.0);
    EXPECT_LE(tm.atlas.cols, 4096);
    EXPECT_LE(tm.atlas.rows, 4096);
  }
}

// Mean signed colour error (atlas - truth) of the triangles textured from view `v`.
double SignedError(const TexturedMesh& tm, int v) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0, 1);
  double sum = 0;
  std::size_t n = 0;
  for (std::size_t t = 0; t < tm.triangle_views.size(); ++t) {
    if (tm.triangle_views[t] != v) continue;
    const auto& tri = tm.mesh.triangles[t];
    for (int s = 0; s < 8; ++s) {
      float a = u(rng), b = u(rng);
      if (a + b > 1) a = 1 - a, b = 1 - b;
      const float c = 1 - a - b;
      const Eigen::Vector3f p = a * tm.mesh.vertices[tri[0]] + b * tm.mesh.vertices[tri[1]] + c * tm.mesh.vertices[tri[2]];
      const Eigen::Vector2f uv = a * tm.uvs[tri[0]] + b * tm.uvs[tri[1]] + c * tm.uvs[tri[2]];
      sum += (SampleTexture(tm.atlas, uv) - ProceduralColor(p)).mean();
      ++n;
    }
  }
  return n ? sum / n : 0;
}

// A camera's auto-exposure made one frame darker and another brighter (and tinted): the
// seams between charts of different views show it unless the gains level the views.
TEST(TextureAtlas, ExposureLevellingRemovesTheStepBetweenViews) {
  const TriangleMesh mesh = BoxScene();
  auto views = BoxViews(mesh, true);
  views[1].color.convertTo(views[1].color, -1, 0.6);  // darker
  cv::multiply(views[2].color, cv::Scalar(1.0, 1.15, 1.3), views[2].color);  // brighter, warmer (BGR)
  TextureAtlasOptions off;
  off.level_exposure = false;
  const TexturedMesh plain = BuildTextureAtlas(mesh, views, off);
  const TexturedMesh levelled = BuildTextureAtlas(mesh, views);
  ASSERT_EQ(levelled.stats.view_gains.size(), 3u);
  for (const auto& g : plain.stats.view_gains) EXPECT_EQ(g, (std::array<double, 3>{1, 1, 1}));
  const auto& g = levelled.stats.view_gains;
  std::printf("[ exposure ] gains view0 %.3f %.3f %.3f, view1 %.3f %.3f %.3f, view2 %.3f %.3f %.3f\n", g[0][0], g[0][1], g[0][2],
              g[1][0], g[1][1], g[1][2], g[2][0], g[2][1], g[2][2]);
  // The gains undo the exposure relative to view 0 (ratios; their geometric mean is 1).
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(g[1][c] / g[0][c], 1 / 0.6, 0.08) << "channel " << c;
  EXPECT_NEAR(g[2][0] / g[0][0], 1 / 1.3, 0.05);  // red (BGR scale 1.3 on R)
  EXPECT_NEAR(g[2][1] / g[0][1], 1 / 1.15, 0.05);
  EXPECT_NEAR(g[2][2] / g[0][2], 1.0, 0.05);
  // The step between the views' charts: the darkened view's triangles against view 0's.
  const double step_plain = std::abs(SignedError(plain, 1) - SignedError(plain, 0));
  const double step_levelled = std::abs(SignedError(levelled, 1) - SignedError(levelled, 0));
  std::printf("[ exposure ] step between views 1 and 0: %.1f grey levels without levelling, %.1f with\n", step_plain,
              step_levelled);
  EXPECT_GT(step_plain, 25.0);
  EXPECT_LT(step_levelled, step_plain * 0.2);
  // Views that agree get gains of 1.
  const TexturedMesh same = BuildTextureAtlas(mesh, BoxViews(mesh, true));
  for (const auto& gv : same.stats.view_gains) {
    for (double x : gv) EXPECT_NEAR(x, 1.0, 0.02) << gv[0] << " " << gv[1] << " " << gv[2];
  }
}

TEST(TextureAtlas, OccludedTrianglesAreTexturedFromTheViewThatSeesThem) {
  const TriangleMesh mesh = BoxScene();
  for (bool with_depth : {false, true}) {
    SCOPED_TRACE(with_depth ? "with depth" : "mesh z-buffer only");
    const auto views = BoxViews(mesh, with_depth);
    const TexturedMesh tm = BuildTextureAtlas(mesh, views);
    // Ground triangles whose best view by projected area x cos alone has the box in the way.
    std::size_t hidden_in_best = 0;
    for (std::size_t t = 0; t < kGroundTriangles; ++t) {
      const auto& tri = mesh.triangles[t];
      int naive = -1;
      double naive_score = 0;
      std::vector<bool> occluded(views.size());
      for (std::size_t v = 0; v < views.size(); ++v) {
        const Eigen::Isometry3d cw = views[v].world_from_camera.inverse();
        const Eigen::Vector3d eye = views[v].world_from_camera.translation();
        Eigen::Vector2d p[3];
        bool inside = true;
        for (int k = 0; k < 3; ++k) {
          const Eigen::Vector3d q = cw * mesh.vertices[tri[k]].cast<double>();
          p[k] = views[v].camera.Project(q);
          inside &= q.z() > 0 && p[k].x() >= 0 && p[k].y() >= 0 && p[k].x() <= 639 && p[k].y() <= 479;
          // Occluded when the box is in front of any of a few points of the triangle.
          for (double w : {0.05, 0.5, 0.95}) {
            const Eigen::Vector3d pt = (1 - w) * mesh.vertices[tri[k]].cast<double>() + w * mesh.vertices[tri[(k + 1) % 3]].cast<double>();
            occluded[v] = occluded[v] || BoxOccludes(eye, pt);
          }
        }
        if (!inside) continue;
        const double area = std::abs((p[1] - p[0]).x() * (p[2] - p[0]).y() - (p[1] - p[0]).y() * (p[2] - p[0]).x());
        if (area > naive_score) {
          naive_score = area;
          naive = static_cast<int>(v);
        }
      }
      if (naive < 0 || !occluded[naive]) continue;
      ++hidden_in_best;
      const int chosen = tm.triangle_views[t];
      EXPECT_NE(chosen, naive) << "triangle " << t;
      if (chosen >= 0) {
        EXPECT_FALSE(occluded[chosen]) << "triangle " << t << " textured from view " << chosen;
      }
    }
    std::printf("[ occlusion %s ] %zu ground triangles have the box in front of them in their naive best view\n",
                with_depth ? "depth" : "zbuf", hidden_in_best);
    EXPECT_GT(hidden_in_best, 10u);
  }
}

TEST(TextureAtlas, PreviewRenderOfTheAtlasReproducesASourceView) {
  const TriangleMesh mesh = BoxScene();
  const auto views = BoxViews(mesh, true);
  const TexturedMesh tm = BuildTextureAtlas(mesh, views);
  PreviewOptions po;
  po.shade = false;
  cv::Mat z;
  const cv::Mat img = RenderTexturedMesh(tm, views[1].camera, views[1].world_from_camera, po, &z);
  double err = 0;
  std::size_t n = 0;
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      if (!std::isfinite(z.at<float>(y, x))) continue;
      const cv::Vec3b a = img.at<cv::Vec3b>(y, x), b = views[1].color.at<cv::Vec3b>(y, x);
      for (int k = 0; k < 3; ++k) err += std::abs(a[k] - b[k]);
      ++n;
    }
  }
  ASSERT_GT(n, 100000u);
  EXPECT_LT(err / (3.0 * n), 3.0);
}

TEST(TextureAtlas, UnseenTrianglesGetTheirVertexColoursOrGrey) {
  TriangleMesh mesh = BoxScene();
  const auto views = BoxViews(mesh, true);
  const TexturedMesh tm = BuildTextureAtlas(mesh, views);
  std::vector<std::size_t> bottom;
  for (std::size_t t = kGroundTriangles + kTopTriangles; t < kGroundTriangles + kTopTriangles + kBottomTriangles; ++t) {
    EXPECT_EQ(tm.triangle_views[t], -1) << t;
    bottom.push_back(t);
  }
  EXPECT_GE(tm.stats.fallback_triangles, bottom.size());
  // The patch holds the interpolated vertex colours: sampled UVs give back what vertex colours give.
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0, 1);
  double err = 0;
  int n = 0;
  for (std::size_t t : bottom) {
    const auto& tri = tm.mesh.triangles[t];
    for (int s = 0; s < 20; ++s) {
      float a = u(rng), b = u(rng);
      if (a + b > 1) {
        a = 1 - a;
        b = 1 - b;
      }
      const float c = 1 - a - b;
      auto rgb = [&](std::uint32_t v) { return Eigen::Vector3f(tm.mesh.colors[v].r, tm.mesh.colors[v].g, tm.mesh.colors[v].b); };
      const Eigen::Vector3f want = a * rgb(tri[0]) + b * rgb(tri[1]) + c * rgb(tri[2]);
      const Eigen::Vector2f uv = a * tm.uvs[tri[0]] + b * tm.uvs[tri[1]] + c * tm.uvs[tri[2]];
      err += (SampleTexture(tm.atlas, uv) - want).cwiseAbs().mean();
      ++n;
    }
  }
  EXPECT_LT(err / n, 1.5);
  // Without vertex colours the unseen triangles are fallback grey.
  mesh.colors.clear();
  TextureAtlasOptions o;
  o.fallback_color = {128, 128, 128};
  const TexturedMesh grey = BuildTextureAtlas(mesh, views, o);
  EXPECT_TRUE(grey.mesh.colors.empty());
  for (std::size_t t : bottom) {
    const auto& tri = grey.mesh.triangles[t];
    const Eigen::Vector2f uv = (grey.uvs[tri[0]] + grey.uvs[tri[1]] + grey.uvs[tri[2]]) / 3;
    EXPECT_EQ(SampleTexture(grey.atlas, uv), Eigen::Vector3f(128, 128, 128));
  }
}

TEST(TextureAtlas, DeterministicForAnyThreadCount) {
  const TriangleMesh mesh = BoxScene();
  const auto views = BoxViews(mesh, true);
  TextureAtlasOptions o;
  o.threads = 1;
  const TexturedMesh a = BuildTextureAtlas(mesh, views, o);
  o.threads = 4;
  const TexturedMesh b = BuildTextureAtlas(mesh, views, o);
  const TexturedMesh c = BuildTextureAtlas(mesh, views, o);
  for (const TexturedMesh* x : {&b, &c}) {
    ASSERT_EQ(a.atlas.size(), x->atlas.size());
    EXPECT_EQ(cv::norm(a.atlas, x->atlas, cv::NORM_INF), 0.0);
    EXPECT_EQ(a.uvs, x->uvs);
    EXPECT_EQ(a.mesh.triangles, x->mesh.triangles);
    EXPECT_EQ(a.triangle_views, x->triangle_views);
  }
}

TEST(TextureAtlas, ScalesDownUniformlyToFitTheMaximumSize) {
  const TriangleMesh mesh = BoxScene();
  const auto views = BoxViews(mesh, true);
  TextureAtlasOptions o;
  o.max_atlas_size = 256;
  const TexturedMesh tm = BuildTextureAtlas(mesh, views, o);
  EXPECT_LE(tm.atlas.cols, 256);
  EXPECT_LE(tm.atlas.rows, 256);
  EXPECT_LT(tm.stats.texel_scale, 1.0);
  const ColourErrors e = SurfaceErrors(tm, Textured(tm));
  std::printf("[ 256 atlas ] scale %.3f, colour MAE atlas %.2f vs vertex %.2f\n", tm.stats.texel_scale, e.atlas, e.vertex);
  EXPECT_LT(e.atlas, e.vertex);
  // Power-of-two sides on request; the UVs follow, so the colours are the same.
  o = {};
  o.power_of_two = true;
  const TexturedMesh pot = BuildTextureAtlas(mesh, views, o);
  EXPECT_EQ(pot.atlas.cols & (pot.atlas.cols - 1), 0);
  EXPECT_EQ(pot.atlas.rows & (pot.atlas.rows - 1), 0);
  EXPECT_LT(SurfaceErrors(pot, Textured(pot)).atlas, 4.0);
  o.max_atlas_size = 1000;
  EXPECT_THROW(BuildTextureAtlas(mesh, views, o), OptionsError);
}

TEST(TextureAtlas, BadInputThrowsInputErrorNamingIt) {
  const TriangleMesh mesh = BoxScene();
  const auto views = BoxViews(mesh, true, {20});
  auto message = [&](const TriangleMesh& m, const std::vector<TextureView>& v) -> std::string {
    try {
      BuildTextureAtlas(m, v);
    } catch (const InputError& e) {
      return e.what();
    }
    return "no InputError";
  };
  EXPECT_NE(message(TriangleMesh{}, views).find("mesh"), std::string::npos);
  EXPECT_NE(message(mesh, {}).find("texture views"), std::string::npos);
  auto broken = [&](auto&& change) {
    auto v = views;
    change(v[0]);
    return message(mesh, v);
  };
  EXPECT_NE(broken([](TextureView& v) { v.camera.width = 320; }).find("texture view 0: colour image is 640x480 but the camera is 320x480"),
            std::string::npos);
  EXPECT_NE(broken([](TextureView& v) { v.world_from_camera.translation().x() = NAN; }).find("texture view 0: pose"),
            std::string::npos);
  EXPECT_NE(broken([](TextureView& v) { v.world_from_camera.linear() *= 2; }).find("not a rotation"), std::string::npos);
  EXPECT_NE(broken([](TextureView& v) { v.depth = cv::Mat(10, 10, CV_32F, cv::Scalar(1)); }).find("texture view 0: depth"),
            std::string::npos);
  EXPECT_NE(broken([](TextureView& v) { v.depth.convertTo(v.depth, CV_16U); }).find("texture view 0: depth"), std::string::npos);
  EXPECT_NE(broken([](TextureView& v) { cv::extractChannel(v.color, v.color, 0); }).find("8-bit BGR"), std::string::npos);
  EXPECT_NE(broken([](TextureView& v) { v.color = cv::Mat(); }).find("empty"), std::string::npos);
  EXPECT_NE(broken([](TextureView& v) { v.mask = cv::Mat(480, 640, CV_32F); }).find("mask"), std::string::npos);
  EXPECT_NE(broken([](TextureView& v) { v.camera.fx = 0; }).find("focal"), std::string::npos);
  TriangleMesh bad = mesh;
  bad.triangles[0][1] = 1u << 30;
  EXPECT_NE(message(bad, views).find("mesh"), std::string::npos);
  TextureAtlasOptions o;
  o.padding = 0;
  EXPECT_THROW(BuildTextureAtlas(mesh, views, o), OptionsError);
  o = {};
  o.max_atlas_size = 10;
  EXPECT_THROW(BuildTextureAtlas(mesh, views, o), OptionsError);
}

// ------------------------------------------------------------------ real data (TUM fr3)

struct Tum {
  PinholeCamera camera;
  std::vector<RgbdFrame> frames;
};

std::optional<Tum> LoadTum() {
  const fs::path dir = testing::SharedDataDir() / "slam/tum_fr3_long_office_household";
  if (!fs::exists(dir / "meta.json")) return std::nullopt;
  std::ifstream in(dir / "meta.json");
  const auto meta = nlohmann::json::parse(in);
  const auto& c = meta["calibration"];
  Tum tum;
  tum.camera = {c["fx"].get<double>(), c["fy"].get<double>(), c["cx"].get<double>(), c["cy"].get<double>(),
                c["width"].get<int>(), c["height"].get<int>()};
  const Trajectory gt = ReadTumTrajectory(dir / "groundtruth.txt");
  tum.frames = ListRgbdFrames(dir / "depth", dir / "rgb", &gt);
  return tum;
}

TEST(TextureAtlas, TumOfficeAtlasReproducesTheFrames) {
  const auto tum = LoadTum();
  if (!tum) GTEST_SKIP() << "shared TUM fr3 data not found (VITRINE_SHARED_DATA)";
  ASSERT_GE(tum->frames.size(), 16u);
  TsdfOptions to;
  to.voxel_size = 0.02;
  to.truncation = 0.08;
  TsdfVolume volume(to);
  std::vector<cv::Mat> depth(16), color(16);
  for (int i = 0; i < 16; ++i) {
    depth[i] = ReadDepthFrame(tum->frames[i].depth);
    color[i] = ReadImage(tum->frames[i].color, 1);
    if (i % 3 == 0 || i == 15) volume.Integrate(depth[i], color[i], tum->camera, *tum->frames[i].world_from_camera);
  }
  const TriangleMesh mesh = volume.ExtractMesh();
  ASSERT_GT(mesh.triangles.size(), 10000u);
  std::vector<TextureView> views;
  for (int i : {0, 5, 10, 15}) {
    views.push_back({color[i], depth[i], cv::Mat(), tum->camera, *tum->frames[i].world_from_camera});
  }
  const auto t0 = std::chrono::steady_clock::now();
  const TexturedMesh tm = BuildTextureAtlas(mesh, views);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GT(tm.stats.textured_fraction, 0.8);

  // Re-project into a held-out frame (7, not a texture source) and a source frame (0):
  // compare the rendered textured / vertex-coloured mesh with the photo where the mesh is
  // where the frame's depth says (so holes and foreground differences are left out).
  PreviewOptions po;
  po.shade = false;
  for (int f : {7, 0}) {
    const Eigen::Isometry3d pose = *tum->frames[f].world_from_camera;
    cv::Mat zt, zv;
    const cv::Mat textured = RenderTexturedMesh(tm, tum->camera, pose, po, &zt);
    const cv::Mat vertex = RenderMesh(mesh, tum->camera, pose, po, &zv);
    double et = 0, ev = 0;
    std::size_t n = 0;
    for (int y = 0; y < textured.rows; ++y) {
      for (int x = 0; x < textured.cols; ++x) {
        const float d = depth[f].at<float>(y, x), z = zt.at<float>(y, x);
        if (!(d > 0) || !std::isfinite(z) || std::abs(z - d) > 0.03f || !std::isfinite(zv.at<float>(y, x))) continue;
        const cv::Vec3b photo = color[f].at<cv::Vec3b>(y, x), a = textured.at<cv::Vec3b>(y, x), b = vertex.at<cv::Vec3b>(y, x);
        for (int k = 0; k < 3; ++k) {
          et += std::abs(a[k] - photo[k]);
          ev += std::abs(b[k] - photo[k]);
        }
        ++n;
      }
    }
    et /= 3.0 * n;
    ev /= 3.0 * n;
    std::printf("[ TUM fr3 ] view gains (G):");
    for (const auto& g : tm.stats.view_gains) std::printf(" %.3f", g[1]);
    std::printf("\n[ TUM fr3 ] %zu triangles, atlas %dx%d, %d charts, textured %.1f %%, views %zu/%zu/%zu/%zu, built in %.0f ms; "
                "frame %d (%s): colour MAE textured %.2f vs vertex colours %.2f over %zu px\n",
                mesh.triangles.size(), tm.atlas.cols, tm.atlas.rows, tm.stats.charts, 100 * tm.stats.textured_fraction,
                tm.stats.triangles_per_view[0], tm.stats.triangles_per_view[1], tm.stats.triangles_per_view[2],
                tm.stats.triangles_per_view[3], ms, f, f == 7 ? "held out" : "source", et, ev, n);
    EXPECT_GT(n, 100000u);
    EXPECT_LT(et, ev * 0.9);
    EXPECT_LT(et, 15.0);
  }
}

}  // namespace
}  // namespace vitrine::cloud

// Triangulation, its guaranteed region, and the one-camera bound. Ground truth: 3D points projected through the
// camera model; the region must contain the true point for every pixel error within the stated bound.
#include "vision/stereo_geometry.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>
#include <vector>

#include "safety/distance.hpp"
#include "tests/geometry/test_rig.hpp"
#include "tests/support/alloc_counter.hpp"

namespace safetyd::vision {
namespace {

using test::kDeg;
using test::project;

std::array<Eigen::Vector2d, 2> pixels_of(const StereoRig& rig, const Eigen::Vector3d& p) {
  const auto a = project(rig, 0, p);
  const auto b = project(rig, 1, p);
  EXPECT_TRUE(a && b) << "test point outside a camera's view: " << p.transpose();
  return {a.value_or(Eigen::Vector2d::Zero()), b.value_or(Eigen::Vector2d::Zero())};
}

// Both pixels moved uniformly within the disc of radius 2 px (the tests' bound), every 4th trial exactly on its rim.
std::array<Eigen::Vector2d, 2> perturbed_in_bound(std::array<Eigen::Vector2d, 2> px, int trial, std::mt19937& rng) {
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  for (auto& q : px) {
    const double rad = trial % 4 == 0 ? 2.0 : 2.0 * std::sqrt(uni(rng));
    const double phi = 2.0 * M_PI * uni(rng);
    q += rad * Eigen::Vector2d(std::cos(phi), std::sin(phi));
  }
  return px;
}

double incidence_deg(const StereoRig& rig, int i, const Eigen::Vector3d& p) {
  const Eigen::Vector3d q = rig.cameras[static_cast<std::size_t>(i)].T_robot_camera.inverse() * p;
  return std::atan2(q.head<2>().norm(), q.z()) / kDeg;
}

bool contains(const PositionInterval& r, const Eigen::Vector3d& p, double tol = 1e-9) {
  return point_to_segment(p, r.near, r.far) <= r.radius + tol;
}

// People around the robot: torso heights, all azimuths, 0.6 to 6 m, including points below the cameras
// (incidence past 90 degrees).
std::vector<Eigen::Vector3d> person_points() {
  std::vector<Eigen::Vector3d> pts;
  for (double range : {0.6, 1.0, 2.0, 3.5, 6.0}) {
    for (int az = 0; az < 12; ++az) {
      const double a = (az * 30.0 + 7.0) * kDeg;
      for (double z : {0.47, 1.0, 1.7}) pts.emplace_back(range * std::cos(a), range * std::sin(a), z);
    }
  }
  return pts;
}

TEST(PixelRay, AngleOfAPixelMatchesTheModelsResolution) {
  const auto cam = test::lens185();
  // On the axis one pixel spans 1/f radians.
  EXPECT_NEAR(*pixel_angle_rad(cam, {319.5, 239.5}), 1.0 / 160.0, 1e-9);
  // Near the rim: the larger of the radial and tangential angle, which bounds the angle of any 1-px step.
  const Eigen::Vector2d px(319.5 + 230.0, 239.5);
  const double a = *pixel_angle_rad(cam, px);
  const auto r0 = cam.unproject(px);
  for (int k = 0; k < 16; ++k) {
    const double phi = k * 2.0 * M_PI / 16;
    const auto r1 = cam.unproject(px + Eigen::Vector2d(std::cos(phi), std::sin(phi)));
    ASSERT_TRUE(r0 && r1);
    EXPECT_LE(std::acos(std::clamp(r0->dot(*r1), -1.0, 1.0)), a * 1.01);
  }
  EXPECT_FALSE(pixel_angle_rad(cam, {0.0, 0.0}));  // corner: outside the image circle
}

TEST(Triangulate, RecoversExactPointsEverywhereIncludingPastNinetyDegrees) {
  const StereoRig rig = test::test_rig();
  const std::array<PixelNoise, 2> noise{};
  int past_90 = 0;
  for (const Eigen::Vector3d& p : person_points()) {
    if (!project(rig, 0, p) || !project(rig, 1, p)) continue;
    const auto r = triangulate(rig, pixels_of(rig, p), noise, TriangulationParams{});
    if (!r && r.error() == TriangulationErrc::kNearlyParallel) continue;  // along the baseline, see below
    ASSERT_TRUE(r) << p.transpose() << ": " << to_string(r.error());
    EXPECT_LT((r->point - p).norm(), 1e-7 * (1.0 + p.norm())) << p.transpose();
    EXPECT_TRUE(contains(r->region, p)) << p.transpose();
    EXPECT_EQ(r->region.source, PositionSource::kStereo);
    if (incidence_deg(rig, 0, p) > 90.0 && incidence_deg(rig, 1, p) > 90.0) ++past_90;
  }
  EXPECT_GT(past_90, 10);  // the set really exercises the horizon of an upward lens
}

TEST(Triangulate, RejectsParallelRaysAndRaysMeetingBehind) {
  const StereoRig rig = test::test_rig();
  const std::array<PixelNoise, 2> noise{};
  // A point far out along the baseline direction: both rays run (almost) along the baseline.
  const Eigen::Vector3d along(8.0, 0.0, 0.55);
  auto r = triangulate(rig, pixels_of(rig, along), noise, TriangulationParams{});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), TriangulationErrc::kNearlyParallel);
  // Camera 0 looks at a point, camera 1 at a point in the opposite direction: the lines cross behind.
  const auto a = project(rig, 0, Eigen::Vector3d(2.0, 1.0, 1.0));
  const auto b = project(rig, 1, Eigen::Vector3d(-2.0, -1.2, 1.0));
  ASSERT_TRUE(a && b);
  r = triangulate(rig, {*a, *b}, noise, TriangulationParams{});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), TriangulationErrc::kBehindCamera);
  // Two different points at the same distance, 0.5 m apart vertically: rays are skew, not one point.
  const auto c = project(rig, 0, Eigen::Vector3d(0.5, 2.0, 1.0));
  const auto d = project(rig, 1, Eigen::Vector3d(0.5, 2.0, 1.5));
  ASSERT_TRUE(c && d);
  r = triangulate(rig, {*c, *d}, noise, TriangulationParams{});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), TriangulationErrc::kRaysDoNotMeet);
  // Outside the image circle.
  r = triangulate(rig, {Eigen::Vector2d(2.0, 2.0), *d}, noise, TriangulationParams{});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), TriangulationErrc::kInvalidPixel);
}

TEST(Triangulate, RegionContainsTheTruthForEveryErrorWithinTheBound) {
  const StereoRig rig = test::test_rig();
  std::mt19937 rng(42);
  const std::array<PixelNoise, 2> noise{PixelNoise{0.7, 2.0}, PixelNoise{0.7, 2.0}};
  int tested = 0, clamped = 0;
  for (const Eigen::Vector3d& p : person_points()) {
    if (!project(rig, 0, p) || !project(rig, 1, p)) continue;
    const auto px = pixels_of(rig, p);
    for (int trial = 0; trial < 40; ++trial) {
      const std::array<Eigen::Vector2d, 2> noisy = perturbed_in_bound(px, trial, rng);
      const auto r = triangulate(rig, noisy, noise, TriangulationParams{});
      if (!r) {
        // Only the geometric rejections are acceptable for a true match with in-bound noise (a noisy pixel at
        // the rim may also leave the field of view).
        EXPECT_TRUE(r.error() == TriangulationErrc::kNearlyParallel || r.error() == TriangulationErrc::kBehindCamera ||
                    r.error() == TriangulationErrc::kInvalidPixel)
            << p.transpose() << ": " << to_string(r.error());
        continue;
      }
      ++tested;
      clamped += r->region.far_clamped ? 1 : 0;
      EXPECT_TRUE(contains(r->region, p)) << "truth " << p.transpose() << " outside region near "
                                          << r->region.near.transpose() << " far " << r->region.far.transpose()
                                          << " r " << r->region.radius;
    }
  }
  EXPECT_GT(tested, 4000);
  RecordProperty("far_clamped", clamped);
}

TEST(Triangulate, DistanceLowerBoundNeverExceedsTheTruth) {
  // The safety-relevant statement: with pixel errors inside the bound, the lower end of the distance interval
  // is never above the true distance to the robot.
  const StereoRig rig = test::test_rig();
  auto model = safety::RobotModel::create(safety::RobotGeometry{});
  ASSERT_TRUE(model);
  std::array<double, 7> q{};
  q[1] = 50 * kDeg;
  q[3] = 60 * kDeg;
  const auto pose = model->pose(q);
  ASSERT_TRUE(pose);
  std::mt19937 rng(7);
  std::normal_distribution<double> gauss(0.0, 0.6);
  const std::array<PixelNoise, 2> noise{PixelNoise{0.6, 2.5}, PixelNoise{0.6, 2.5}};
  int n = 0;
  double worst_margin = 1e9;
  for (const Eigen::Vector3d& p : person_points()) {
    if (!project(rig, 0, p) || !project(rig, 1, p)) continue;
    const double truth = safety::point_robot_distance(p, *pose);
    for (int trial = 0; trial < 20; ++trial) {
      auto px = pixels_of(rig, p);
      for (auto& v : px) {
        Eigen::Vector2d e(gauss(rng), gauss(rng));
        if (e.norm() > 2.5) e *= 2.5 / e.norm();
        v += e;
      }
      const auto r = triangulate(rig, px, noise, TriangulationParams{});
      if (!r) continue;
      const auto d = safety::min_distance(r->region, *pose);
      ASSERT_TRUE(d);
      EXPECT_LE(d->lower_m, truth + 1e-9) << p.transpose();
      EXPECT_GE(d->upper_m, truth - 1e-9) << p.transpose();
      worst_margin = std::min(worst_margin, truth - d->lower_m);
      ++n;
    }
  }
  EXPECT_GT(n, 2000);
  EXPECT_GE(worst_margin, 0.0);
}

// The region as the union of balls of radius radius_at(s) around near + s (far - near): contains p when p's
// projection onto the axis lies on the stretch and p is within the radius there (how triangulate()'s frustum is
// built; for a uniform region this is a sub-case of contains()). A far-clamped region may leave points beyond its far
// end out (past the workspace limit).
bool contains_tapered(const PositionInterval& r, const Eigen::Vector3d& p, double tol = 1e-9) {
  const Eigen::Vector3d d = r.far - r.near;
  const double l2 = d.squaredNorm();
  const double s = l2 > 0.0 ? (p - r.near).dot(d) / l2 : 0.0;
  if (s > 1.0 && r.far_clamped) return true;
  const double sc = std::clamp(s, 0.0, 1.0);
  return (p - (r.near + sc * d)).norm() <= radius_at(r, sc) + tol;
}

TEST(Triangulate, TaperedRegionContainsTheTruthForEveryErrorWithinTheBound) {
  // As RegionContainsTheTruthForEveryErrorWithinTheBound, with the taper taken at its word (the near end's radius
  // is much smaller than the far end's), and farther points: 4.5 and 8 m, where the depth is barely bounded.
  const StereoRig rig = test::test_rig();
  std::mt19937 rng(11);
  const std::array<PixelNoise, 2> noise{PixelNoise{0.7, 2.0}, PixelNoise{0.7, 2.0}};
  std::vector<Eigen::Vector3d> pts = person_points();
  for (double range : {4.5, 8.0})
    for (int az = 0; az < 12; ++az)
      for (double z : {1.0, 1.7}) {
        const double a = (az * 30.0 + 11.0) * kDeg;
        pts.emplace_back(range * std::cos(a), range * std::sin(a), z);
      }
  int tested = 0, tapered = 0, clipped = 0;
  for (const Eigen::Vector3d& p : pts) {
    if (!project(rig, 0, p) || !project(rig, 1, p)) continue;
    const auto px = pixels_of(rig, p);
    for (int trial = 0; trial < 40; ++trial) {
      const std::array<Eigen::Vector2d, 2> noisy = perturbed_in_bound(px, trial, rng);
      const auto r = triangulate(rig, noisy, noise, TriangulationParams{});
      if (!r) continue;
      ++tested;
      const PositionInterval& reg = r->region;
      if (reg.near_radius >= 0.0) {
        ++tapered;
        EXPECT_LE(reg.near_radius, reg.radius);
      }
      EXPECT_TRUE(contains_tapered(reg, p)) << "truth " << p.transpose() << " near " << reg.near.transpose()
                                            << " far " << reg.far.transpose() << " r " << reg.near_radius << " .. "
                                            << reg.radius;
      // Cut to a person's heights (the truth is at 0.47-1.7 m): still contains it.
      PositionInterval cut = reg;
      clipped += clip_to_heights(cut, 0.0, 2.3) ? 1 : 0;
      EXPECT_TRUE(contains_tapered(cut, p)) << "truth " << p.transpose() << " outside the height-cut region";
    }
  }
  EXPECT_GT(tested, 5000);
  EXPECT_GT(tapered, tested * 9 / 10);
  EXPECT_GT(clipped, 100);  // the far points' regions do reach above 2.3 m
}

TEST(Triangulate, FarLowerBoundIsWithinTheAngularErrorOfTheIdealBound) {
  // Reference: the ideal lower bound, min over every point whose directions from both cameras lie within the
  // angular error bound (bound_px times the lens' angle per pixel) of the true directions, of its distance to the
  // robot, found by brute force (points along camera 0's error cone, kept when inside camera 1's). The region's
  // bound must not exceed it (conservative) and may lie below it only by what a cone cover of one camera's error
  // costs at the near end: the cone's radius there, range * angle, twice for margin.
  const StereoRig rig = test::test_rig();
  auto model = safety::RobotModel::create(safety::RobotGeometry{});
  ASSERT_TRUE(model);
  const auto pose = model->pose(std::array<double, 7>{});
  ASSERT_TRUE(pose);
  const double bound = 2.0;
  const std::array<PixelNoise, 2> noise{PixelNoise{0.7, bound}, PixelNoise{0.7, bound}};
  int n = 0;
  for (double range : {2.5, 3.5, 4.5, 6.0}) {
    for (double az_deg : {60.0, 90.0, 120.0, 250.0}) {
      const Eigen::Vector3d p(range * std::cos(az_deg * kDeg), range * std::sin(az_deg * kDeg), 1.6);
      const auto px = pixels_of(rig, p);
      const auto r = triangulate(rig, px, noise, TriangulationParams{});
      ASSERT_TRUE(r) << p.transpose() << ": " << to_string(r.error());
      std::array<Eigen::Vector3d, 2> c, u;
      std::array<double, 2> delta{};
      for (std::size_t i = 0; i < 2; ++i) {
        c[i] = rig.cameras[i].T_robot_camera.translation();
        u[i] = (p - c[i]).normalized();
        delta[i] = bound * *pixel_angle_rad(rig.cameras[i].model, px[i]);
      }
      // Brute force over camera 0's cone: directions on a polar grid within delta0, ranges 0.2 .. 3 x range.
      const Eigen::Vector3d e1 = u[0].unitOrthogonal(), e2 = u[0].cross(e1);
      double ideal = 1e9;
      for (int ir = 0; ir <= 6; ++ir)
        for (int ia = 0; ia < 24; ++ia) {
          const double off = delta[0] * ir / 6.0, phi = 2.0 * M_PI * ia / 24.0;
          const Eigen::Vector3d dir =
              (std::cos(off) * u[0] + std::sin(off) * (std::cos(phi) * e1 + std::sin(phi) * e2)).normalized();
          for (double t = 0.2 * range; t <= 3.0 * range; t += 0.005) {
            const Eigen::Vector3d q = c[0] + t * dir;
            const double ang1 = std::acos(std::clamp((q - c[1]).normalized().dot(u[1]), -1.0, 1.0));
            if (ang1 <= delta[1]) ideal = std::min(ideal, safety::point_robot_distance(q, *pose));
          }
        }
      ASSERT_LT(ideal, 1e8);
      const auto d = safety::min_distance(r->region, *pose);
      ASSERT_TRUE(d);
      const double slack = 2.0 * range * std::max(delta[0], delta[1]);
      EXPECT_LE(d->lower_m, ideal + 1e-6) << p.transpose();
      EXPECT_GE(d->lower_m, ideal - slack) << p.transpose() << " ideal " << ideal << " slack " << slack;
      EXPECT_LE(d->lower_m, safety::point_robot_distance(p, *pose));
      ++n;
    }
  }
  EXPECT_EQ(n, 16);
}

TEST(Triangulate, CovarianceMatchesTheScatterOfNoisyEstimates) {
  // Propagated 1-sigma covariance vs. the sample covariance of estimates under Gaussian pixel noise.
  const StereoRig rig = test::test_rig();
  const Eigen::Vector3d p(1.2, 1.6, 1.1);
  const auto px = pixels_of(rig, p);
  const double sigma = 0.5;
  const std::array<PixelNoise, 2> noise{PixelNoise{sigma, 5 * sigma}, PixelNoise{sigma, 5 * sigma}};
  std::mt19937 rng(3);
  std::normal_distribution<double> gauss(0.0, sigma);
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d predicted = Eigen::Matrix3d::Zero();
  int n = 0;
  for (int k = 0; k < 4000; ++k) {
    auto noisy = px;
    for (auto& v : noisy) v += Eigen::Vector2d(gauss(rng), gauss(rng));
    const auto r = triangulate(rig, noisy, noise, TriangulationParams{});
    ASSERT_TRUE(r);
    const Eigen::Vector3d e = r->point - p;
    scatter += e * e.transpose();
    predicted += r->covariance;
    ++n;
  }
  scatter /= n;
  predicted /= n;
  // Compare along the principal (depth) axis and overall: within 15 % (4000 samples give ~3 % sampling error;
  // the model's worst-case angle per pixel makes the prediction slightly larger).
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(scatter);
  const Eigen::Vector3d axis = es.eigenvectors().col(2);
  const double s_axis = axis.dot(scatter * axis);
  const double p_axis = axis.dot(predicted * axis);
  EXPECT_NEAR(std::sqrt(p_axis / s_axis), 1.0, 0.15);
  EXPECT_NEAR(std::sqrt(predicted.trace() / scatter.trace()), 1.0, 0.15);
}

TEST(Triangulate, FarEndIsClampedWhenTheErrorExceedsTheParallax) {
  const StereoRig rig = test::test_rig();
  // 12 m away: parallax ~ 0.4 / 12 rad = 1.9 deg; a 20 px bound (~7 deg) cannot bound the depth.
  const Eigen::Vector3d p(1.0, 12.0, 1.2);
  TriangulationParams params;
  params.max_range_m = 15.0;
  const std::array<PixelNoise, 2> noise{PixelNoise{5.0, 20.0}, PixelNoise{5.0, 20.0}};
  const auto r = triangulate(rig, pixels_of(rig, p), noise, params);
  ASSERT_TRUE(r) << to_string(r.error());
  EXPECT_TRUE(r->region.far_clamped);
  EXPECT_TRUE(contains(r->region, p));
  EXPECT_LT((r->region.near - 0.5 * (rig.cameras[0].T_robot_camera.translation() +
                                     rig.cameras[1].T_robot_camera.translation())).norm(), 12.0);
}

TEST(SingleCamera, RegionIsTheRaysStretchThroughPersonHeights) {
  const StereoRig rig = test::test_rig();
  const WorkspaceLimits lim{0.0, 2.3, 10.0};
  const PixelNoise noise{0.5, 2.0};
  for (const Eigen::Vector3d& p : person_points()) {
    const auto px = project(rig, 0, p);
    if (!px) continue;
    const auto r = single_camera_interval(rig.cameras[0], 0, *px, noise, lim);
    ASSERT_TRUE(r);
    EXPECT_TRUE(contains(*r, p)) << p.transpose();
    EXPECT_EQ(r->source, PositionSource::kSingleCamera);
    EXPECT_EQ(r->camera, 0);
    // Never guesses far: the estimate is the near end, at the camera itself (its height is a person height).
    EXPECT_LT((r->nominal - rig.cameras[0].T_robot_camera.translation()).norm(), 1e-12);
    // The far end is on the workspace boundary: a person height limit or the monitored radius.
    const Eigen::Vector3d f = r->far;
    const bool on_boundary = std::abs(f.z() - 2.3) < 1e-9 || std::abs(f.z()) < 1e-9 ||
                             std::abs(f.head<2>().norm() - 10.0) < 1e-9;
    EXPECT_TRUE(on_boundary) << f.transpose();
  }
  // An upward ray when no person can be above the camera: nothing on it is in the workspace.
  WorkspaceLimits low{0.0, 0.4, 10.0};
  const auto steep = project(rig, 0, Eigen::Vector3d(0.3, 0.0, 5.0));
  ASSERT_TRUE(steep);
  const auto none = single_camera_interval(rig.cameras[0], 0, *steep, noise, low);
  ASSERT_FALSE(none);
  EXPECT_EQ(none.error(), SingleCameraErrc::kOutsideWorkspace);
}

TEST(SingleCamera, PriorNarrowsTheRay) {
  const StereoRig rig = test::test_rig();
  const Eigen::Vector3d p(2.0, 1.5, 1.2);
  const auto px = project(rig, 1, p);
  ASSERT_TRUE(px);
  const auto ray = single_camera_interval(rig.cameras[1], 1, *px, PixelNoise{0.5, 2.0}, WorkspaceLimits{});
  ASSERT_TRUE(ray);
  // The last stereo estimate, 0.1 m off, 0.05 m radius; the person may have moved 0.2 m since.
  PositionInterval prior;
  prior.near = prior.far = prior.nominal = p + Eigen::Vector3d(0.05, -0.08, 0.03);
  prior.radius = 0.05;
  const auto narrowed = narrow_by_prior(*ray, prior, 0.2);
  ASSERT_TRUE(narrowed);
  EXPECT_TRUE(contains(*narrowed, p));
  EXPECT_LT((narrowed->far - narrowed->near).norm(), 0.8);
  EXPECT_GT((narrowed->near - rig.cameras[1].T_robot_camera.translation()).norm(), 2.0);
  // A prior the ray does not pass: no narrowing (the caller keeps the full ray).
  prior.near = prior.far = prior.nominal = Eigen::Vector3d(-3.0, -3.0, 1.0);
  EXPECT_FALSE(narrow_by_prior(*ray, prior, 0.2));
}

// The other camera's view as carve_by_other_view reads it: a 640x480 mask, all valid, with a filled disc of
// `radius_px` around each given pixel (a detection there).
struct OtherView {
  cv::Mat1b fg = cv::Mat1b(480, 640, static_cast<std::uint8_t>(0));
  cv::Mat1b invalid = cv::Mat1b(480, 640, static_cast<std::uint8_t>(0));
  cv::Mat1b scratch = cv::Mat1b(480, 640, static_cast<std::uint8_t>(0));
  cv::Mat1i integral = cv::Mat1i(481, 641, 0);
  void disc(const Eigen::Vector2d& c, double radius_px) {
    for (int y = 0; y < fg.rows; ++y)
      for (int x = 0; x < fg.cols; ++x)
        if (std::hypot(x - c.x(), y - c.y()) <= radius_px) fg(y, x) = 255;
  }
  void build() { build_view_evidence(fg, cv::Mat1b(), invalid, {}, scratch, integral); }
};

double covered_length(std::span<const PositionInterval> pieces) {
  double l = 0.0;
  for (const auto& r : pieces) l += (r.far - r.near).norm();
  return l;
}

bool in_any(std::span<const PositionInterval> pieces, const Eigen::Vector3d& p) {
  for (const auto& r : pieces)
    if (point_to_segment(p, r.near, r.far) <= r.radius + 1e-9) return true;
  return false;
}

TEST(Carve, KeepsTheTruthWhereTheOtherCameraSawSomeoneAndDropsItWhereItSawNobody) {
  const StereoRig rig = test::test_rig();
  const WorkspaceLimits lim{0.0, 2.3, 10.0};
  const PixelNoise noise{0.5, 2.0};
  // A head top above the cameras, and one below their horizon (incidence past 90 degrees from camera 0).
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(2.0, 1.5, 1.7), Eigen::Vector3d(3.8, 0.5, 0.42)}) {
    // Camera 1 sees the second point at about 91 degrees: a 0.22 m body disc around it (about 5 degrees at 4 m)
    // reaches past its 92.5 degree field of view, so camera 1 cannot rule it out.
    const bool beyond_view = p.z() < 0.5;
    const auto px0 = project(rig, 0, p);
    const auto px1 = project(rig, 1, p);
    ASSERT_TRUE(px0 && px1) << p.transpose();
    const auto ray = single_camera_interval(rig.cameras[0], 0, *px0, noise, lim);
    ASSERT_TRUE(ray);
    std::array<PositionInterval, 2> pieces;
    // Camera 1 detected something exactly where the person is: the true point stays in the region.
    OtherView seen;
    seen.disc(*px1, 8.0);
    seen.build();
    std::size_t n = carve_by_other_view(*ray, rig.cameras[1], seen.integral, CarveParams{}, pieces);
    ASSERT_GE(n, 1u);
    EXPECT_TRUE(in_any(std::span<const PositionInterval>(pieces.data(), n), p)) << p.transpose();
    // Camera 1 sees the whole image, empty: the true point's place is ruled out (a contradiction for the caller);
    // only the stretch next to camera 0 stays, where a body would be too close to camera 1 to fit its image.
    OtherView empty;
    empty.build();
    n = carve_by_other_view(*ray, rig.cameras[1], empty.integral, CarveParams{}, pieces);
    const std::span<const PositionInterval> kept(pieces.data(), n);
    if (beyond_view) {
      EXPECT_TRUE(in_any(kept, p)) << p.transpose();
      continue;
    }
    EXPECT_FALSE(in_any(kept, p)) << p.transpose();
    EXPECT_LT(covered_length(kept), 0.5 * (ray->far - ray->near).norm());
    // Whatever stays is near camera 0: within the range at which a body of 0.22 m (plus the region's radius)
    // subtends the half-diagonal of camera 1's image, about 1 m here.
    for (const auto& r : kept) EXPECT_LT((r.far - rig.cameras[0].T_robot_camera.translation()).norm(), 1.5);
  }
}

TEST(Carve, KeepsEverythingTheOtherCameraCannotSee) {
  const StereoRig rig = test::test_rig();
  const Eigen::Vector3d p(2.0, 1.5, 1.7);
  const auto px0 = project(rig, 0, p);
  ASSERT_TRUE(px0);
  const auto ray = single_camera_interval(rig.cameras[0], 0, *px0, PixelNoise{0.5, 2.0}, WorkspaceLimits{});
  ASSERT_TRUE(ray);
  std::array<PositionInterval, 2> pieces;
  // Camera 1 hidden everywhere (as by the robot, or outside its image circle): nothing can be ruled out.
  OtherView hidden;
  hidden.invalid.setTo(255);
  hidden.build();
  ASSERT_EQ(carve_by_other_view(*ray, rig.cameras[1], hidden.integral, CarveParams{}, pieces), 1u);
  EXPECT_LT((pieces[0].near - ray->near).norm(), 1e-9);
  EXPECT_LT((pieces[0].far - ray->far).norm(), 1e-9);
}

TEST(StereoGeometry, HotPathDoesNotAllocate) {
  const StereoRig rig = test::test_rig();
  const auto px = pixels_of(rig, Eigen::Vector3d(1.5, 1.0, 1.2));
  const std::array<PixelNoise, 2> noise{};
  const test::AllocationScope scope;
  double sum = 0.0;
  for (int k = 0; k < 100; ++k) {
    const auto r = triangulate(rig, px, noise, TriangulationParams{});
    ASSERT_TRUE(r);
    const auto s = single_camera_interval(rig.cameras[0], 0, px[0], noise[0], WorkspaceLimits{});
    ASSERT_TRUE(s);
    const auto nb = narrow_by_prior(*s, r->region, 0.1);
    ASSERT_TRUE(nb);
    sum += r->region.radius + s->radius + nb->radius;
  }
  EXPECT_EQ(scope.count(), 0u);
  // The per-frame one-camera carving, outputs preallocated.
  OtherView view;
  view.disc(px[1], 8.0);
  std::array<PositionInterval, 2> pieces;
  const test::AllocationScope carve_scope;
  for (int k = 0; k < 20; ++k) {
    view.build();
    const auto s = single_camera_interval(rig.cameras[0], 0, px[0], noise[0], WorkspaceLimits{});
    ASSERT_TRUE(s);
    sum += static_cast<double>(carve_by_other_view(*s, rig.cameras[1], view.integral, CarveParams{}, pieces));
  }
  EXPECT_EQ(carve_scope.count(), 0u);
  EXPECT_GT(sum, 0.0);
}

// Every point of a vertical line has the same bearing from a camera, so the bearings of two different heights of
// one body axis (e.g. a head top in one view, a knee in the other) meet at the axis. Truth: points on verticals
// around the rig projected through the camera model (camera 1 tilted, so rays are not vertical-symmetric), then
// the pixels' rays' horizontal directions.
TEST(IntersectBearings, TwoHeightsOfOneVerticalMeetAtItsFootprint) {
  const StereoRig rig = test::test_rig();
  int tested = 0;
  for (double range : {0.8, 2.0, 3.5, 5.0}) {
    for (int az = 0; az < 12; ++az) {
      const double a = (az * 30.0 + 11.0) * kDeg;
      const Eigen::Vector2d P(range * std::cos(a), range * std::sin(a));
      const auto px0 = project(rig, 0, Eigen::Vector3d(P.x(), P.y(), 1.7));
      const auto px1 = project(rig, 1, Eigen::Vector3d(P.x(), P.y(), 0.6));
      ASSERT_TRUE(px0 && px1) << P.transpose();
      const auto r0 = pixel_ray(rig.cameras[0], *px0);
      const auto r1 = pixel_ray(rig.cameras[1], *px1);
      ASSERT_TRUE(r0 && r1);
      const Eigen::Vector2d u0 = r0->dir.head<2>().normalized(), u1 = r1->dir.head<2>().normalized();
      const auto q = intersect_bearings(r0->origin.head<2>(), u0, r1->origin.head<2>(), u1, 0.01);
      // Along the baseline (azimuth near 0 or 180 degrees) the bearings are near parallel: refused, never wrong.
      const double sin_angle = std::abs(u0.x() * u1.y() - u0.y() * u1.x());
      if (sin_angle < 0.01) {
        EXPECT_FALSE(q) << P.transpose();
        continue;
      }
      ASSERT_TRUE(q) << P.transpose();
      EXPECT_NEAR((*q - P).norm(), 0.0, 1e-6) << P.transpose();
      ++tested;
    }
  }
  EXPECT_GT(tested, 40);
}

TEST(IntersectBearings, RefusesParallelBearingsAndAMeetingBehindACamera) {
  const Eigen::Vector2d o0(0.2, 0.0), o1(-0.2, 0.0);
  // Parallel (a point at infinity), and exactly along the baseline.
  EXPECT_FALSE(intersect_bearings(o0, Eigen::Vector2d(0, 1), o1, Eigen::Vector2d(0, 1), 0.01));
  EXPECT_FALSE(intersect_bearings(o0, Eigen::Vector2d(1, 0), o1, Eigen::Vector2d(1, 0), 0.01));
  // Lines that meet at (0, -1), behind both cameras looking toward +y.
  const Eigen::Vector2d u0 = Eigen::Vector2d(0.2, 1.0).normalized(), u1 = Eigen::Vector2d(-0.2, 1.0).normalized();
  EXPECT_FALSE(intersect_bearings(o0, u0, o1, u1, 0.01));
  // The same lines, looking toward -y: they meet in front, at (0, -1).
  const auto q = intersect_bearings(o0, -u0, o1, -u1, 0.01);
  ASSERT_TRUE(q);
  EXPECT_NEAR((*q - Eigen::Vector2d(0, -1)).norm(), 0.0, 1e-12);
  // A NaN bearing is refused, not passed on.
  EXPECT_FALSE(intersect_bearings(o0, Eigen::Vector2d(std::nan(""), 0.0), o1, u1, 0.01));
}

}  // namespace
}  // namespace safetyd::vision

#include "vision/kb4_camera.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <vector>

#include "vision/image_circle.hpp"

namespace safetyd::vision {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// A 185-degree lens on a 640x480 sensor, with coefficients of the size real calibrations give.
template <class S>
Kb4Camera<S> lens185() {
  Kb4Params<S> p;
  p.fx = S(150.0);
  p.fy = S(149.5);
  p.cx = S(321.3);
  p.cy = S(238.7);
  p.k = {S(-0.02), S(0.004), S(-0.0015), S(0.0002)};
  p.max_incidence = S(92.5 * kDeg);
  p.width = 640;
  p.height = 480;
  return Kb4Camera<S>(p);
}

TEST(Kb4Camera, DefaultLensIsValid) { EXPECT_FALSE(lens185<double>().validate().has_value()); }

TEST(Kb4Camera, RejectsNonMonotonicDistortion) {
  Kb4Params<double> p = lens185<double>().params();
  p.k = {-0.5, 0.0, 0.0, 0.0};  // d'(theta) = 1 - 1.5 theta^2 < 0 beyond ~47 degrees
  EXPECT_EQ(Kb4CameraD(p).validate(), CameraModelError::kNonMonotonic);
  p = lens185<double>().params();
  p.fx = 0.0;
  EXPECT_EQ(Kb4CameraD(p).validate(), CameraModelError::kBadFocalLength);
}

// Equidistant lens (k = 0): the image radius is f * theta, by definition of the projection.
TEST(Kb4Camera, EquidistantGeometry) {
  Kb4Params<double> p = lens185<double>().params();
  p.k = {0, 0, 0, 0};
  const Kb4CameraD cam(p);
  const auto horizon = cam.project(Eigen::Vector3d(2.0, 0.0, 0.0));  // 90 degrees
  ASSERT_TRUE(horizon);
  EXPECT_NEAR(horizon->x(), p.cx + p.fx * std::numbers::pi / 2, 1e-9);
  EXPECT_NEAR(horizon->y(), p.cy, 1e-9);
  // 92 degrees: slightly below the horizon (z < 0) is still inside a 185-degree lens.
  const double t = 92.0 * kDeg;
  const auto below = cam.project(Eigen::Vector3d(0.0, std::sin(t), std::cos(t)));
  ASSERT_TRUE(below);
  EXPECT_NEAR(below->y(), p.cy + p.fy * t, 1e-9);
  // 93 degrees is outside the declared 92.5 degree half-angle.
  const double t2 = 93.0 * kDeg;
  EXPECT_FALSE(cam.project(Eigen::Vector3d(std::sin(t2), 0.0, std::cos(t2))));
  EXPECT_FALSE(cam.project(Eigen::Vector3d(0.0, 0.0, 0.0)));
  const auto centre = cam.project(Eigen::Vector3d(0.0, 0.0, 3.0));
  ASSERT_TRUE(centre);
  EXPECT_NEAR(centre->x(), p.cx, 1e-12);
}

template <class S>
void round_trip_whole_circle(double tolerance_px) {
  const Kb4Camera<S> cam = lens185<S>();
  int tested = 0;
  for (int v = 0; v < cam.height(); v += 3) {
    for (int u = 0; u < cam.width(); u += 3) {
      using Vec2 = typename Kb4Camera<S>::Vec2;
      const Vec2 px(S(u) + S(0.25), S(v) + S(0.5));
      const auto ray = cam.unproject(px);
      if (!ray) continue;
      EXPECT_NEAR(ray->norm(), S(1), S(1e-5));
      const auto back = cam.project(*ray);
      ASSERT_TRUE(back) << "pixel " << u << "," << v;
      ASSERT_NEAR(static_cast<double>(back->x()), static_cast<double>(px.x()), tolerance_px) << u << "," << v;
      ASSERT_NEAR(static_cast<double>(back->y()), static_cast<double>(px.y()), tolerance_px) << u << "," << v;
      ++tested;
    }
  }
  // The circle of a 185-degree lens covers most of the 480-pixel height: pi * 235^2 / 9 pixels sampled.
  EXPECT_GT(tested, 15000);
}

TEST(Kb4Camera, RoundTripWholeCircleDouble) { round_trip_whole_circle<double>(1e-6); }
TEST(Kb4Camera, RoundTripWholeCircleFloat) { round_trip_whole_circle<float>(5e-3); }

template <class S>
void ray_round_trip(double tolerance_rad) {
  const Kb4Camera<S> cam = lens185<S>();
  using Vec3 = typename Kb4Camera<S>::Vec3;
  for (double theta = 0.0; theta <= 92.4; theta += 0.7) {
    for (double phi = -180.0; phi < 180.0; phi += 11.0) {
      const double t = theta * kDeg, f = phi * kDeg;
      const Vec3 ray(S(std::sin(t) * std::cos(f)), S(std::sin(t) * std::sin(f)), S(std::cos(t)));
      const auto px = cam.project(ray * S(3.7));
      ASSERT_TRUE(px) << theta << " " << phi;
      const auto back = cam.unproject(*px);
      ASSERT_TRUE(back);
      // atan2 of cross and dot keeps full precision for tiny angles (acos does not).
      const double angle = static_cast<double>(std::atan2(back->cross(ray).norm(), back->dot(ray)));
      ASSERT_LT(angle, tolerance_rad) << theta << " " << phi;
    }
  }
}

TEST(Kb4Camera, RayRoundTripPast90DegreesDouble) { ray_round_trip<double>(1e-9); }
TEST(Kb4Camera, RayRoundTripPast90DegreesFloat) { ray_round_trip<float>(2e-3); }

// OpenCV's cv::fisheye uses atan(r/z), valid only in front of the camera; below 85 degrees both must agree.
TEST(Kb4Camera, AgreesWithOpenCvFisheyeBelow85Degrees) {
  const Kb4CameraD cam = lens185<double>();
  const auto& p = cam.params();
  std::vector<cv::Point3d> points;
  for (double theta = 0.5; theta < 85.0; theta += 2.1) {
    for (double phi = -170.0; phi < 180.0; phi += 23.0) {
      const double t = theta * kDeg, f = phi * kDeg;
      points.emplace_back(2.0 * std::sin(t) * std::cos(f), 2.0 * std::sin(t) * std::sin(f), 2.0 * std::cos(t));
    }
  }
  const cv::Matx33d K(p.fx, 0, p.cx, 0, p.fy, p.cy, 0, 0, 1);
  const cv::Vec4d D(p.k[0], p.k[1], p.k[2], p.k[3]);
  std::vector<cv::Point2d> expected;
  cv::fisheye::projectPoints(points, expected, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, D);
  ASSERT_EQ(expected.size(), points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const auto px = cam.project(Eigen::Vector3d(points[i].x, points[i].y, points[i].z));
    ASSERT_TRUE(px);
    EXPECT_NEAR(px->x(), expected[i].x, 1e-6);
    EXPECT_NEAR(px->y(), expected[i].y, 1e-6);
  }
}

// The valid pixels form the ellipse of semi-axes f * d(theta_max): compare with that area and shape.
TEST(ImageCircle, MaskIsTheImageCircleOfA185DegreeLens) {
  const Kb4CameraD cam = lens185<double>();
  const auto& p = cam.params();
  const cv::Mat1b mask = valid_pixel_mask(cam);
  const double t = p.max_incidence, t2 = t * t;
  const double d = t * (1 + t2 * (p.k[0] + t2 * (p.k[1] + t2 * (p.k[2] + t2 * p.k[3]))));
  const double rx = p.fx * d, ry = p.fy * d;
  const double area = std::numbers::pi * rx * ry;
  const double count = cv::countNonZero(mask);
  EXPECT_NEAR(count, area, 2.0 * std::numbers::pi * std::max(rx, ry));  // within about one pixel of perimeter
  EXPECT_EQ(mask(static_cast<int>(p.cy), static_cast<int>(p.cx)), 255);
  EXPECT_EQ(mask(0, 0), 0);
  EXPECT_EQ(mask(479, 639), 0);
  const int inside_u = static_cast<int>(std::floor(p.cx + rx - 1.5));
  const int outside_u = static_cast<int>(std::ceil(p.cx + rx + 1.5));
  EXPECT_EQ(mask(static_cast<int>(p.cy), inside_u), 255);
  EXPECT_EQ(mask(static_cast<int>(p.cy), outside_u), 0);
}

}  // namespace
}  // namespace safetyd::vision

namespace safetyd::vision {
namespace {

// two_crossing, 6.83 s (issue 5): a coasting track's carried pixel (546.3, 388.1) had been pulled until its
// *rounded* pixel was valid, but the point itself lay just past the rim, so it had no ray, the person could not be
// located and the chain's evidence was invalid (0x1010). Every point just outside the rim (found from the model,
// on every row) whose rounded pixel is valid must end inside: unproject succeeds at the returned point.
TEST(ImageCircle, PullBringsSubPixelPointsPastTheRimInside) {
  const Kb4CameraD cam = lens185<double>();
  const auto& p = cam.params();
  const cv::Mat1b mask = valid_pixel_mask(cam);
  int cases = 0;
  for (int v = 0; v < p.height; ++v) {
    for (const double dir : {-1.0, 1.0}) {
      // Walk outward along the row from the principal point's column to the first point without a ray.
      double u = p.cx;
      const Eigen::Vector2d start(u, v);
      if (!cam.unproject(start)) continue;
      while (u > -1.0 && u < p.width && cam.unproject(Eigen::Vector2d(u, v))) u += dir * 0.01;
      for (double e = 0.0; e < 0.5; e += 0.05) {
        Eigen::Vector2d q(u + dir * e, v);
        if (cam.unproject(q)) continue;
        const long ur = std::lround(q.x());
        if (ur < 0 || ur >= p.width || mask(v, static_cast<int>(ur)) == 0) continue;  // only the ambiguous case
        ++cases;
        const Eigen::Vector2d before = q;
        ASSERT_TRUE(pull_into_image_circle(cam, q)) << "from " << before.transpose();
        EXPECT_TRUE(cam.unproject(q).has_value()) << "from " << before.transpose() << " to " << q.transpose();
        EXPECT_LE((q - before).norm(), 2.0);  // a pixel or two toward the centre, not more
      }
    }
  }
  EXPECT_GT(cases, 50);  // the rim crosses many rows with a valid rounded pixel just outside it
}

// two_crossing, 6.93 s: a track coasting out of the view through the rim carried its pixel ~64 px past it,
// beyond the old 64-step pull. Any distance: the point lands on the edge of the usable image (the rim or the
// sensor border; half a pixel further out is not usable), on the line to the principal point.
TEST(ImageCircle, PullLeavesValidPointsAndBringsFarOnesToTheRim) {
  const Kb4CameraD cam = lens185<double>();
  const auto& p = cam.params();
  Eigen::Vector2d inside(300.25, 200.75);
  ASSERT_TRUE(pull_into_image_circle(cam, inside));
  EXPECT_EQ(inside, Eigen::Vector2d(300.25, 200.75));
  const Eigen::Vector2d c(p.cx, p.cy);
  const auto usable = [&](const Eigen::Vector2d& q) {  // inside the image and with a ray
    return q.x() >= 0.0 && q.y() >= 0.0 && q.x() <= 639.0 && q.y() <= 479.0 && cam.unproject(q).has_value();
  };
  for (const Eigen::Vector2d& start : {Eigen::Vector2d(600.0, 430.0), Eigen::Vector2d(0.0, 0.0),
                                      Eigen::Vector2d(639.0, 240.0), Eigen::Vector2d(-500.0, 900.0)}) {
    Eigen::Vector2d q = start;
    ASSERT_TRUE(pull_into_image_circle(cam, q)) << start.transpose();
    EXPECT_TRUE(usable(q)) << start.transpose();
    const Eigen::Vector2d dir = (start - c).normalized();
    EXPECT_FALSE(usable(q + 0.5 * dir)) << start.transpose() << " -> " << q.transpose();
    EXPECT_LT(((q - c).normalized() - dir).norm(), 1e-9);  // on the line to the principal point
  }
}

}  // namespace
}  // namespace safetyd::vision

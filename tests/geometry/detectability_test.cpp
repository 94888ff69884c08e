// The installation check of safety/detectability.hpp against the lens model's own formula (a sphere on the optical
// axis), against an independent rasterisation (every pixel's ray tested against the sphere), and the robot reach
// against forward kinematics.
#include "safety/detectability.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "tests/geometry/test_rig.hpp"

namespace safetyd::safety {
namespace {

// Pixels whose ray meets the sphere (centre c, radius r), counted over the whole image: the sphere's image area
// measured without sphere_image's outline.
int rasterised_pixels(const vision::CameraCalibration& cam, const Eigen::Vector3d& c, double r) {
  const Eigen::Vector3d o = cam.T_robot_camera.translation();
  const Eigen::Matrix3d R = cam.T_robot_camera.linear();
  int n = 0;
  for (int y = 0; y < cam.model.height(); ++y)
    for (int x = 0; x < cam.model.width(); ++x) {
      const auto d = cam.model.unproject(Eigen::Vector2d(x, y));
      if (!d) continue;
      const Eigen::Vector3d u = (R * *d).normalized();
      const Eigen::Vector3d v = c - o;
      const double t = v.dot(u);
      if (t > 0.0 && (v - t * u).norm() <= r) ++n;
    }
  return n;
}

TEST(Detectability, SphereOnTheAxisImagesAsTheLensCircle) {
  const vision::StereoRig rig = test::test_rig();
  const auto& cam = rig.cameras[0];  // unrotated: optical axis = robot z
  const double D = 3.0, r = 0.1;
  const Eigen::Vector3d c = cam.T_robot_camera.translation() + Eigen::Vector3d(0, 0, D);
  SphereImage im;
  ASSERT_TRUE(sphere_image(cam, c, r, im));
  // KB4: radius = f * theta * (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8), theta the half-angle of
  // the tangent cone; the outline polygon of 32 points on that circle has area 16 rho^2 sin(2 pi / 32) and width
  // 2 rho cos(pi / 32).
  const auto& k = cam.model.params().k;
  const double th = std::asin(r / D), t2 = th * th;
  const double rho = cam.model.params().fx * th * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))));
  EXPECT_NEAR(im.area_px, 16.0 * rho * rho * std::sin(2.0 * std::numbers::pi / 32.0), 1e-6 * rho * rho);
  EXPECT_NEAR(im.width_px, 2.0 * rho * std::cos(std::numbers::pi / 32.0), 1e-6 * rho);  // between opposite edges
}

TEST(Detectability, SphereImageAgreesWithARasterisationNearTheRim) {
  const vision::StereoRig rig = test::test_rig();
  // Near the horizon (incidence about 80 degrees), where the fisheye's pixels are largest; one straddling the rim
  // of the 185-degree view along the image's x axis (its lower part below the horizon); one straddling the sensor's
  // lower edge, which crops the 272 px image circle to 240 px along the image's y axis. Only the part in the image
  // counts.
  for (const Eigen::Vector3d& c : {Eigen::Vector3d(0.2, 2.5, 0.95), Eigen::Vector3d(-1.5, -1.5, 1.2),
                                   Eigen::Vector3d(3.2, 0.0, 0.40), Eigen::Vector3d(0.2, 2.5, 0.85)}) {
    SphereImage im;
    ASSERT_TRUE(sphere_image(rig.cameras[0], c, 0.15, im));
    const int n = rasterised_pixels(rig.cameras[0], c, 0.15);
    // The count differs from the area by about the outline's length (pixel centres either side).
    const double perimeter = std::numbers::pi * std::sqrt(4.0 * im.area_px / std::numbers::pi);
    EXPECT_NEAR(static_cast<double>(n), im.area_px, perimeter) << c.transpose();
    EXPECT_GT(n, 0);
  }
}

TEST(Detectability, NoImageOutsideTheFieldOfViewOrAroundTheCamera) {
  const vision::StereoRig rig = test::test_rig();
  SphereImage im;
  EXPECT_FALSE(sphere_image(rig.cameras[0], Eigen::Vector3d(0.2, 1.0, -2.0), 0.1, im));  // below the horizon
  EXPECT_FALSE(sphere_image(rig.cameras[0], rig.cameras[0].T_robot_camera.translation(), 0.1, im));  // inside
  EXPECT_FALSE(sphere_image(rig.cameras[0], Eigen::Vector3d(0.2, 1.0, 1.0), 0.0, im));
  // Straddling the rim: smaller than the same sphere higher up at the same distance, not empty.
  SphereImage low, high;
  ASSERT_TRUE(sphere_image(rig.cameras[0], Eigen::Vector3d(3.2, 0.0, 0.40), 0.15, low));
  ASSERT_TRUE(sphere_image(rig.cameras[0], Eigen::Vector3d(3.2, 0.0, 0.75), 0.15, high));
  EXPECT_GT(low.area_px, 0.0);
  EXPECT_LT(low.area_px, 0.8 * high.area_px);
  // In view by incidence, but beyond the sensor's edge (the cropped part of the image circle).
  EXPECT_FALSE(sphere_image(rig.cameras[0], Eigen::Vector3d(0.2, 3.0, 0.40), 0.15, im));
}

TEST(Detectability, PassesWhereTheRasterisedImageIsLargeEnoughAndNamesTheWorstPlace) {
  const vision::StereoRig rig = test::test_rig();
  DetectabilityParams p;
  p.detection_capability_m = 0.2;
  p.monitored_radius_m = 4.0;
  p.min_blob_px = 1;
  auto r = check_detectability(rig, p);
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->ok);
  EXPECT_NEAR(r->worst_point.head<2>().norm(), 4.0, 1e-9);
  EXPECT_GE(r->worst_point.z(), p.z_min_m);
  EXPECT_LE(r->worst_point.z(), p.z_max_m);
  // At the worst place the better camera's rasterised image: a limit below it passes, one above it fails.
  const int n = std::max(rasterised_pixels(rig.cameras[0], r->worst_point, 0.1),
                         rasterised_pixels(rig.cameras[1], r->worst_point, 0.1));
  ASSERT_GT(n, 20);
  p.min_blob_px = n / 2;
  EXPECT_TRUE(check_detectability(rig, p)->ok);
  p.min_blob_px = 2 * n;
  EXPECT_FALSE(check_detectability(rig, p)->ok);
  // Farther out the same object is smaller.
  p.min_blob_px = 1;
  p.monitored_radius_m = 8.0;
  EXPECT_LT(check_detectability(rig, p)->worst_area_px, r->worst_area_px);
  // Thinner than the opening's 3 px: not seen, whatever its area.
  p.monitored_radius_m = 4.0;
  p.min_width_px = 1000.0;
  EXPECT_FALSE(check_detectability(rig, p)->ok);
}

TEST(Detectability, RefusesBadParameters) {
  const vision::StereoRig rig = test::test_rig();
  DetectabilityParams p;
  p.monitored_radius_m = 3.0;
  ASSERT_TRUE(check_detectability(rig, p));
  for (int k = 0; k < 5; ++k) {
    DetectabilityParams q = p;
    switch (k) {
      case 0:
        q.monitored_radius_m = 0.0;
        break;
      case 1:
        q.detection_capability_m = std::nan("");
        break;
      case 2:
        q.z_min_m = 2.0;
        q.z_max_m = 1.0;
        break;
      case 3:
        q.min_blob_px = 0;
        break;
      case 4:
        q.azimuth_steps = 0;
        break;
    }
    EXPECT_EQ(check_detectability(rig, q).error(), DetectabilityErrc::kBadParams) << k;
  }
}

// Every capsule of the arm, in any plausible pose, and the base lie within monitored_radius_m(g, 0) of the robot
// origin horizontally: a point at field f from the robot is within monitored_radius_m(g, f).
TEST(Detectability, MonitoredRadiusCoversTheRobotInAnyPose) {
  RobotGeometry g;
  auto model = RobotModel::create(g);
  ASSERT_TRUE(model);
  const double R0 = monitored_radius_m(g, 0.0);
  EXPECT_DOUBLE_EQ(monitored_radius_m(g, 1.5), R0 + 1.5);
  std::mt19937 rng(5);
  double farthest = 0.0;
  for (int i = 0; i < 2000; ++i) {
    std::array<double, kArmJoints> q{};
    for (std::size_t j = 0; j < kArmJoints; ++j)
      q[j] = std::uniform_real_distribution<double>(g.arm.lower_rad[j], g.arm.upper_rad[j])(rng);
    auto pose = model->pose(q);
    ASSERT_TRUE(pose);
    for (const Capsule& c : pose->links)
      for (const Eigen::Vector3d* e : {&c.a, &c.b}) farthest = std::max(farthest, e->head<2>().norm() + c.radius);
  }
  EXPECT_LE(farthest, R0);
  EXPECT_GT(farthest, 0.5 * R0);  // and not absurdly loose
  // The base box's corner.
  EXPECT_LE(std::hypot(0.5 * g.base.length_m, 0.5 * g.base.width_m), R0);
}

}  // namespace
}  // namespace safetyd::safety

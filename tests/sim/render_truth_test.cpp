// The simulator's images and truth against physics and the camera model:
// projection of known points, label masks against an independent ray cast, hand-computed distances,
// determinism, the other camera's LED, shake bounds, and no allocation per frame.
// At -O2, g++ 12 flags Expected::error()'s std::get_if dereference (inlined into gtest's EXPECT_EQ) as a
// potential null dereference although error() checks the alternative first: a false positive.
#pragma GCC diagnostic ignored "-Wnull-dereference"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "sim/geometry.hpp"
#include "sim/pa10_kinematics.hpp"
#include "sim/person_model.hpp"
#include "sim/simulator.hpp"
#include "tests/support/alloc_counter.hpp"

namespace safetyd::sim {
namespace {

constexpr double kDeg = M_PI / 180.0;

// A quiet scene: one person standing at (x, y) facing the robot, the arm parked pointing backwards, no shake.
ScenarioSpec standing_person(double x, double y) {
  ScenarioSpec s = default_scenario();
  s.duration_s = 5;
  s.shake.poses = 0;
  JointWaypoint park;
  park.q_rad = {170 * kDeg, 40 * kDeg, 0, 60 * kDeg, 0, 0, 0};
  s.arm.trajectory = {park};
  PersonSpec p;
  p.id = 1;
  p.leave_at_end = false;
  p.path = {PersonWaypoint{{x, y}, 1.0, 100.0}};
  s.people = {p};
  return s;
}

// KB4 written out here from the model's definition (not through vision::Kb4Camera):
// theta = atan2(r, z), d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8), u = fx d x / r + cx.
Eigen::Vector2d kb4_pixel(const IntrinsicsSpec& in, const Eigen::Isometry3d& T_robot_cam, const Eigen::Vector3d& p_robot) {
  const Eigen::Vector3d p = T_robot_cam.inverse() * p_robot;
  const double r = std::hypot(p.x(), p.y());
  const double th = std::atan2(r, p.z());
  const double t2 = th * th;
  const double d = th * (1 + in.k[0] * t2 + in.k[1] * t2 * t2 + in.k[2] * t2 * t2 * t2 + in.k[3] * t2 * t2 * t2 * t2);
  return {in.fx * d * p.x() / r + in.cx, in.fy * d * p.y() / r + in.cy};
}

struct Rendered {
  std::array<RenderedCamera, 2> cams;
  FrameTruth truth;
};

Rendered render(Simulator& sim, std::int64_t frame) {
  Rendered r;
  sim.allocate(r.cams, r.truth);
  sim.render(frame, r.cams, r.truth);
  return r;
}

TEST(SimRender, HeadProjectsWhereTheKb4FormulaSays) {
  const ScenarioSpec spec = standing_person(2.0, 0.0);
  auto sim = Simulator::create(spec);
  ASSERT_TRUE(sim) << sim.error().message;
  const Rendered r = render(*sim, 30);
  ASSERT_EQ(r.truth.people.size(), 1u);
  // Facing the robot (heading pi) the head centre sits 0.015 m in front of the body axis, 1.63 m up.
  const Eigen::Vector3d pos = r.truth.people[0].position_m;  // (2, 0) plus about a centimetre of sway
  EXPECT_LT((pos - Eigen::Vector3d(2, 0, 0)).norm(), 0.02);
  const Eigen::Vector3d head(pos.x() - 0.015, pos.y(), kHeadCentreHeight);
  for (int c = 0; c < 2; ++c) {
    const auto& cam = sim->rig().cameras[static_cast<std::size_t>(c)];
    const Eigen::Vector2d px = kb4_pixel(spec.rig.intrinsics, cam.T_robot_camera, head);
    const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
    ASSERT_TRUE(u >= 0 && u < 640 && v >= 0 && v < 480) << "head projects outside the image: " << px.transpose();
    EXPECT_EQ(r.cams[static_cast<std::size_t>(c)].labels(v, u), kLabelPerson) << "camera " << c;
    EXPECT_EQ(r.cams[static_cast<std::size_t>(c)].person_index(v, u), 1) << "camera " << c;
    // 0.35 m above the head there is nothing but ceiling.
    const Eigen::Vector2d above = kb4_pixel(spec.rig.intrinsics, cam.T_robot_camera, head + Eigen::Vector3d(0, 0, 0.35));
    EXPECT_EQ(r.cams[static_cast<std::size_t>(c)].labels(static_cast<int>(std::lround(above.y())),
                                                         static_cast<int>(std::lround(above.x()))),
              kLabelBackground);
    // The head's apparent radius: a pixel 0.8 head radii sideways from the centre (perpendicular to the view)
    // is on the head, one 1.3 radii out is not the head (it may still be the body below it, so test above).
    const Eigen::Vector3d view = (head - cam.T_robot_camera.translation()).normalized();
    const Eigen::Vector3d side = view.cross(Eigen::Vector3d::UnitZ()).normalized();
    const Eigen::Vector2d in = kb4_pixel(spec.rig.intrinsics, cam.T_robot_camera, head + 0.8 * kHeadRadius * side);
    EXPECT_EQ(r.cams[static_cast<std::size_t>(c)].person_index(static_cast<int>(std::lround(in.y())),
                                                               static_cast<int>(std::lround(in.x()))),
              1);
  }
  EXPECT_GT(r.truth.people[0].visible_pixels[0], 200);
  EXPECT_GT(r.truth.people[0].visible_pixels[1], 200);
}

// Labels against an independent double-precision ray cast of the same bodies (person and arm capsules) through
// the camera model's unproject, over the whole image (this also checks that no body is clipped by the
// renderer's bounding rectangles).
TEST(SimRender, LabelMasksAgreeWithRayCastBodies) {
  for (const auto& pos : {Eigen::Vector2d(2.0, 0.0), Eigen::Vector2d(0.9, 0.8), Eigen::Vector2d(-1.6, 0.0), Eigen::Vector2d(1.0, -1.6)}) {
    ScenarioSpec spec = standing_person(pos.x(), pos.y());
    spec.arm.trajectory.front().q_rad = {20 * kDeg, 50 * kDeg, 0, 70 * kDeg, 0, 30 * kDeg, 0};
    auto sim = Simulator::create(spec);
    ASSERT_TRUE(sim);
    const Rendered r = render(*sim, 15);
    const PersonTimeline tl(spec.people[0]);
    const PersonPose pose = tl.pose_at(15.0 / spec.fps);
    Eigen::Isometry3d mount = Eigen::Isometry3d::Identity();
    mount.translation() = spec.arm.mount_m;
    const auto arm = pa10_capsules(pa10_frames(mount, r.truth.joint_rad), spec.arm.radius_m, spec.arm.tool_length_m);
    for (int c = 0; c < 2; ++c) {
      const auto& cam = sim->rig().cameras[static_cast<std::size_t>(c)];
      const Eigen::Isometry3d T_cam_robot = cam.T_robot_camera.inverse();
      int agree = 0, total = 0, person_px = 0;
      for (int v = 0; v < 480; ++v) {
        for (int u = 0; u < 640; ++u) {
          const auto ray = cam.model.unproject(Eigen::Vector2d(u, v));
          if (!ray) continue;
          double best = std::numeric_limits<double>::infinity();
          std::uint8_t want = 0;
          for (const auto& part : pose.parts) {
            const Capsule cc{T_cam_robot * part.capsule.a, T_cam_robot * part.capsule.b, part.capsule.radius};
            const double t = ray_capsule(*ray, cc);
            if (t > 0 && t < best) {
              best = t;
              want = kLabelPerson;
            }
          }
          for (const auto& cap : arm) {
            const Capsule cc{T_cam_robot * cap.a, T_cam_robot * cap.b, cap.radius};
            const double t = ray_capsule(*ray, cc);
            if (t > 0 && t < best) {
              best = t;
              want = kLabelRobot;
            }
          }
          const std::uint8_t got = r.cams[static_cast<std::size_t>(c)].labels(v, u);
          if (want == kLabelPerson) ++person_px;
          // Static robot parts (base, camera bodies) are labelled robot too; they are not in this cast.
          if (want == 0 && got == kLabelRobot) continue;
          ++total;
          if (got == want) ++agree;
        }
      }
      ASSERT_GT(person_px, 100) << "person not in view of camera " << c;
      // Float rendering vs double reference may differ on silhouette pixels only.
      EXPECT_GT(static_cast<double>(agree) / total, 0.9995) << "camera " << c << " at " << pos.transpose();
      EXPECT_NEAR(r.truth.people[0].visible_pixels[static_cast<std::size_t>(c)], person_px, 0.01 * person_px + 3);
    }
  }
}

TEST(SimTruth, DistanceToBoxBaseByHand) {
  // Standing at (2, 0) facing the robot: the toes reach kToeReach towards the base's +x face at x = 0.35
  // (box 0.70 x 0.60 x 0.45), well inside its y range, at toe height below the top: the gap is pure x.
  ScenarioSpec spec = standing_person(2.0, 0.0);
  spec.base.shape = BaseShape::kBox;
  auto sim = Simulator::create(spec);
  ASSERT_TRUE(sim);
  FrameTruth t;
  sim->truth(0, t);
  ASSERT_EQ(t.people.size(), 1u);
  const double expected = 2.0 - kToeReach - 0.35;
  // Standing sway moves the body up to 1.2 cm; frame 0 is within that of the nominal position.
  const double sway_x = t.people[0].position_m.x() - 2.0;
  EXPECT_NEAR(t.people[0].min_distance_m, expected + sway_x, 1e-9);
  EXPECT_NEAR(t.min_distance_m, t.people[0].min_distance_m, 0.0);
  // The nearest point is on the toes, at the height of the foot.
  EXPECT_NEAR(t.people[0].nearest_point_m.x(), 2.0 + sway_x - kToeReach, 1e-9);
  EXPECT_LT(t.people[0].nearest_point_m.z(), 0.1);
}

TEST(SimTruth, DistanceToCylinderBaseByHand) {
  ScenarioSpec spec = standing_person(2.0, 0.0);
  spec.base.shape = BaseShape::kCylinder;
  spec.base.radius_m = 0.35;
  auto sim = Simulator::create(spec);
  ASSERT_TRUE(sim);
  FrameTruth t;
  sim->truth(0, t);
  ASSERT_EQ(t.people.size(), 1u);
  const Eigen::Vector3d pos = t.people[0].position_m;
  // The toe sphere's centre (0.15 m in front of the ankle, the foot 0.095 m to the side) against the axis.
  const double toe_x = pos.x() - 0.15, toe_y = 0.095;
  const double near_toe = std::hypot(toe_x, toe_y + pos.y()) - 0.042 - 0.35;
  const double far_toe = std::hypot(toe_x, -toe_y + pos.y()) - 0.042 - 0.35;
  EXPECT_NEAR(t.people[0].min_distance_m, std::min(near_toe, far_toe), 1e-6);
}

TEST(SimTruth, DistanceFollowsThePersonExactly) {
  // Moving the person 1 m further away adds exactly 1 m when the same body point stays nearest.
  auto a = Simulator::create(standing_person(1.5, 0.0));
  auto b = Simulator::create(standing_person(2.5, 0.0));
  ASSERT_TRUE(a && b);
  FrameTruth ta, tb;
  a->truth(0, ta);
  b->truth(0, tb);
  EXPECT_NEAR(tb.people[0].min_distance_m - ta.people[0].min_distance_m, 1.0, 1e-9);
}

TEST(SimRender, DeterministicForASeed) {
  ScenarioSpec spec = standing_person(1.5, 1.0);
  spec.shake.poses = 3;
  auto a = Simulator::create(spec);
  auto b = Simulator::create(spec);
  ASSERT_TRUE(a && b);
  // Render b's frames in a different order first: no hidden state.
  Rendered scratch = render(*b, 90);
  const Rendered ra = render(*a, 42), rb = render(*b, 42);
  for (int c = 0; c < 2; ++c) {
    EXPECT_EQ(cv::norm(ra.cams[static_cast<std::size_t>(c)].image, rb.cams[static_cast<std::size_t>(c)].image, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(ra.cams[static_cast<std::size_t>(c)].labels, rb.cams[static_cast<std::size_t>(c)].labels, cv::NORM_INF), 0.0);
  }
  EXPECT_EQ(ra.truth.people[0].min_distance_m, rb.truth.people[0].min_distance_m);
  EXPECT_EQ(ra.truth.people[0].visible_pixels, rb.truth.people[0].visible_pixels);
  // Another seed changes the noise (and the shake), not the truth.
  spec.seed = 99;
  auto c = Simulator::create(spec);
  ASSERT_TRUE(c);
  const Rendered rc = render(*c, 42);
  EXPECT_GT(cv::norm(ra.cams[0].image, rc.cams[0].image, cv::NORM_L1), 0.0);
  EXPECT_EQ(ra.truth.people[0].min_distance_m, rc.truth.people[0].min_distance_m);
}

// Sensor noise is independent from frame to frame, so two consecutive frames of a covered (or static) camera are
// never bit-identical; identical frames are what the frozen-camera diagnostic looks for. With seed 1, camera 1's
// frames 3983 and 3984 drew the same noise offset before the simulator prevented it (a soak's false 0x1002).
TEST(SimRender, ConsecutiveCoveredFramesAreNeverIdentical) {
  ScenarioSpec spec = standing_person(1.5, 1.0);
  spec.seed = 1;
  spec.duration_s = 140;
  spec.camera_faults = {CameraFaultSpec{1, CameraFault::kCover, 0.0, 140.0}};
  auto sim = Simulator::create(spec);
  ASSERT_TRUE(sim);
  Rendered prev = render(*sim, 3983);
  for (std::int64_t f = 3984; f < 3990; ++f) {
    Rendered cur = render(*sim, f);
    ASSERT_TRUE(cur.truth.camera_covered[1]);
    EXPECT_GT(cv::norm(prev.cams[1].image, cur.cams[1].image, cv::NORM_L1), 0.0) << "frames " << f - 1 << ", " << f;
    prev = std::move(cur);
  }
}

TEST(SimRender, EachCameraSeesTheOthersLed) {
  auto sim = Simulator::create(standing_person(2.0, 2.0));
  ASSERT_TRUE(sim);
  const Rendered r = render(*sim, 0);
  for (int c = 0; c < 2; ++c) {
    const auto& me = sim->rig().cameras[static_cast<std::size_t>(c)];
    const auto& other = sim->rig().cameras[static_cast<std::size_t>(1 - c)];
    // The LED sits 0.026 m along the other camera's y axis, 0.008 m below its optical centre.
    const Eigen::Vector3d led = other.T_robot_camera * Eigen::Vector3d(0, 0.026, -0.008);
    const Eigen::Vector2d px = kb4_pixel(sim->spec().rig.intrinsics, me.T_robot_camera, led);
    const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
    ASSERT_TRUE(u >= 0 && u < 640 && v >= 0 && v < 480);
    const cv::Vec3b bgr = r.cams[static_cast<std::size_t>(c)].image(v, u);
    EXPECT_GT(bgr[1], 200) << "LED not bright green in camera " << c << " at " << px.transpose();
    EXPECT_EQ(r.cams[static_cast<std::size_t>(c)].labels(v, u), kLabelRobot);
  }
}

TEST(SimRender, ShakeIsSmallAndVaries) {
  ScenarioSpec spec = standing_person(2.0, 0.0);
  spec.shake = {0.15, 4, 0.1};
  auto sim = Simulator::create(spec);
  ASSERT_TRUE(sim);
  FrameTruth t;
  int moved = 0;
  for (std::int64_t f = 0; f < 60; ++f) {
    sim->truth(f, t);
    for (int c = 0; c < 2; ++c) {
      const Eigen::Matrix3d d = sim->rig().cameras[static_cast<std::size_t>(c)].T_robot_camera.linear().transpose() *
                                t.T_robot_camera_true[static_cast<std::size_t>(c)].linear();
      const double ang = Eigen::AngleAxisd(d).angle();
      EXPECT_LE(ang, 0.15 * kDeg + 1e-12);
      if (ang > 1e-9) ++moved;
      EXPECT_EQ(t.T_robot_camera_true[static_cast<std::size_t>(c)].translation(),
                sim->rig().cameras[static_cast<std::size_t>(c)].T_robot_camera.translation());
    }
  }
  EXPECT_GT(moved, 20);
}

TEST(SimRender, NoAllocationPerFrame) {
  ScenarioSpec spec = standing_person(1.5, 1.0);
  spec.people[0].path = {PersonWaypoint{{-2.0, 1.5}, 1.0, 0.0}, PersonWaypoint{{2.5, 1.5}, 1.2, 0.0}};
  auto sim = Simulator::create(spec);
  ASSERT_TRUE(sim);
  std::array<RenderedCamera, 2> out;
  FrameTruth truth;
  sim->allocate(out, truth);
  sim->render(0, out, truth);  // warm-up
  test::AllocationScope scope;
  for (std::int64_t f = 1; f < 40; ++f) sim->render(f, out, truth);
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_EQ(truth.people.size(), 1u);
}

TEST(SimTruth, WalkingSpeedAndTimestamps) {
  ScenarioSpec spec = standing_person(0, 0);
  spec.people[0].path = {PersonWaypoint{{-3.0, 2.0}, 1.0, 0.0}, PersonWaypoint{{3.0, 2.0}, 1.5, 0.0}};
  auto sim = Simulator::create(spec);
  ASSERT_TRUE(sim);
  FrameTruth a, b;
  sim->truth(30, a);
  sim->truth(60, b);
  EXPECT_EQ(b.timestamp.ns - a.timestamp.ns, 1'000'000'000);
  EXPECT_NEAR(b.people[0].position_m.x() - a.people[0].position_m.x(), 1.5, 1e-9);
  EXPECT_DOUBLE_EQ(a.people[0].speed_mps, 1.5);
  EXPECT_EQ(a.events.size(), 0u);
  FrameTruth f0;
  sim->truth(0, f0);
  ASSERT_EQ(f0.events.size(), 1u);
  EXPECT_EQ(f0.events[0], "person 1 enters");
}

TEST(SimCreate, RejectsBadScenarios) {
  ScenarioSpec s = standing_person(2, 0);
  s.rig.intrinsics.k = {-0.5, 0, 0, 0};  // d(theta) turns back before 92.5 deg
  auto r = Simulator::create(s);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, SimErrc::kBadCamera);
  s = standing_person(2, 0);
  s.people[0].path.clear();
  EXPECT_FALSE(Simulator::create(s));
}

}  // namespace
}  // namespace safetyd::sim

// PersonChain on synthetic frames: a ray-cast person (vertical capsule) in front of the geometry tests' stereo rig.
// Truth: the capsule (radius 0.2 m, 1.75 m tall) at (0, y) against the robot's base box (0.70 x 0.60 x 0.45 m,
// centred on the origin): the box face is at y = 0.30, so the true distance is y - 0.20 - 0.30. The arm at zero
// joints is a column of radius 0.10 (joint housings reach 0.20 from the z axis) and lies farther (>= y - 0.40).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <random>
#include <utility>

#include "safety/person_chain.hpp"
#include "tests/chain/chain_test_support.hpp"
#include "tests/support/alloc_counter.hpp"

namespace safetyd::safety {
namespace {

constexpr double kBodyRadius = 0.20;
constexpr double kBaseHalfWidth = 0.30;

double true_distance(double y) { return y - kBodyRadius - kBaseHalfWidth; }

class Scene {
 public:
  Scene() : rig_(test::test_rig()), tables_(tables(rig_)) {
    bg_[0] = vision::test::textured_background({640, 480}, 7);
    bg_[1] = vision::test::textured_background({640, 480}, 11);
  }
  const vision::StereoRig& rig() const { return rig_; }
  // Both frames at body position y (or no body when y is NaN); `visible[c]` false hides it from camera c.
  void render(double y, std::array<bool, 2> visible, std::array<cv::Mat3b, 2>& out) {
    render(Eigen::Vector2d(0.0, y), visible, out);
  }
  // The same with the body at (x, y).
  void render(const Eigen::Vector2d& xy, std::array<bool, 2> visible, std::array<cv::Mat3b, 2>& out) {
    const double y = xy.y();
    for (std::size_t c = 0; c < 2; ++c) {
      bg_[c].copyTo(out[c]);
      if (std::isfinite(y) && visible[c]) {
        test::BodyCapsule body;
        body.xy = xy;
        body.radius = kBodyRadius;
        (void)test::draw_body(out[c], tables_[c], body, cv::Vec3b(40, 60, 170), cv::Vec3b(150, 140, 60));
      }
      rng_.fill(noise_, cv::RNG::NORMAL, 0.0, 1.5);
      out[c].convertTo(wide_, CV_16SC3);
      wide_ += noise_;
      wide_.convertTo(out[c], CV_8UC3);  // saturating
    }
  }

 private:
  // The ray tables of the (fixed) test rig, built once per process.
  static const std::array<test::RayTable, 2>& tables(const vision::StereoRig& rig) {
    static const std::array<test::RayTable, 2> t{test::RayTable(rig.cameras[0]), test::RayTable(rig.cameras[1])};
    return t;
  }
  vision::StereoRig rig_;
  const std::array<test::RayTable, 2>& tables_;
  std::array<cv::Mat3b, 2> bg_;
  cv::RNG rng_{3};
  cv::Mat noise_ = cv::Mat(480, 640, CV_16SC3);
  cv::Mat wide_;
};

// Phase 1 of the background model (frame differencing) is shortened from 2 s to 0.3 s, so that the person who
// appears at kEnter is segmented by the statistical model (a uniform capsule moving toward the camera leaves
// little in a frame difference).
ChainConfig test_config() {
  ChainConfig cfg;
  cfg.perception.background.build_duration_s = 0.3;
  return cfg;
}

PersonChain make_chain(const vision::StereoRig& rig) {
  auto c = PersonChain::create(rig, test_config());
  EXPECT_TRUE(c.has_value());
  return std::move(c).value();
}

const std::array<double, kArmJoints> kZero{};

// From frame kEnter a person walks from y = 3.20 toward the robot at 3 cm per frame (0.9 m/s), then stands still
// at 2.30 m from frame kEnter + 30 on.
constexpr int kEnter = 12;
double walk_y(int f) {
  return f < kEnter ? std::numeric_limits<double>::quiet_NaN() : std::max(2.30, 3.20 - 0.03 * (f - kEnter));
}

TEST(PersonChain, StereoIntervalContainsTheTruthAndStandingStillKeepsIt) {
  Scene scene;
  PersonChain chain = make_chain(scene.rig());
  std::array<cv::Mat3b, 2> fr;
  int located = 0, stereo = 0, within = 0;
  for (int f = 0; f < kEnter + 50; ++f) {
    const double y = walk_y(f);
    scene.render(y, {true, true}, fr);
    const MonoTime t = vision::test::frame_time(f);
    ASSERT_TRUE(chain.process(fr[0], t, fr[1], t, kZero)) << "frame " << f;
    const ChainResult& r = chain.result();
    if (f == 0) {
      EXPECT_FALSE(r.evidence_valid);  // the first frame only initialises the background models
      continue;
    }
    if (std::getenv("CHAIN_DEBUG") != nullptr) {
      for (std::size_t c = 0; c < 2; ++c) {
        const auto& st = r.perception[c];
        std::printf("  cam %zu f %d phase %d fg %u person_blobs %u robot_blobs %u tracks %u box %d %d %d %d\n", c, f,
                    int(st.background.phase), st.background.foreground_pixels, st.person_blobs, st.robot_blobs,
                    st.tracks, st.background.foreground_box.x, st.background.foreground_box.y,
                    st.background.foreground_box.width, st.background.foreground_box.height);
        for (const auto& b : chain.perception(c).blobs())
          std::printf("    blob %d %d %d %d area %d robot %d cls %d\n", b.box.x, b.box.y, b.box.width, b.box.height,
                      b.area, b.robot_area, int(b.cls));
      }
    }
    if (f < kEnter + 4) continue;  // tracks confirmed after a few detections
    ASSERT_EQ(r.persons.size(), 1u) << "frame " << f;
    EXPECT_TRUE(r.evidence_valid) << "frame " << f;
    const PersonEstimate& p = r.persons[0];
    const double truth = true_distance(y);
    ++located;
    if (std::getenv("CHAIN_DEBUG") != nullptr) {
      const auto& tr = chain.perception(0).tracks();
      std::printf("f %d y %.2f truth %.3f lo %.3f nom %.3f hi %.3f cams %d px %.1f %.1f / %.1f %.1f sup0 %s blob %d\n", f, y, truth,
                  p.distance.lower_m, p.distance.nominal_m, p.distance.upper_m, int{p.input.cameras}, p.px[0].x(),
                  p.px[0].y(), p.px[1].x(), p.px[1].y(), tr.empty() ? "-" : vision::to_string(tr[0].support),
                  tr.empty() ? -9 : tr[0].blob);
    }
    EXPECT_LE(p.distance.lower_m, truth) << "frame " << f;
    EXPECT_GE(p.distance.upper_m, truth) << "frame " << f;
    EXPECT_LE(p.input.distance_lo_m, truth);
    EXPECT_TRUE(p.input.has_position);
    // The position box contains the body's near face.
    EXPECT_LE(p.input.position.min_y, y - kBodyRadius);
    if (p.input.cameras == 2) {
      ++stereo;
      // Nominal: the body axis through the head top's silhouette point minus a typical radius. Issue 4's target:
      // within max(0.10 m, 5 %) in 95 % of frames.
      if (std::abs(p.distance.nominal_m - truth) <= std::max(0.10, 0.05 * truth)) ++within;
      EXPECT_NEAR(p.distance.nominal_m, truth, 0.25) << "frame " << f;
    }
  }
  EXPECT_EQ(located, 46);
  EXPECT_GE(stereo, 42);  // standing still from kEnter + 30 on: the track keeps its stereo estimate
  EXPECT_GE(within, static_cast<int>(std::ceil(0.95 * stereo)));
}

TEST(PersonChain, OneCameraBoundNeverAboveTruth) {
  Scene scene;
  PersonChain chain = make_chain(scene.rig());
  std::array<cv::Mat3b, 2> fr;
  int seen = 0;
  for (int f = 0; f < kEnter + 20; ++f) {
    const double y = walk_y(f);
    scene.render(y, {true, false}, fr);  // camera 1 never sees the person (occluded)
    const MonoTime t = vision::test::frame_time(f);
    ASSERT_TRUE(chain.process(fr[0], t, fr[1], t, kZero));
    for (const auto& p : chain.result().persons) {
      ++seen;
      EXPECT_EQ(p.input.cameras, 1u);
      EXPECT_EQ(p.track[1], -1);
      EXPECT_LE(p.distance.lower_m, true_distance(y)) << "frame " << f;
      EXPECT_LE(p.distance.nominal_m, true_distance(y)) << "frame " << f;  // never guesses far
    }
  }
  EXPECT_GE(seen, 14);
}

// A person standing still far out and one near, both cameras seeing them. Truth: the capsule's distance to the base
// box (the arm at zero joints is farther). The lower bound must never exceed it, and far out it must stay within
// the error the geometry states: the depth shortfall of the near end, rho (delta0 + delta1) / parallax (first order:
// the near end's rays are turned toward each other by both angular bounds), plus the radius of the error cone there
// (rho max(delta)), plus the chain's body term (at the floor, where the base is, the stride sphere's stride_reach_m
// around the located head point's vertical) and one column step (kColumnStep, the column a piece of the stretch is
// covered by). delta_i = the pixel bound (doubled for a held pixel, coast_bound_factor) times the lens' angle per
// pixel at the head point. The body there is 4-5 m away: one capsule as wide at its near end as at its far end put
// the bound within a metre of the robot (issue: soak scene).
TEST(PersonChain, StandingPersonFarAndNearGetsABoundWithinTheGeometricError) {
  struct Case {
    Eigen::Vector2d xy;
    bool far;
  };
  const double kBaseHalfLength = 0.35;
  for (const Case& cs : {Case{{0.0, 4.5}, true}, Case{{2.6, 3.2}, true}, Case{{0.0, 1.3}, false}}) {
    Scene scene;
    PersonChain chain = make_chain(scene.rig());
    const ChainConfig& cfg = chain.config();
    std::array<cv::Mat3b, 2> fr;
    // Distance of the capsule (radius 0.2) from the base box (half extents 0.35 x 0.30).
    const double dx = std::max(0.0, std::abs(cs.xy.x()) - kBaseHalfLength);
    const double dy = std::max(0.0, std::abs(cs.xy.y()) - kBaseHalfWidth);
    const double truth = std::hypot(dx, dy) - kBodyRadius;
    // The head point the chain locates: the top of the capsule (1.75 m), on its side toward the rig.
    const Eigen::Vector3d head(cs.xy.x(), cs.xy.y(), 1.75);
    int checked = 0, stereo = 0;
    for (int f = 0; f < kEnter + 24; ++f) {
      const bool present = f >= kEnter;
      scene.render(present ? cs.xy : Eigen::Vector2d(0.0, std::numeric_limits<double>::quiet_NaN()), {true, true},
                   fr);
      const MonoTime t = vision::test::frame_time(f);
      ASSERT_TRUE(chain.process(fr[0], t, fr[1], t, kZero)) << "frame " << f;
      if (f < kEnter + 4) continue;
      const ChainResult& r = chain.result();
      ASSERT_EQ(r.persons.size(), 1u) << "frame " << f;
      const PersonEstimate& p = r.persons[0];
      ++checked;
      EXPECT_LE(p.distance.lower_m, truth) << "frame " << f << " at " << cs.xy.transpose();
      if (!cs.far || p.input.cameras != 2) continue;
      ++stereo;
      std::array<double, 2> delta{};
      std::array<Eigen::Vector3d, 2> c;
      for (std::size_t k = 0; k < 2; ++k) {
        c[k] = scene.rig().cameras[k].T_robot_camera.translation();
        const auto px = test::project(scene.rig(), static_cast<int>(k), head);
        ASSERT_TRUE(px);
        const double bound = cfg.pixel_noise.bound_px * (p.held[k] ? cfg.coast_bound_factor : 1.0);
        delta[k] = bound * *vision::pixel_angle_rad(scene.rig().cameras[k].model, *px);
      }
      const double rho = (head - 0.5 * (c[0] + c[1])).norm();
      const double parallax = std::acos((head - c[0]).normalized().dot((head - c[1]).normalized()));
      // The body term at the floor, where the base is: the stride sphere's reach (stride_reach_m >= body_radius_m).
      const double error =
          rho * (delta[0] + delta[1]) / parallax + rho * std::max(delta[0], delta[1]) + cfg.stride_reach_m + 0.20;
      EXPECT_GE(p.distance.lower_m, truth - error)
          << "frame " << f << " at " << cs.xy.transpose() << " truth " << truth << " error " << error;
    }
    EXPECT_EQ(checked, 20) << cs.xy.transpose();
    if (cs.far) {
      EXPECT_GE(stereo, 15) << cs.xy.transpose();
    }
  }
}

// The point of the capsule's top (hemisphere of radius kBodyRadius centred kBodyHeight - kBodyRadius up, axis at
// (0, y)) that camera c's extreme pixel sees: the tangent point of the highest-elevation ray, on the side toward
// the camera. In the vertical plane through the camera and the axis, with e the tangent ray's elevation, it lies
// r sin(e) in front of the axis and r cos(e) above the hemisphere's centre. Returns (height, elevation).
constexpr double kBodyHeight = 1.75;
std::pair<double, double> head_tangent(const vision::StereoRig& rig, std::size_t c, double y) {
  const Eigen::Vector3d cam = rig.cameras[c].T_robot_camera.translation();
  const double rho = std::hypot(0.0 - cam.x(), y - cam.y());
  const double dz = (kBodyHeight - kBodyRadius) - cam.z();
  const double e = std::atan2(dz, rho) + std::asin(kBodyRadius / std::hypot(rho, dz));
  return {kBodyHeight - kBodyRadius + kBodyRadius * std::cos(e), e};
}

// The one-camera nominal's error stated from geometry. The chain takes camera c's top-pixel ray at height h; the
// ray's true point on the body is at the tangent height z_t, so the range along the floor is off by
// |h - z_t| / tan(e). The body model adds up to 0.15 m (the axis is put through the head point, which lies up to
// the radius in front of the true axis, with body_nominal_radius_m 0.15 instead of the capsule's 0.20: the nominal
// is between 0.15 m nearer and 0.05 m farther than the truth).
double one_camera_tolerance(double h, double z_t, double e) { return 0.15 + std::abs(h - z_t) / std::tan(e); }

// A person stands at 3.2 m seen by both cameras (stereo fixes: the track learns its top pixel's height), then camera
// 1 loses it (occlusion) and it walks to 2.3 m and stands. Every one-camera nominal is the ray at the learnt height
// (NominalSource::kFixedHeight) and within the geometric error above, with the learnt height's error bounded by the
// stereo point's: range x (delta0 + delta1) (delta = pixel bound x angle per pixel at the head; both rays' errors
// move the point at most that much up or down). The last stereo point (the nominal before) stays at 3.2 m: 0.9 m off
// at the end. The bound: lower <= truth <= upper in every frame.
TEST(PersonChain, OneCameraNominalTakesTheRayAtTheTracksStereoHeight) {
  Scene scene;
  PersonChain chain = make_chain(scene.rig());
  const ChainConfig& cfg = chain.config();
  constexpr int kOccluded = kEnter + 16;
  const auto pos = [](int f) {
    if (f < kEnter) return std::numeric_limits<double>::quiet_NaN();
    return f < kOccluded ? 3.20 : std::max(2.30, 3.20 - 0.03 * (f - kOccluded));
  };
  // The learnt height's error bound, from the standing position's head point.
  double height_error = 0.0;
  {
    const auto [z_t, e] = head_tangent(scene.rig(), 0, 3.20);
    const Eigen::Vector3d head(0.0, 3.20 - kBodyRadius * std::sin(e), z_t);
    for (std::size_t k = 0; k < 2; ++k) {
      const auto px = test::project(scene.rig(), static_cast<int>(k), head);
      ASSERT_TRUE(px);
      const double range = (head - scene.rig().cameras[k].T_robot_camera.translation()).norm();
      height_error += range * cfg.pixel_noise.bound_px * *vision::pixel_angle_rad(scene.rig().cameras[k].model, *px);
    }
  }
  std::array<cv::Mat3b, 2> fr;
  int one_camera = 0;
  for (int f = 0; f < kOccluded + 45; ++f) {
    const double y = pos(f);
    scene.render(y, {true, f < kOccluded}, fr);
    const MonoTime t = vision::test::frame_time(f);
    ASSERT_TRUE(chain.process(fr[0], t, fr[1], t, kZero)) << "frame " << f;
    if (f < kEnter + 4) continue;
    const ChainResult& r = chain.result();
    // The person is camera 0's track (camera 1 may briefly report what the person uncovered as it vanished).
    const PersonEstimate* pp = nullptr;
    for (const auto& q : r.persons)
      if (q.track[0] >= 0) {
        ASSERT_EQ(pp, nullptr) << "frame " << f;
        pp = &q;
      }
    ASSERT_NE(pp, nullptr) << "frame " << f;
    const PersonEstimate& p = *pp;
    if (std::getenv("CHAIN_DEBUG") != nullptr)
      for (const auto& q : r.persons)
        std::printf("f %d y %.2f truth %.3f tracks %d %d cams %d lo %.3f nom %.3f hi %.3f src %s h %.3f\n", f, y,
                    true_distance(y), q.track[0], q.track[1], int{q.input.cameras}, q.distance.lower_m,
                    q.distance.nominal_m, q.distance.upper_m, to_string(q.nominal_source), q.nominal_height_m);
    const double truth = true_distance(y);
    EXPECT_LE(p.distance.lower_m, truth) << "frame " << f;
    EXPECT_GE(p.distance.upper_m, truth) << "frame " << f;
    if (f < kOccluded || p.input.cameras != 1) continue;
    ++one_camera;
    EXPECT_EQ(p.nominal_source, NominalSource::kFixedHeight) << "frame " << f;
    const auto [z_t, e] = head_tangent(scene.rig(), 0, y);
    // The learnt height is the head point's, within the stereo error.
    EXPECT_NEAR(p.nominal_height_m, z_t, height_error + 0.02) << "frame " << f;
    const double tol = one_camera_tolerance(p.nominal_height_m, z_t, e);
    EXPECT_NEAR(p.distance.nominal_m, truth, tol) << "frame " << f << " y " << y;
  }
  // The tracker holds camera 1's lost track for a few frames (a held stereo pair); then one camera only.
  EXPECT_GE(one_camera, 30);
}

// Never fixed (camera 1 never sees the person): by default the nominal is the near end (the lower bound); with the
// anthropometric prior (ChainConfig::nominal_prior) the ray at prior_top_height_m, flagged kPrior, within the
// geometric error for the true head height (the capsule is 1.75 m, the prior 1.71 m). The bound is the same.
TEST(PersonChain, NeverFixedTrackNominalIsTheNearEndOrTheFlaggedPrior) {
  for (const bool prior : {false, true}) {
    Scene scene;
    ChainConfig cfg = test_config();
    cfg.nominal_prior = prior;
    auto created = PersonChain::create(scene.rig(), cfg);
    ASSERT_TRUE(created);
    PersonChain chain = std::move(created).value();
    std::array<cv::Mat3b, 2> fr;
    int seen = 0;
    for (int f = 0; f < kEnter + 40; ++f) {
      const double y = walk_y(f);
      scene.render(y, {true, false}, fr);
      const MonoTime t = vision::test::frame_time(f);
      ASSERT_TRUE(chain.process(fr[0], t, fr[1], t, kZero));
      for (const auto& p : chain.result().persons) {
        ++seen;
        const double truth = true_distance(y);
        EXPECT_LE(p.distance.lower_m, truth) << "frame " << f;
        EXPECT_GE(p.distance.upper_m, truth) << "frame " << f;
        if (!prior) {
          EXPECT_EQ(p.nominal_source, NominalSource::kNearEnd) << "frame " << f;
          EXPECT_EQ(p.distance.nominal_m, p.distance.lower_m) << "frame " << f;
          continue;
        }
        EXPECT_EQ(p.nominal_source, NominalSource::kPrior) << "frame " << f;
        EXPECT_DOUBLE_EQ(p.nominal_height_m, cfg.prior_top_height_m);
        const auto [z_t, e] = head_tangent(scene.rig(), 0, y);
        EXPECT_NEAR(p.distance.nominal_m, truth, one_camera_tolerance(cfg.prior_top_height_m, z_t, e))
            << "frame " << f << " y " << y;
      }
    }
    EXPECT_GE(seen, 30) << "prior " << prior;
  }
}

// A global change (the light switched on) rebuilds both cameras' models: the chain reports the rebuild, with its
// duration, from the change frame until phase 1 is over (build_duration_s), and not before or after.
TEST(PersonChain, GlobalChangeIsReportedAsARebuildUntilPhaseOneEnds) {
  Scene scene;
  PersonChain chain = make_chain(scene.rig());
  const double build_s = test_config().perception.background.build_duration_s;
  std::array<cv::Mat3b, 2> fr;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  int f = 0;
  for (; f < 30; ++f) {  // 1 s of the empty scene: past the start-up phase 1 (0.3 s)
    scene.render(nan, {true, true}, fr);
    ASSERT_TRUE(chain.process(fr[0], vision::test::frame_time(f), fr[1], vision::test::frame_time(f), kZero));
  }
  EXPECT_FALSE(chain.result().background_rebuild) << "start-up is not a rebuild";
  const int change = f;
  int rebuilding = 0, last_rebuild = -1;
  for (; f < change + 30; ++f) {
    scene.render(nan, {true, true}, fr);
    for (auto& im : fr) im.convertTo(im, CV_8UC3, 1.5, 20.0);  // the light switched on
    ASSERT_TRUE(chain.process(fr[0], vision::test::frame_time(f), fr[1], vision::test::frame_time(f), kZero));
    if (chain.result().background_rebuild) {
      ++rebuilding;
      last_rebuild = f;
      EXPECT_NEAR(std::chrono::duration<double>(chain.result().rebuild_duration).count(), (f - change) / 30.0, 1e-6) << "frame " << f;
    }
    if (f == change) {
      EXPECT_TRUE(chain.result().background_rebuild) << "the change frame starts the rebuild";
    }
  }
  // Phase 1 runs build_duration_s from the change frame's time: 0.3 s at 30 fps ends at frame change + 9 (the
  // phase switches after the frame whose time reaches it; nanosecond rounding of the frame times may make that
  // the next frame).
  const int end = change + static_cast<int>(std::lround(build_s * 30.0));
  EXPECT_GE(last_rebuild, end);
  EXPECT_LE(last_rebuild, end + 1);
  EXPECT_EQ(rebuilding, last_rebuild - change + 1);
  EXPECT_FALSE(chain.result().background_rebuild);
  // The light switched off again: the scene of the model from before the change, which the models return to
  // (BackgroundParams::return_to_previous_model): a global change, but no rebuild.
  for (int back = f; f < back + 10; ++f) {
    scene.render(nan, {true, true}, fr);
    ASSERT_TRUE(chain.process(fr[0], vision::test::frame_time(f), fr[1], vision::test::frame_time(f), kZero));
    if (f == back) {
      EXPECT_TRUE(chain.result().perception[0].background.returned_to_previous);
      EXPECT_TRUE(chain.result().perception[1].background.returned_to_previous);
    }
    EXPECT_FALSE(chain.result().background_rebuild) << "frame " << f;
  }
}

TEST(PersonChain, ErrorsClearTheResult) {
  Scene scene;
  PersonChain chain = make_chain(scene.rig());
  std::array<cv::Mat3b, 2> fr;
  int f = 0;
  for (; f < kEnter + 10; ++f) {
    scene.render(walk_y(f), {true, true}, fr);
    ASSERT_TRUE(chain.process(fr[0], vision::test::frame_time(f), fr[1], vision::test::frame_time(f), kZero));
  }
  ASSERT_FALSE(chain.result().persons.empty());
  const auto expect_cleared = [&] {
    EXPECT_FALSE(chain.result().evidence_valid);
    EXPECT_TRUE(chain.result().persons.empty());
    EXPECT_FALSE(chain.result().processed_ok[0]);
    EXPECT_FALSE(chain.result().processed_ok[1]);
  };
  // Bad frames: wrong size, wrong type.
  const cv::Mat3b small(240, 320, cv::Vec3b(90, 90, 90));
  auto r = chain.process(small, vision::test::frame_time(f), fr[1], vision::test::frame_time(f), kZero);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), ChainErrc::kBadFrame);
  expect_cleared();
  cv::Mat1b grey(480, 640, static_cast<std::uint8_t>(90));
  r = chain.process(fr[0], vision::test::frame_time(f), grey, vision::test::frame_time(f), kZero);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), ChainErrc::kBadFrame);
  // Bad joints: NaN, outside the plausibility limits (S2 beyond +-94 degrees).
  std::array<double, kArmJoints> q = kZero;
  q[3] = std::numeric_limits<double>::quiet_NaN();
  r = chain.process(fr[0], vision::test::frame_time(f), fr[1], vision::test::frame_time(f), q);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), ChainErrc::kBadJoints);
  expect_cleared();
  q = kZero;
  q[1] = 2.0;
  r = chain.process(fr[0], vision::test::frame_time(f), fr[1], vision::test::frame_time(f), q);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), ChainErrc::kBadJoints);
  // Time not increasing: the last pair's time again, and an older one for camera 1 only.
  r = chain.process(fr[0], vision::test::frame_time(f - 1), fr[1], vision::test::frame_time(f), kZero);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), ChainErrc::kTimeNotIncreasing);
  expect_cleared();
  r = chain.process(fr[0], vision::test::frame_time(f), fr[1], vision::test::frame_time(f - 5), kZero);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), ChainErrc::kTimeNotIncreasing);
  // A good pair afterwards works again.
  scene.render(walk_y(f), {true, true}, fr);
  EXPECT_TRUE(chain.process(fr[0], vision::test::frame_time(f), fr[1], vision::test::frame_time(f), kZero));
}

TEST(PersonChain, CreateRefusesBadConfigAndCalibration) {
  const vision::StereoRig rig = test::test_rig();
  ChainConfig cfg;
  cfg.max_person_speed_mps = -1.0;
  auto c = PersonChain::create(rig, cfg);
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error(), ChainErrc::kBadConfig);
  // A stride reach below the body radius would cover less at the floor than the standing body does.
  ChainConfig stride;
  stride.stride_reach_m = stride.body_radius_m - 0.01;
  c = PersonChain::create(rig, stride);
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error(), ChainErrc::kBadConfig);
  stride.stride_reach_m = std::numeric_limits<double>::infinity();
  c = PersonChain::create(rig, stride);
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error(), ChainErrc::kBadConfig);
  // A nominal radius per stature that is negative or NaN (or more than half the stature: wider than any body).
  for (const double k : {-0.01, 0.51, std::numeric_limits<double>::quiet_NaN()}) {
    ChainConfig nominal;
    nominal.nominal_radius_per_stature = k;
    c = PersonChain::create(rig, nominal);
    ASSERT_FALSE(c) << k;
    EXPECT_EQ(c.error(), ChainErrc::kBadConfig);
  }
  // A camera inside the arm's column.
  vision::StereoRig inside = rig;
  inside.cameras[0].T_robot_camera = Eigen::Translation3d(0.0, 0.0, 1.0) * Eigen::Isometry3d::Identity();
  c = PersonChain::create(inside, ChainConfig{});
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error(), ChainErrc::kBadCalibration);
}

TEST(PersonChain, FillMonitorInputsCopiesTheEvidence) {
  ChainResult r;
  r.evidence_valid = true;
  r.processed_ok = {true, true};
  r.health_ok = {true, false};
  r.health[0].mean_luma = 100.0;
  PersonEstimate p;
  p.input.track_id = 7;
  p.input.distance_lo_m = 1.25;
  ASSERT_TRUE(r.persons.push_back(p));
  r.background_rebuild = true;
  r.rebuild_duration = std::chrono::milliseconds(300);
  MonitorInputs in;
  in.config_checksum = 42;
  fill_monitor_inputs(r, {MonoTime::from_seconds(1.0), MonoTime::from_seconds(1.01)}, in);
  EXPECT_TRUE(in.evidence_valid);
  EXPECT_TRUE(in.cameras[0].processed_ok);
  EXPECT_FALSE(in.cameras[1].health_ok);
  EXPECT_DOUBLE_EQ(in.cameras[0].health.mean_luma, 100.0);
  ASSERT_EQ(in.persons.size(), 1u);
  EXPECT_EQ(in.persons[0].track_id, 7);
  EXPECT_EQ(in.pair_captured_at[1], MonoTime::from_seconds(1.01));
  EXPECT_TRUE(in.background_rebuild);
  EXPECT_EQ(in.rebuild_duration, std::chrono::milliseconds(300));
  EXPECT_EQ(in.config_checksum, 42u);  // not the chain's field
}

// Counts cv::Mat data allocations (cv::fastMalloc does not go through operator new).
class CountingMatAllocator final : public cv::MatAllocator {
 public:
  cv::UMatData* allocate(int dims, const int* sizes, int type, void* data, size_t* step, cv::AccessFlag flags,
                         cv::UMatUsageFlags usage) const override {
    ++count;
    return cv::Mat::getStdAllocator()->allocate(dims, sizes, type, data, step, flags, usage);
  }
  bool allocate(cv::UMatData* u, cv::AccessFlag flags, cv::UMatUsageFlags usage) const override {
    return cv::Mat::getStdAllocator()->allocate(u, flags, usage);
  }
  void deallocate(cv::UMatData* u) const override { cv::Mat::getStdAllocator()->deallocate(u); }
  mutable std::uint64_t count = 0;
};

TEST(PersonChain, SteadyStatePairDoesNotAllocate) {
  Scene scene;
  PersonChain chain = make_chain(scene.rig());
  // Frames prepared up front so that only the chain runs inside the counted scope.
  constexpr int kFrames = kEnter + 24;
  std::vector<std::array<cv::Mat3b, 2>> frames(kFrames);
  for (int f = 0; f < kFrames; ++f)
    scene.render(walk_y(f), {true, f % 7 != 3}, frames[static_cast<std::size_t>(f)]);
  int f = 0;
  for (; f < kEnter + 16; ++f)
    ASSERT_TRUE(chain.process(frames[static_cast<std::size_t>(f)][0], vision::test::frame_time(f),
                              frames[static_cast<std::size_t>(f)][1], vision::test::frame_time(f), kZero));
  ASSERT_FALSE(chain.result().persons.empty());
  CountingMatAllocator counter;
  cv::MatAllocator* previous = cv::Mat::getDefaultAllocator();
  cv::Mat::setDefaultAllocator(&counter);
  std::uint64_t news = 0;
  {
    test::AllocationScope scope;
    for (; f < kFrames; ++f)
      ASSERT_TRUE(chain.process(frames[static_cast<std::size_t>(f)][0], vision::test::frame_time(f),
                                frames[static_cast<std::size_t>(f)][1], vision::test::frame_time(f), kZero));
    news = scope.count();
  }
  cv::Mat::setDefaultAllocator(previous);
  EXPECT_EQ(news, 0u);
  EXPECT_EQ(counter.count, 0u);
  EXPECT_FALSE(chain.result().persons.empty());
}

}  // namespace
}  // namespace safetyd::safety

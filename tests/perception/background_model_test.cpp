#include "vision/background_model.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <random>
#include <vector>

#include "tests/perception/test_support.hpp"

namespace safetyd::vision {
namespace {

using test::frame_time;

cv::Mat1b all_valid(cv::Size s) { return cv::Mat1b(s, static_cast<std::uint8_t>(255)); }

BackgroundModel make(const BackgroundParams& p, cv::Size s) {
  auto m = BackgroundModel::create(p, all_valid(s));
  EXPECT_TRUE(m.has_value());
  return std::move(m).value();
}

int count(const cv::Mat1b& m) { return cv::countNonZero(m); }

TEST(BackgroundModel, RejectsBadParamsAndInput) {
  BackgroundParams bad;
  bad.k_sigma = -1;
  EXPECT_EQ(BackgroundModel::create(bad, all_valid({32, 32})).error(), BackgroundError::kBadParams);
  bad = {};
  bad.update_row_stride = 0;
  EXPECT_EQ(BackgroundModel::create(bad, all_valid({32, 32})).error(), BackgroundError::kBadParams);
  EXPECT_EQ(BackgroundModel::create({}, cv::Mat1b()).error(), BackgroundError::kBadMask);

  BackgroundModel m = make({}, {32, 24});
  cv::Mat1b out;
  EXPECT_EQ(m.process(cv::Mat1b(24, 32), frame_time(0), {}, out).error(), BackgroundError::kBadImageType);
  EXPECT_EQ(m.process(cv::Mat3b(25, 32), frame_time(0), {}, out).error(), BackgroundError::kBadImageSize);
  EXPECT_EQ(m.process(cv::Mat3b(24, 32), frame_time(0), cv::Mat1b(3, 3), out).error(), BackgroundError::kBadMask);
  ASSERT_TRUE(m.process(cv::Mat3b(24, 32, cv::Vec3b(9, 9, 9)), frame_time(1), {}, out));
  EXPECT_EQ(m.process(cv::Mat3b(24, 32, cv::Vec3b(9, 9, 9)), frame_time(1), {}, out).error(),
            BackgroundError::kTimeNotIncreasing);
  EXPECT_EQ(m.process(cv::Mat3b(24, 32, cv::Vec3b(9, 9, 9)), frame_time(0), {}, out).error(),
            BackgroundError::kTimeNotIncreasing);
}

TEST(BackgroundModel, FirstFrameInitialisesAndCannotDetect) {
  BackgroundModel m = make({}, {40, 30});
  cv::Mat1b out;
  const auto s = m.process(cv::Mat3b(30, 40, cv::Vec3b(50, 60, 70)), frame_time(0), {}, out);
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->first_frame);
  EXPECT_EQ(s->phase, BackgroundPhase::kBuilding);
  EXPECT_EQ(count(out), 0);
  EXPECT_FLOAT_EQ(m.mean_at(3, 4, 2), 70.f);
  EXPECT_FLOAT_EQ(m.variance_at(3, 4, 2), 16.f);  // sigma_init^2
}

// Phase 1 is plain frame differencing: a square moved by 10 px changes exactly the symmetric difference of its
// two positions (threshold sqrt(2) k sigma_init = 16 grey levels; the square differs by 150).
TEST(BackgroundModel, PhaseOneIsFrameDifference) {
  const cv::Size size(83, 61);  // odd width: the scalar tail of the vector pass is exercised too
  BackgroundParams p;
  p.frame_diff_lag = 1;  // consecutive frames
  BackgroundModel m = make(p, size);
  cv::Mat1b out;
  cv::Mat3b f(size, cv::Vec3b(50, 50, 50));
  ASSERT_TRUE(m.process(f, frame_time(0), {}, out));
  ASSERT_TRUE(m.process(f, frame_time(1), {}, out));
  EXPECT_EQ(count(out), 0);
  const cv::Rect a(10, 10, 30, 20), b(20, 10, 30, 20);
  cv::Mat3b g = f.clone();
  g(a).setTo(cv::Vec3b(200, 200, 200));
  const auto s1 = m.process(g, frame_time(2), {}, out);
  ASSERT_TRUE(s1);
  EXPECT_EQ(s1->phase, BackgroundPhase::kBuilding);
  EXPECT_EQ(count(out), a.area());
  EXPECT_EQ(cv::countNonZero(out(a)), a.area());
  EXPECT_EQ(s1->foreground_box, a);
  cv::Mat3b h = f.clone();
  h(b).setTo(cv::Vec3b(200, 200, 200));
  ASSERT_TRUE(m.process(h, frame_time(3), {}, out));
  cv::Mat1b expect(size, static_cast<std::uint8_t>(0));
  expect(a).setTo(255);
  cv::Mat1b eb(size, static_cast<std::uint8_t>(0));
  eb(b).setTo(255);
  cv::bitwise_xor(expect, eb, expect);
  EXPECT_EQ(cv::countNonZero(out != expect), 0);
}

// Per-pixel maturity: after 1.5 s of an empty noisy scene (still phase 1, which lasts 2 s), a uniform target
// that appears and stands still is foreground over its whole area, not only while its edges differ from the
// frame 3 back: its pixels learnt more than 8 background samples (1 in 4 rows per frame) and are tested
// against the model. With maturity off, phase 1 is pure frame differencing and the still target vanishes.
TEST(BackgroundModel, MaturePixelsUseTheModelDuringPhaseOne) {
  const cv::Size size(83, 61);
  const cv::Rect target(20, 15, 30, 24);
  for (const int mature : {8, 0}) {
    BackgroundParams p;
    p.mature_updates = mature;
    BackgroundModel m = make(p, size);
    std::mt19937 rng(4);
    const cv::Mat3b scene = test::textured_background(size);
    cv::Mat1b out;
    int f = 0;
    for (; f < 45; ++f) {
      cv::Mat3b img = scene.clone();
      test::add_noise(img, 2.0, rng);
      ASSERT_TRUE(m.process(img, frame_time(f), {}, out));
    }
    for (int k = 0; k < 10; ++k, ++f) {
      cv::Mat3b img = scene.clone();
      img(target).setTo(cv::Vec3b(30, 40, 200));
      test::add_noise(img, 2.0, rng);
      cv::Mat1b protect(size, static_cast<std::uint8_t>(0));
      protect(target).setTo(255);  // the caller's tracked target is not learnt
      const auto st = m.process(img, frame_time(f), protect, out);
      ASSERT_TRUE(st);
      ASSERT_EQ(st->phase, BackgroundPhase::kBuilding);
      ASSERT_FALSE(st->global_change);
    }
    const int inside = cv::countNonZero(out(target));
    if (mature > 0) {
      EXPECT_EQ(inside, target.area());
      EXPECT_LT(cv::countNonZero(out) - inside, size.area() / 50);  // noise false alarms stay rare
    } else {
      EXPECT_LT(inside, target.area() / 20);  // 10 frames after it appeared, frame differencing misses it
    }
  }
}

// The frame difference baseline: with a lag of 3 frames, frame n is compared with frame n - 3.
TEST(BackgroundModel, FrameDifferenceUsesTheConfiguredLag) {
  const cv::Size size(40, 30);
  BackgroundParams p;
  p.frame_diff_lag = 3;
  BackgroundModel m = make(p, size);
  cv::Mat1b out;
  const auto frame = [&](int v) {
    cv::Mat3b f(size, cv::Vec3b(50, 50, 50));
    f(cv::Rect(10, 10, 10, 10)).setTo(cv::Vec3b(static_cast<std::uint8_t>(v), 50, 50));
    return f;
  };
  // Values of a square in frames 0..6; frame n differs from frame n-3 only at n = 4 and 5 (100 vs 50); with a
  // lag of 1, frame 6 (50 vs 100) would differ too.
  const int values[] = {50, 50, 50, 50, 100, 100, 50};
  const bool expect_fg[] = {false, false, false, false, true, true, false};
  for (int n = 0; n < 7; ++n) {
    ASSERT_TRUE(m.process(frame(values[n]), frame_time(n), {}, out));
    EXPECT_EQ(count(out) > 0, expect_fg[n]) << "frame " << n;
  }
}

// Phase 2: per-pixel Gaussian test. Background with sigma = 3 noise; after the model is built the false alarm
// rate follows the Gaussian tail (3 sigma, three channels: about 0.8 %), and a target differing by 40 grey
// levels is found completely.
TEST(BackgroundModel, PhaseTwoDetectsAgainstLearntStatistics) {
  const cv::Size size(160, 120);
  BackgroundParams p;
  p.build_duration_s = 2.0;
  BackgroundModel m = make(p, size);
  const cv::Mat3b bg = test::textured_background(size);
  std::mt19937 rng(1);
  cv::Mat1b out;
  int frame = 0;
  for (; frame < 150; ++frame) {  // 5 s: phase 1 (2 s) and three seconds of phase 2 learning
    cv::Mat3b f = bg.clone();
    test::add_noise(f, 3.0, rng);
    ASSERT_TRUE(m.process(f, frame_time(frame), out.empty() ? cv::Mat1b() : out, out));
  }
  EXPECT_EQ(m.phase(), BackgroundPhase::kDetecting);
  // The learnt sigma is the noise's (truncated at 3 sigma by the selective update: factor 0.97 on variance).
  double var_sum = 0;
  for (int y = 10; y < 110; y += 7)
    for (int x = 10; x < 150; x += 7) var_sum += static_cast<double>(m.variance_at(y, x, 1));
  const double sigma = std::sqrt(var_sum / (15.0 * 20.0));
  EXPECT_NEAR(sigma, 3.0, 0.4);

  cv::Mat3b f = bg.clone();
  const cv::Rect target(50, 40, 30, 40);
  cv::Mat3b roi = f(target);
  roi += cv::Scalar(40, 40, 40);
  test::add_noise(f, 3.0, rng);
  const auto s = m.process(f, frame_time(frame++), cv::Mat1b(), out);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->phase, BackgroundPhase::kDetecting);
  EXPECT_FALSE(s->global_change);
  EXPECT_EQ(cv::countNonZero(out(target)), target.area());
  const int false_alarms = count(out) - target.area();
  const double rate = false_alarms / static_cast<double>(size.area() - target.area());
  EXPECT_LT(rate, 0.03);  // Gaussian tail 0.8 %, plus 8-bit rounding of mean and threshold
}

// Selective update: a target the caller keeps in no_update is never absorbed, however long it stays; the same
// target is absorbed (within a few time constants) when the caller lets the model learn it.
TEST(BackgroundModel, SelectiveUpdateKeepsAStoppedTarget) {
  const cv::Size size(96, 64);
  BackgroundParams p;
  p.time_constant_s = 2.0;
  p.build_duration_s = 0.5;
  const cv::Rect target(30, 20, 20, 30);
  for (const bool protect : {true, false}) {
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    cv::Mat3b bg(size, cv::Vec3b(80, 90, 100));
    int frame = 0;
    for (; frame < 30; ++frame) ASSERT_TRUE(m.process(bg, frame_time(frame), {}, out));
    cv::Mat3b f = bg.clone();
    f(target).setTo(cv::Vec3b(140, 150, 160));
    cv::Mat1b keep(size, static_cast<std::uint8_t>(0));
    if (protect) keep(target).setTo(255);
    for (; frame < 30 + 30 * 20; ++frame) ASSERT_TRUE(m.process(f, frame_time(frame), keep, out));  // 20 s
    if (protect) {
      EXPECT_EQ(cv::countNonZero(out(target)), target.area());
    } else {
      EXPECT_EQ(cv::countNonZero(out(target)), 0);
    }
  }
}

// A slow host sees fewer frames per second. With the camera's nominal frame interval set, each update learns what
// it would at that interval, so a change is learnt in the same number of frames whatever their spacing: the mean
// follows mu_n = x - delta * exp(-n * interval / tau) (exponential forgetting, n updates of every row). Without
// it (time alone), the same 30 frames one second apart are 30 s of learning: the change is absorbed.
TEST(BackgroundModel, SlowFramesLearnNoFasterThanAtTheNominalFrameRate) {
  const cv::Size size(48, 32);
  const cv::Rect target(10, 8, 16, 12);
  const double tau = 2.0, interval = 1.0 / 30.0, delta = 40.0;
  const int slow_frames = 30;
  for (const bool nominal : {true, false}) {
    BackgroundParams p;
    p.time_constant_s = tau;
    p.build_duration_s = 0.5;
    p.update_row_stride = 1;
    p.nominal_frame_interval_s = nominal ? interval : 0.0;
    p.second_mode_step = 0;  // the one-Gaussian's learning rate (a second mode counts updates, not time)
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    const cv::Mat3b bg(size, cv::Vec3b(80, 90, 100));
    int frame = 0;
    // 4 s at 30 fps: past phase 1, and past the first updates' cumulative averaging (1 / (n + 2) < 1 - e^(-1/60)).
    for (; frame < 120; ++frame) ASSERT_TRUE(m.process(bg, frame_time(frame), {}, out));
    ASSERT_EQ(m.phase(), BackgroundPhase::kDetecting);
    cv::Mat3b f = bg.clone();
    f(target).setTo(cv::Vec3b(120, 130, 140));
    const MonoTime t0 = frame_time(frame);
    for (int n = 1; n <= slow_frames; ++n)
      ASSERT_TRUE(m.process(f, t0 + std::chrono::seconds(n), {}, out));                      // one frame per second
    const double learnt = nominal ? delta * (1.0 - std::exp(-slow_frames * interval / tau))  // 15.7 DN
                                  : delta * (1.0 - std::exp(-slow_frames * 1.0 / tau));      // 40.0 DN
    const cv::Vec3b mu = m.mean_image().at<cv::Vec3b>(target.y + target.height / 2, target.x + target.width / 2);
    EXPECT_NEAR(mu[0], 80.0 + learnt, 1.5) << (nominal ? "nominal interval" : "time alone");
    EXPECT_NEAR(mu[2], 100.0 + learnt, 1.5) << (nominal ? "nominal interval" : "time alone");
    // The background around the target is where it was.
    EXPECT_EQ(m.mean_image().at<cv::Vec3b>(1, 1), cv::Vec3b(80, 90, 100));
  }
}

// A covered lens: the cover is a global change (rebuild from the dark frames); the uncovered scene is another one.
// The model from before the cover explains it again, so the model returns to it: a person who stood still
// through the cover, and whose track did not survive it (the caller protects nothing), is foreground at once and
// stays so. Without the return, the rebuilt model learns them in phase 1 (the hazard the return removes).
TEST(BackgroundModel, AnUncoveredLensReturnsToTheModelFromBeforeTheCover) {
  const cv::Size size(96, 64);
  const cv::Rect person(30, 20, 14, 30);
  for (const bool ret : {true, false}) {
    BackgroundParams p;
    p.build_duration_s = 0.5;
    p.return_to_previous_model = ret;
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    const cv::Mat3b bg = test::textured_background(size);
    cv::Mat3b with_person = bg.clone();
    with_person(person).setTo(cv::Vec3b(40, 60, 170));
    cv::Mat1b track(size, static_cast<std::uint8_t>(0));
    track(person).setTo(255);
    const cv::Mat3b covered(size, cv::Vec3b(4, 4, 4));
    int f = 0;
    for (; f < 40; ++f) ASSERT_TRUE(m.process(bg, frame_time(f), {}, out));
    ASSERT_EQ(m.phase(), BackgroundPhase::kDetecting);
    for (; f < 70; ++f) ASSERT_TRUE(m.process(with_person, frame_time(f), track, out));  // walked in, tracked
    EXPECT_EQ(count(out(person)), person.area());
    auto s = m.process(covered, frame_time(f++), {}, out);
    ASSERT_TRUE(s);
    EXPECT_TRUE(s->global_change);
    EXPECT_FALSE(s->returned_to_previous) << "nothing kept yet";
    for (int k = 0; k < 45; ++k, ++f) ASSERT_TRUE(m.process(covered, frame_time(f), {}, out));  // 1.5 s
    s = m.process(with_person, frame_time(f++), {}, out);  // uncovered; the track was lost
    ASSERT_TRUE(s);
    EXPECT_TRUE(s->global_change);
    EXPECT_EQ(s->returned_to_previous, ret);
    EXPECT_EQ(m.phase(), ret ? BackgroundPhase::kDetecting : BackgroundPhase::kBuilding);
    ASSERT_TRUE(m.process(with_person, frame_time(f++), {}, out));
    if (ret) {
      // The next frame shows the person whole, so the caller tracks them again (and protects the track).
      EXPECT_EQ(count(out(person)), person.area()) << "the person is foreground at once";
      EXPECT_LT(count(out) - person.area(), size.area() / 100) << "the rest is background";
      for (int k = 0; k < 60; ++k, ++f) ASSERT_TRUE(m.process(with_person, frame_time(f), track, out));  // 2 s
      EXPECT_EQ(count(out(person)), person.area());
    } else {
      // Phase 1 sees motion only: nothing of the standing person, so nothing to track; then they are learnt.
      int seen = count(out(person));
      for (int k = 0; k < 60; ++k, ++f) {
        ASSERT_TRUE(m.process(with_person, frame_time(f), {}, out));
        seen = std::max(seen, count(out(person)));
      }
      EXPECT_EQ(m.phase(), BackgroundPhase::kDetecting);
      EXPECT_EQ(count(out(person)), 0) << "rebuilt: the person standing still is background";
      EXPECT_LT(seen, person.area() / 10) << "and was never more than a fragment";
    }
  }
}

// A person who walks over the camera fills most of the view at once: a global change, and the rebuilt model
// learns their body. They walk on gradually (each frame changes far less than half), so no second global change
// comes; the place they uncover differs from the rebuilt model, and once the caller tracks it (protecting it from
// learning) it would stay foreground for good: a ghost. The sweep (return_check_frames) finds the kept model
// explaining the frame again and returns to it, so the uncovered room is background; someone who walked in during
// the rebuild and stands still (learnt by the rebuilt model in phase 1) is foreground again.
TEST(BackgroundModel, AGradualReturnOfTheSceneReturnsToTheKeptModel) {
  const cv::Size size(96, 64);
  const int body_cols = 70;                // the body covers columns [0, 70): 73 % of the view
  const cv::Rect stander(78, 20, 10, 30);  // walks in during the rebuild, then stands still
  for (const int check : {30, 0}) {
    BackgroundParams p;
    p.build_duration_s = 0.5;
    p.return_check_frames = check;
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    const cv::Mat3b bg = test::textured_background(size);
    int f = 0;
    for (; f < 40; ++f) ASSERT_TRUE(m.process(bg, frame_time(f), {}, out));
    ASSERT_EQ(m.phase(), BackgroundPhase::kDetecting);
    cv::Mat3b scene = bg.clone();
    scene(cv::Rect(0, 0, body_cols, size.height)).setTo(cv::Vec3b(60, 40, 30));
    auto s = m.process(scene, frame_time(f++), {}, out);
    ASSERT_TRUE(s);
    ASSERT_TRUE(s->global_change);
    scene(stander).setTo(cv::Vec3b(40, 60, 170));
    bool returned = false;
    for (int k = 0; k < 30; ++k, ++f) {  // 1 s over the camera; the rebuild learns the body and the stander
      s = m.process(scene, frame_time(f), {}, out);
      ASSERT_TRUE(s);
      returned = returned || s->returned_to_previous;
    }
    EXPECT_FALSE(returned) << "the body covers most of the view: the kept model does not explain it";
    cv::Mat1b tracked(size, static_cast<std::uint8_t>(0));
    for (int edge = body_cols; edge > 0; ++f) {  // walks on: 5 columns per frame uncovered
      edge = std::max(0, edge - 5);
      scene = bg.clone();
      scene(cv::Rect(0, 0, edge, size.height)).setTo(cv::Vec3b(60, 40, 30));
      scene(stander).setTo(cv::Vec3b(40, 60, 170));
      s = m.process(scene, frame_time(f), tracked, out);
      ASSERT_TRUE(s);
      EXPECT_FALSE(s->global_change);
      returned = returned || s->returned_to_previous;
      if (!returned) tracked(cv::Rect(edge, 0, body_cols - edge, size.height)).setTo(255);  // the caller tracks it
    }
    for (int k = 0; k < 2 * 30 + 2; ++k, ++f) {  // two sweeps: the return comes within them
      s = m.process(scene, frame_time(f), tracked, out);
      ASSERT_TRUE(s);
      returned = returned || s->returned_to_previous;
    }
    const int uncovered = count(out(cv::Rect(0, 0, body_cols, size.height)));
    if (check > 0) {
      EXPECT_TRUE(returned);
      EXPECT_LT(uncovered, body_cols * size.height / 100) << "the uncovered room is background";
      EXPECT_EQ(count(out(stander)), stander.area()) << "the stander is foreground again";
    } else {
      EXPECT_FALSE(returned);
      EXPECT_GT(uncovered, body_cols * size.height * 9 / 10) << "without the sweep the uncovered room stays a ghost";
      EXPECT_EQ(count(out(stander)), 0) << "and the stander was learnt by the rebuild";
    }
  }
}

// The return is only to a model that explains the frame: a new light that stays is rebuilt as usual (and the
// model of the light before it is kept; the sweep does not return to it either), and coming back to that light
// returns to its model.
TEST(BackgroundModel, ReturnsOnlyToAModelThatExplainsTheFrame) {
  const cv::Size size(96, 64);
  BackgroundParams p;
  p.build_duration_s = 0.5;
  BackgroundModel m = make(p, size);
  cv::Mat1b out;
  const cv::Mat3b bg = test::textured_background(size);
  cv::Mat3b light_a, light_b;
  bg.convertTo(light_a, CV_8UC3, 1.5, 20.0);
  bg.convertTo(light_b, CV_8UC3, 0.5, 0.0);
  int f = 0;
  const auto run = [&](const cv::Mat3b& frame, int n) {
    std::vector<BackgroundStep> steps;
    for (int k = 0; k < n; ++k, ++f) {
      auto s = m.process(frame, frame_time(f), {}, out);
      EXPECT_TRUE(s);
      if (s) steps.push_back(*s);
    }
    return steps;
  };
  (void)run(bg, 40);
  auto s = run(light_a, 40);  // a new light: rebuilt (the first model is kept)
  EXPECT_TRUE(s.front().global_change);
  // 40 frames span a whole sweep of the kept model's test (return_check_frames): the old light never explains it.
  ASSERT_GT(40, p.return_check_frames);
  for (const BackgroundStep& st : s) EXPECT_FALSE(st.returned_to_previous);
  EXPECT_EQ(count(out), 0);
  EXPECT_EQ(m.phase(), BackgroundPhase::kDetecting);
  s = run(light_b, 40);  // another one: the first model does not explain it; the model of light A is kept
  EXPECT_TRUE(s.front().global_change);
  EXPECT_FALSE(s.front().returned_to_previous);
  s = run(light_a, 5);  // light A again: back to its model, phase 2 at once
  EXPECT_TRUE(s.front().global_change);
  EXPECT_TRUE(s.front().returned_to_previous);
  EXPECT_EQ(m.phase(), BackgroundPhase::kDetecting);
  EXPECT_EQ(count(out), 0);
  for (std::size_t k = 1; k < s.size(); ++k) EXPECT_FALSE(s[k].global_change);
}

// Frame level: a sudden change of the whole image (a light switched on) is a global change; the model is
// rebuilt from that frame, goes back to phase 1, and the next frame of the new light shows no foreground.
TEST(BackgroundModel, GlobalChangeRebuildsTheModel) {
  const cv::Size size(96, 64);
  BackgroundParams p;
  p.build_duration_s = 0.5;
  BackgroundModel m = make(p, size);
  cv::Mat1b out;
  const cv::Mat3b bg = test::textured_background(size);
  int frame = 0;
  for (; frame < 40; ++frame) ASSERT_TRUE(m.process(bg, frame_time(frame), {}, out));
  ASSERT_EQ(m.phase(), BackgroundPhase::kDetecting);
  cv::Mat3b lit;
  bg.convertTo(lit, CV_8UC3, 1.5, 20.0);
  const auto s = m.process(lit, frame_time(frame++), {}, out);
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->global_change);
  EXPECT_GT(s->changed_pixels, s->valid_pixels / 2);
  EXPECT_EQ(count(out), 0);
  EXPECT_EQ(m.phase(), BackgroundPhase::kBuilding);
  const auto s2 = m.process(lit, frame_time(frame++), {}, out);
  ASSERT_TRUE(s2);
  EXPECT_FALSE(s2->global_change);
  EXPECT_EQ(count(out), 0);
}

// A person standing in a tracked box through a light change that is not one gain across the box (a lamp on the
// left switched off: the new light falls from 1.0 at the right edge to 0.5 at the left, a ramp of 0.125 over the
// box's 24 px). Construction (96x64, textured room, no noise): the box B is 8 px wider than the person P on every
// side and hard-protected from learning, as the pipeline protects a track's box; keep_pixels is P (the caller's
// last foreground). The ring gain around B is right at B's centre and off by up to 0.06 at B's sides, 4-8 grey
// levels on this room, beyond k sigma of a noise-free model. Expected: carrying only the pixels near P (margin
// 4), the person stays foreground and no pixel of B farther than the margin from P is foreground; carrying the
// whole box (keep_margin_px = -1) leaves a halo of carried background beside the person, for contrast.
TEST(BackgroundModel, AGlobalChangeCarriesThePersonNotTheirWholeBox) {
  const cv::Size size(96, 64);
  const cv::Rect person(40, 20, 8, 24), box(32, 12, 24, 40);
  const cv::Mat3b room = test::textured_background(size);
  cv::Mat3b with_person = room.clone();
  with_person(person).setTo(cv::Vec3b(40, 60, 170));
  cv::Mat3b dimmed(size);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      const double g = 0.5 + 0.5 * x / (size.width - 1.0);
      for (int ch = 0; ch < 3; ++ch) dimmed(y, x)[ch] = cv::saturate_cast<std::uint8_t>(with_person(y, x)[ch] * g);
    }
  cv::Mat1b protect(size, static_cast<std::uint8_t>(0));
  protect(box).setTo(255);
  cv::Mat1b seen(size, static_cast<std::uint8_t>(0));
  seen(person).setTo(255);
  cv::Mat1b beside(size, static_cast<std::uint8_t>(0));  // B without P grown by the margin
  beside(box).setTo(255);
  beside(cv::Rect(person.x - 4, person.y - 4, person.width + 8, person.height + 8)).setTo(0);
  const std::array<cv::Rect, 1> keep{box};
  for (const int margin : {4, -1}) {
    SCOPED_TRACE(margin);
    BackgroundParams p;
    p.build_duration_s = 0.5;
    p.keep_margin_px = margin;
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    int frame = 0;
    for (; frame < 40; ++frame) ASSERT_TRUE(m.process(room, frame_time(frame), {}, out));
    ASSERT_EQ(m.phase(), BackgroundPhase::kDetecting);
    for (; frame < 50; ++frame) ASSERT_TRUE(m.process(with_person, frame_time(frame), protect, out, {}, keep, seen));
    ASSERT_EQ(count(out(person)), person.area());
    const auto s = m.process(dimmed, frame_time(frame++), protect, out, {}, keep, seen);
    ASSERT_TRUE(s);
    ASSERT_TRUE(s->global_change);
    int person_fg = 0, beside_fg = 0;
    for (int k = 0; k < 30; ++k) {
      ASSERT_TRUE(m.process(dimmed, frame_time(frame++), protect, out, {}, keep, seen));
      cv::Mat1b b;
      cv::bitwise_and(out, beside, b);
      person_fg = count(out(person));
      beside_fg = count(b);
      if (margin >= 0) {
        EXPECT_EQ(person_fg, person.area()) << "frame " << frame;
        EXPECT_EQ(beside_fg, 0) << "frame " << frame;
      }
    }
    if (margin < 0) {
      EXPECT_EQ(person_fg, person.area());
      EXPECT_GT(beside_fg, count(beside) / 4);  // the halo
    }
  }
  // keep_pixels of another size is refused.
  BackgroundModel m = make(BackgroundParams{}, size);
  cv::Mat1b out;
  EXPECT_FALSE(
      m.process(room, frame_time(0), {}, out, {}, keep, cv::Mat1b(cv::Size(8, 8), static_cast<std::uint8_t>(0))));
}

// A global change with a commissioning reference: the model restarts from the reference carried by the new gain.
// Construction (96x64, textured room, reference = the room with sigma 2): at frame 40 the light falls to 0.6x
// (a gain), a "window" gets 60 grey levels more than the gain gives (light that is not a gain), the arm hides a
// rectangle R (hidden mask) and shows its colour there, and a tracked person stands in box P. The hidden mask
// then leaves R while the arm's edge still shows there for two frames, then the background; R is hard-protected
// from then on, as the pipeline protects a track that sits on a ghost.
// Expected: R is known from the reference, so once the background shows it is never foreground; the window is
// learnt from its first steady sample (no foreground after it); the tracked person stays foreground. With the
// reference rebuild disabled, R's first steady uncovered sample is the arm's edge: a ghost that stays.
TEST(BackgroundModel, RebuildAfterAGlobalChangeStartsFromTheReference) {
  const cv::Size size(96, 64);
  const cv::Rect arm(20, 10, 20, 20), window(60, 40, 20, 15), person(5, 44, 10, 16);
  const cv::Mat3b room = test::textured_background(size);
  cv::Mat3b dim;
  room.convertTo(dim, CV_8UC3, 0.6);
  dim(window) += cv::Scalar::all(60);
  dim(person).setTo(cv::Vec3b(20, 200, 20));
  for (const double limit : {0.5, 0.0}) {
    SCOPED_TRACE(limit);
    BackgroundParams p;
    p.build_duration_s = 0.5;
    p.update_row_stride = 1;  // every row learns every frame: the first steady sample is learnt at once
    p.rebuild_reference_max_mismatch = limit;
    BackgroundModel m = make(p, size);
    ASSERT_TRUE(m.set_reference(room, cv::Mat(size, CV_32FC3, cv::Scalar::all(2.0)), cv::Mat1b()));
    cv::Mat1b out;
    int frame = 0;
    for (; frame < 40; ++frame) ASSERT_TRUE(m.process(room, frame_time(frame), {}, out));
    cv::Mat1b hidden(size, static_cast<std::uint8_t>(0));
    hidden(arm).setTo(255);
    cv::Mat3b with_arm = dim.clone();
    with_arm(arm).setTo(cv::Vec3b(200, 60, 60));
    const std::array<cv::Rect, 1> keep{person};
    const auto s = m.process(with_arm, frame_time(frame++), {}, out, hidden, keep);
    ASSERT_TRUE(s);
    EXPECT_TRUE(s->global_change);
    EXPECT_EQ(s->rebuilt_from_reference, limit > 0.0);
    cv::Mat1b protect(size, static_cast<std::uint8_t>(0));
    protect(person).setTo(255);
    for (int k = 0; k < 2; ++k) ASSERT_TRUE(m.process(with_arm, frame_time(frame++), protect, out));  // arm edge
    protect(arm).setTo(255);
    int arm_fg = 0, window_fg = 0, person_fg = 0;
    for (int k = 0; k < 40; ++k) {
      ASSERT_TRUE(m.process(dim, frame_time(frame++), protect, out));
      arm_fg = count(out(arm));
      window_fg = count(out(window));
      person_fg = count(out(person));
      if (limit > 0.0) {
        EXPECT_EQ(arm_fg, 0) << "frame " << frame;
        EXPECT_EQ(window_fg, 0) << "frame " << frame;
        EXPECT_EQ(person_fg, person.area()) << "frame " << frame;
      }
    }
    if (limit == 0.0) {
      EXPECT_EQ(arm_fg, arm.area());  // the plain rebuild's ghost, for contrast
    }
  }
}

// A frame the reference cannot explain under one gain (the room mirrored: its left-to-right gradient of 90
// grey levels reversed, far beyond k sigma almost everywhere) is rebuilt from the frame, as without a reference.
TEST(BackgroundModel, RebuildIgnoresAReferenceThatNoLongerFits) {
  const cv::Size size(96, 64);
  const cv::Mat3b room = test::textured_background(size);
  BackgroundParams p;
  p.build_duration_s = 0.5;
  p.rebuild_reference_max_mismatch = 0.5;
  BackgroundModel m = make(p, size);
  ASSERT_TRUE(m.set_reference(room, cv::Mat(size, CV_32FC3, cv::Scalar::all(2.0)), cv::Mat1b()));
  cv::Mat1b out;
  int frame = 0;
  for (; frame < 40; ++frame) ASSERT_TRUE(m.process(room, frame_time(frame), {}, out));
  cv::Mat3b changed;
  cv::flip(room, changed, 1);
  const auto s = m.process(changed, frame_time(frame++), {}, out);
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->global_change);
  EXPECT_FALSE(s->rebuilt_from_reference);
  EXPECT_EQ(m.phase(), BackgroundPhase::kBuilding);
}

// The changed share is taken over the pixels believed background: a target covering 60 % of the view that the
// caller already tracks is not a change of light.
TEST(BackgroundModel, LargeTrackedTargetIsNotAGlobalChange) {
  const cv::Size size(100, 50);
  BackgroundParams p;
  p.build_duration_s = 0.2;
  for (const bool tracked : {true, false}) {
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    cv::Mat3b bg(size, cv::Vec3b(80, 90, 100));
    int frame = 0;
    for (; frame < 20; ++frame) ASSERT_TRUE(m.process(bg, frame_time(frame), {}, out));
    cv::Mat3b f = bg.clone();
    const cv::Rect big(0, 0, 60, 50);
    f(big).setTo(cv::Vec3b(10, 20, 200));
    cv::Mat1b keep(size, static_cast<std::uint8_t>(0));
    if (tracked) keep(big).setTo(255);
    const auto s = m.process(f, frame_time(frame), keep, out);
    ASSERT_TRUE(s);
    EXPECT_EQ(s->global_change, !tracked);
    if (tracked) {
      EXPECT_EQ(cv::countNonZero(out(big)), big.area());
    }
  }
}

// Pixels outside the valid mask (outside the image circle) are never foreground and never counted.
TEST(BackgroundModel, InvalidPixelsAreIgnored) {
  const cv::Size size(64, 48);
  cv::Mat1b valid(size, static_cast<std::uint8_t>(0));
  cv::circle(valid, cv::Point(32, 24), 20, cv::Scalar(255), cv::FILLED);
  auto mm = BackgroundModel::create({}, valid);
  ASSERT_TRUE(mm);
  BackgroundModel m = std::move(mm).value();
  cv::Mat1b out;
  cv::Mat3b f(size, cv::Vec3b(50, 50, 50));
  ASSERT_TRUE(m.process(f, frame_time(0), {}, out));
  cv::Mat3b g = f.clone();
  g.setTo(cv::Vec3b(250, 250, 250), valid == 0);  // everything outside the circle changes
  const auto s = m.process(g, frame_time(1), {}, out);
  ASSERT_TRUE(s);
  EXPECT_EQ(count(out), 0);
  EXPECT_EQ(s->changed_pixels, 0u);
  EXPECT_EQ(s->valid_pixels, static_cast<std::uint32_t>(cv::countNonZero(valid)));
}

// The row-strided update keeps the time constant: after a step change of the background, the mean has moved
// by 1 - exp(-t / tau) of the step whatever the stride (the only difference is when each row samples).
TEST(BackgroundModel, StridedUpdateKeepsTheTimeConstant) {
  const cv::Size size(48, 32);
  for (const int stride : {1, 4}) {
    BackgroundParams p;
    p.update_row_stride = stride;
    p.build_duration_s = 0.0;
    p.time_constant_s = 1.0;
    p.k_sigma = 20.0;  // a 10-level step stays "background" so that it is learnt
    p.sigma_init = 2.0;
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    int frame = 0;
    // Enough frames before the step for the cumulative start to give way to the exponential.
    for (; frame < 120; ++frame)
      ASSERT_TRUE(m.process(cv::Mat3b(size, cv::Vec3b(100, 100, 100)), frame_time(frame), {}, out));
    const int step_frame = frame;
    for (; frame < step_frame + 30; ++frame)
      ASSERT_TRUE(m.process(cv::Mat3b(size, cv::Vec3b(110, 110, 110)), frame_time(frame), {}, out));
    // 30 frames = 1 s after the step. A row's exposure to the new value runs from its last update before the
    // step to its last update after it: 30 frames for stride 1, within 30 +- stride frames otherwise.
    const double expected_hi = 100.0 + 10.0 * (1.0 - std::exp(-(30.0 + stride) / 30.0));
    const double expected_lo = 100.0 + 10.0 * (1.0 - std::exp(-(30.0 - stride) / 30.0));
    for (int y = 0; y < size.height; ++y) {
      const double mu = m.mean_at(y, 5, 0);
      EXPECT_LE(mu, expected_hi + 1e-3) << "stride " << stride << " row " << y;
      EXPECT_GE(mu, expected_lo - 1e-3) << "stride " << stride << " row " << y;
    }
  }
}

// Multimodal background (waving branches): the pixels of columns 16..39 switch at random between two states A
// and B, columns 0..15 stay at A. One Gaussian over a 50/50 mixture of 60 and 160 has sigma 50, capped at
// sigma_max 40: k sigma = 120 covers the whole range, so a target of value 110 (between the states) is inside it
// and missed. With the second mode each state keeps its own narrow Gaussian (sensor noise 1.5 here): A and B are
// background, 110 is 50 grey levels from either state (over 8 sigma even at the seed sigma 10) and foreground.
// Width 40 exercises the 16-pixel vector path and the scalar tail. A state seen half the
// time gains 3/4 per update on average at step 2, so it is background after 22 updates (2.8 s at stride 4); 40 s
// (300 updates per pixel) leaves each pixel's random share of the states no room to stay below that. (With 20 s
// at step 1, 3 of the 576 waving pixels were still short of it.)
TEST(BackgroundModel, SecondModeSeparatesABimodalPixelFromATargetBetweenItsStates) {
  const cv::Size size(40, 24);
  const cv::Rect waving(16, 0, 24, 24), still(0, 0, 16, 24);
  const cv::Vec3b a(60, 60, 60), b(160, 160, 160), target(110, 110, 110);
  for (const bool second_mode : {true, false}) {
    BackgroundParams p;
    p.build_duration_s = 0.5;
    p.second_mode_step = second_mode ? 2 : 0;  // 2: the default
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    std::mt19937 rng(11);
    std::normal_distribution<double> noise(0.0, 1.5);
    std::bernoulli_distribution flip(0.3);
    cv::Mat1b state(size, static_cast<std::uint8_t>(0));
    cv::Mat3b f(size);
    int frame = 0, global_changes = 0;
    for (; frame < 30 * 40; ++frame) {  // 40 s of waving, learning everywhere
      for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
          if (waving.contains({x, y}) && flip(rng)) state(y, x) = static_cast<std::uint8_t>(1 - state(y, x));
          const cv::Vec3b& s = state(y, x) != 0 ? b : a;
          for (int ch = 0; ch < 3; ++ch) f(y, x)[ch] = cv::saturate_cast<std::uint8_t>(s[ch] + noise(rng));
        }
      const auto st = m.process(f, frame_time(frame), {}, out);
      ASSERT_TRUE(st);
      global_changes += st->global_change ? 1 : 0;
    }
    EXPECT_EQ(global_changes, 0);
    cv::Mat3b test(size, a);
    ASSERT_TRUE(m.process(test, frame_time(frame++), {}, out));
    EXPECT_EQ(count(out), 0) << "state A, second mode " << second_mode;
    test(waving).setTo(b);
    ASSERT_TRUE(m.process(test, frame_time(frame++), {}, out));
    EXPECT_EQ(count(out), 0) << "state B, second mode " << second_mode;
    // A target over both regions (a third of the image: not a global change), the rest at A.
    const cv::Rect person(8, 4, 24, 14);
    test.setTo(a);
    test(person).setTo(target);
    ASSERT_TRUE(m.process(test, frame_time(frame++), {}, out));
    EXPECT_EQ(count(out(person & still)), (person & still).area());
    // The one-Gaussian model misses the target over the waving pixels (the case the second mode fixes).
    EXPECT_EQ(count(out(person & waving)), second_mode ? (person & waving).area() : 0);
    EXPECT_EQ(count(out), count(out(person)));
  }
}

// Selective update holds for the second mode: a person who stands still for 20 s under the caller's protection
// (hard: a track box; soft: last frame's foreground, not toggling) never becomes a background mode, while the
// same target unprotected does (it is then the background, as the one-mode model also learns it).
TEST(BackgroundModel, StandingTargetNeverBecomesASecondMode) {
  const cv::Size size(48, 32);
  BackgroundParams p;
  p.build_duration_s = 0.5;
  p.second_mode_step = 2;  // the default, set explicitly
  const cv::Rect target(12, 8, 16, 16);
  for (const std::uint8_t protect : {std::uint8_t{255}, std::uint8_t{128}, std::uint8_t{0}}) {
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    const cv::Mat3b bg(size, cv::Vec3b(90, 100, 110));
    int frame = 0;
    for (; frame < 60; ++frame) ASSERT_TRUE(m.process(bg, frame_time(frame), {}, out));
    cv::Mat3b f = bg.clone();
    f(target).setTo(cv::Vec3b(40, 45, 50));
    cv::Mat1b keep(size, static_cast<std::uint8_t>(0));
    keep(target).setTo(protect);
    int missed_frames = 0;
    for (int i = 0; i < 30 * 20; ++i, ++frame) {
      ASSERT_TRUE(m.process(f, frame_time(frame), keep, out));
      if (cv::countNonZero(out(target)) != target.area()) ++missed_frames;
    }
    if (protect != 0) {
      EXPECT_EQ(missed_frames, 0) << "protection " << int{protect};
      EXPECT_EQ(cv::countNonZero(m.mode2_evidence_image()(target)), 0) << "protection " << int{protect};
      EXPECT_EQ(cv::countNonZero(out), target.area());
    } else {
      EXPECT_EQ(cv::countNonZero(out(target)), 0);
    }
  }
}

// A person walking past pixels the detection missed (no protection: learnable) is not learnt as a second mode.
// By the rule in BackgroundParams (evidence + step per matching update, - 1/4 per update on average, background at
// 16), a state becomes background after at least 16 / (step - 1/4) matching updates: 10 at step 2,
// 40 frames at row stride 4. Here the target colour stays 24 frames (0.8 s, 6 updates per row), leaves for 30
// frames and comes back (the next person in the same clothes, or the same one turning back): it must be
// foreground again in every pixel. At step 8 (3 updates) the same walk is learnt, which the test also shows.
TEST(BackgroundModel, PasserByIsNotLearntAsASecondMode) {
  const cv::Size size(48, 32);
  const cv::Rect target(12, 8, 16, 16);
  for (const int step : {2, 8}) {
    BackgroundParams p;
    p.build_duration_s = 0.5;
    p.second_mode_step = step;
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    const cv::Mat3b bg(size, cv::Vec3b(90, 100, 110));
    cv::Mat3b f = bg.clone();
    f(target).setTo(cv::Vec3b(40, 45, 50));
    int frame = 0;
    for (; frame < 30 * 20; ++frame) ASSERT_TRUE(m.process(bg, frame_time(frame), {}, out));  // mode 1 mature
    for (int i = 0; i < 24; ++i, ++frame) ASSERT_TRUE(m.process(f, frame_time(frame), {}, out));
    for (int i = 0; i < 30; ++i, ++frame) ASSERT_TRUE(m.process(bg, frame_time(frame), {}, out));
    EXPECT_EQ(cv::countNonZero(out), 0) << "step " << step;  // the background is still the background
    ASSERT_TRUE(m.process(f, frame_time(frame), {}, out));
    if (step == 2) {
      EXPECT_EQ(cv::countNonZero(out(target)), target.area()) << "step " << step;
    } else {
      EXPECT_LT(cv::countNonZero(out(target)), target.area() / 2) << "step " << step;
    }
  }
}

// A short build phase (the tests start detecting soon) and the second mode at `step`.
BackgroundParams second_mode_params(int step) {
  BackgroundParams p;
  p.build_duration_s = 0.5;
  p.second_mode_step = step;
  return p;
}

// A state that replaced the first (a person standing on pixels the detection missed, so they are learnable) is not
// a second state of the pixel: mode 1 is no longer seen there. BackgroundParams::second_mode_recent closes mode 2
// once mode 1 has not been seen for that many row updates, and the pixel then learns as the paper's one-Gaussian
// model does, so the second mode never absorbs such a target sooner than that model (step 0). Without the gate
// (recent 255: mode 2 usable for 34 s after the last sight of mode 1) the target is background after 10 matching
// updates at step 2 (BackgroundParams' rule), much sooner: the hazard the gate removes.
TEST(BackgroundModel, ReplacingStateIsNotAbsorbedSoonerThanByOneGaussian) {
  const cv::Size size(48, 32);
  const cv::Rect target(12, 8, 16, 16);
  const cv::Mat3b bg(size, cv::Vec3b(90, 100, 110));
  cv::Mat3b f = bg.clone();
  f(target).setTo(cv::Vec3b(40, 45, 50));
  // Frames after the target appears until none of its pixels is foreground (-1: not within 60 s).
  const auto absorbed_after = [&](int step, int recent) {
    BackgroundParams p = second_mode_params(step);
    p.second_mode_recent = recent;
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    int frame = 0;
    for (; frame < 30 * 20; ++frame) EXPECT_TRUE(m.process(bg, frame_time(frame), {}, out));
    for (int i = 0; i < 30 * 60; ++i, ++frame) {
      EXPECT_TRUE(m.process(f, frame_time(frame), {}, out));
      if (count(out(target)) == 0) return i;
    }
    return -1;
  };
  const int one_gaussian = absorbed_after(0, 8);
  ASSERT_GT(one_gaussian, 0);
  const BackgroundParams defaults;
  EXPECT_GE(absorbed_after(defaults.second_mode_step, defaults.second_mode_recent), one_gaussian);
  EXPECT_GE(absorbed_after(2, 8), one_gaussian);
  const int ungated = absorbed_after(2, 255);
  EXPECT_GT(ungated, 0);
  EXPECT_LE(ungated, 4 * 12);  // 10 matching updates at stride 4 (plus the row's phase)
  EXPECT_LT(ungated, one_gaussian);
}

// A colour at mode 1's threshold (a person close to the background, seen in and out of k sigma by sensor noise)
// is one state, not two (BackgroundParams::second_mode_separation): the pixel learns exactly as the paper's
// one-Gaussian model (step 0) does, frame by frame. Without the separation its samples beyond k sigma seed a
// second mode next to the first, and the pixel's classification differs from that model's.
TEST(BackgroundModel, ThresholdStraddlingColourIsNotASecondMode) {
  const cv::Size size(48, 32);
  const cv::Rect target(12, 8, 16, 16);
  // The model's sigma settles at the floor (2): k sigma = 6. The target sits at +6.5 in every channel.
  const auto run = [&](int step, double separation) {
    BackgroundParams p = second_mode_params(step);
    p.second_mode_separation = separation;
    BackgroundModel m = make(p, size);
    cv::Mat1b out;
    std::mt19937 rng(5);
    std::normal_distribution<double> noise(0.0, 1.0);
    cv::Mat3b f(size);
    std::vector<int> fg;
    for (int frame = 0; frame < 30 * 40; ++frame) {
      const bool present = frame >= 30 * 20;
      for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
          const double base = present && target.contains({x, y}) ? 106.5 : 100.0;
          for (int ch = 0; ch < 3; ++ch) f(y, x)[ch] = cv::saturate_cast<std::uint8_t>(base + noise(rng));
        }
      EXPECT_TRUE(m.process(f, frame_time(frame), {}, out));
      if (present) fg.push_back(count(out(target)));
    }
    return fg;
  };
  const std::vector<int> one_gaussian = run(0, 0.7);
  const BackgroundParams defaults;
  EXPECT_EQ(run(defaults.second_mode_step, defaults.second_mode_separation), one_gaussian);
  EXPECT_EQ(run(2, 0.7), one_gaussian);
  EXPECT_NE(run(2, 0.0), one_gaussian);
  const auto total = [](const std::vector<int>& v) { return std::accumulate(v.begin(), v.end(), 0LL); };
  EXPECT_GT(total(one_gaussian), 0);  // the target straddles the threshold: partly foreground
}

// The flicker counter of a pixel rises by flicker_step per toggle of the caller's mask inside the box, up to
// flicker_cap, and nowhere else (the header's definition). An odd-sized image and box exercise both the 16-pixel
// and the per-pixel path; enough toggles reach the cap.
TEST(BackgroundModel, TogglesRaiseTheFlickerCounterInsideTheBoxUpToTheCap) {
  const cv::Size size(53, 29);
  const cv::Rect box(3, 2, 41, 23);
  BackgroundParams p;
  p.flicker_step = 40;
  p.flicker_cap = 100;
  p.flicker_dynamic = 50;
  BackgroundModel m = make(p, size);
  std::mt19937 rng(7);
  std::bernoulli_distribution on(0.5);
  cv::Mat1b prev(size, static_cast<std::uint8_t>(0)), cur(size);
  cv::Mat1i toggles(size, 0);
  for (int k = 0; k < 4; ++k) {
    for (int y = 0; y < size.height; ++y)
      for (int x = 0; x < size.width; ++x) cur(y, x) = static_cast<std::uint8_t>(on(rng) ? 1 + (x % 200) : 0);
    for (int y = box.y; y < box.y + box.height; ++y)
      for (int x = box.x; x < box.x + box.width; ++x) toggles(y, x) += (prev(y, x) != 0) != (cur(y, x) != 0);
    m.add_toggles(prev, cur, box);
    cur.copyTo(prev);
  }
  int capped = 0, mismatches = 0;
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      const int expected = std::min(p.flicker_cap, p.flicker_step * toggles(y, x));
      capped += expected == p.flicker_cap;
      mismatches += m.flicker_image()(y, x) != expected;
    }
  EXPECT_EQ(mismatches, 0);
  EXPECT_GT(capped, 50);  // the cap is reached (3 or 4 toggles of 4)
}

// A pixel the model has never seen (hidden by the arm when the model was made) learns from its first sight, unless
// the caller marks it kFirstSightProtect (a tracked person beside it may be standing in it): it then stays unseen.
// The mark changes nothing for pixels already seen (their statistics equal an unmarked run's).
TEST(BackgroundModel, FirstSightProtectionKeepsAnUnseenPixelUnseenAndNothingElse) {
  const cv::Size size(64, 48);
  const cv::Rect arm(20, 10, 12, 16);
  const cv::Mat3b room = test::textured_background(size);
  cv::Mat3b with_arm = room.clone();
  with_arm(arm).setTo(cv::Vec3b(120, 120, 120));
  cv::Mat3b with_head = room.clone();
  with_head(arm).setTo(cv::Vec3b(40, 45, 60));  // the arm has gone; someone's head is where it was
  cv::Mat1b hidden(size, static_cast<std::uint8_t>(0));
  hidden(arm).setTo(255);
  BackgroundParams p;
  BackgroundModel plain = make(p, size), marked = make(p, size);
  cv::Mat1b out_plain, out_marked;
  ASSERT_TRUE(plain.process(with_arm, frame_time(0), {}, out_plain, hidden));
  ASSERT_TRUE(marked.process(with_arm, frame_time(0), {}, out_marked, hidden));
  EXPECT_EQ(marked.state_image()(arm.y, arm.x), 0);  // unseen
  cv::Mat1b none(size, static_cast<std::uint8_t>(0));
  cv::Mat1b mark(size, BackgroundModel::kFirstSightProtect);
  for (int f = 1; f <= 2 * p.update_row_stride; ++f) {
    ASSERT_TRUE(plain.process(with_head, frame_time(f), none, out_plain));
    ASSERT_TRUE(marked.process(with_head, frame_time(f), mark, out_marked));
  }
  int plain_unseen = 0, marked_unseen = 0, differing_seen = 0;
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      const bool in_arm = arm.contains(cv::Point(x, y));
      plain_unseen += plain.state_image()(y, x) == 0;
      marked_unseen += marked.state_image()(y, x) == 0;
      if (!in_arm)
        for (int ch = 0; ch < 3; ++ch)
          differing_seen += plain.mean_at(y, x, ch) != marked.mean_at(y, x, ch) ||
                            plain.variance_at(y, x, ch) != marked.variance_at(y, x, ch);
    }
  EXPECT_EQ(plain_unseen, 0);                                      // the head was learnt at first sight
  EXPECT_EQ(marked_unseen, arm.area());                            // with the mark, never
  EXPECT_EQ(differing_seen, 0);                                    // and nothing else changed
  EXPECT_NEAR(plain.mean_at(arm.y + 3, arm.x + 3, 2), 60.0, 1.0);  // plain: the head is the background now
}

}  // namespace
}  // namespace safetyd::vision

#include "vision/perception.hpp"

#include <gtest/gtest.h>

#include <functional>
#include <random>

#include "tests/perception/test_support.hpp"

namespace safetyd::vision {
namespace {

const cv::Scalar kTorso(40, 60, 190), kHead(120, 150, 200);

struct Sequence {
  Kb4CameraD cam = test::lens185();
  cv::Mat3b background = test::textured_background({640, 480});
  std::mt19937 rng{3};
  cv::Mat3b frame;
  cv::Mat1b truth;

  // Background with sensor noise, an optional target, an optional global gain (light level).
  void render(const cv::Rect* target, double gain = 1.0) {
    background.convertTo(frame, CV_8UC3, gain);
    truth.create(480, 640);
    truth.setTo(0);
    if (target != nullptr) {
      cv::Mat3b t(480, 640);
      frame.copyTo(t);
      test::draw_target(t, &truth, *target, kTorso * gain, kHead * gain);
      t.copyTo(frame);
    }
    test::add_noise(frame, 2.0, rng);
  }
};

PerceptionPipeline make(const Kb4CameraD& cam, PerceptionParams p = {}) {
  auto pp = PerceptionPipeline::create(cam, p);
  EXPECT_TRUE(pp);
  return std::move(pp).value();
}

double iou(const cv::Mat1b& a, const cv::Mat1b& b) {
  const int inter = cv::countNonZero(a & b);
  const int uni = cv::countNonZero(a | b);
  return uni == 0 ? 1.0 : static_cast<double>(inter) / uni;
}

cv::Mat1b person_pixels(const PerceptionPipeline& p) {
  cv::Mat m;
  cv::compare(p.foreground(), 255, m, cv::CMP_EQ);
  return m;
}

const Track* track_over(const PerceptionPipeline& p, const cv::Rect& r) {
  for (const Track& t : p.tracks())
    if ((t.box & r).area() > r.area() / 2) return &t;
  return nullptr;
}

TEST(Perception, RejectsBadInput) {
  Sequence s;
  PerceptionPipeline p = make(s.cam);
  s.render(nullptr);
  EXPECT_EQ(p.process(cv::Mat1b(480, 640), test::frame_time(0), {}).error(), PerceptionError::kBadFrame);
  EXPECT_EQ(p.process(cv::Mat3b(240, 320), test::frame_time(0), {}).error(), PerceptionError::kBadFrame);
  EXPECT_EQ(p.process(s.frame, test::frame_time(0), cv::Mat1b(3, 3)).error(), PerceptionError::kBadRobotMask);
  ASSERT_TRUE(p.process(s.frame, test::frame_time(0), {}));
  EXPECT_EQ(p.process(s.frame, test::frame_time(0), {}).error(), PerceptionError::kTimeNotIncreasing);
  PerceptionParams bad;
  bad.blobs.min_area_px = 0;
  EXPECT_EQ(PerceptionPipeline::create(s.cam, bad).error(), PerceptionError::kBadParams);
  Kb4Params<double> cp = s.cam.params();
  cp.fx = 0;
  EXPECT_EQ(PerceptionPipeline::create(Kb4CameraD(cp), {}).error(), PerceptionError::kBadCamera);
}

// A person present and walking slowly (1 px per frame, about 0.3 m/s at 3 m) from the first frame: frame 0
// only initialises the model; frame differencing over its 3-frame baseline finds them by frame 3, one track
// follows them from then on; once the model is built (phase 2) the final mask is their silhouette.
TEST(Perception, PersonPresentFromTheFirstFrameIsTrackedAtOnce) {
  Sequence s;
  PerceptionPipeline p = make(s.cam);
  std::uint32_t id = 0;
  for (int f = 0; f < 150; ++f) {
    const cv::Rect r(180 + f, 150, 26, 70);
    s.render(&r);
    const auto st = p.process(s.frame, test::frame_time(f), {});
    ASSERT_TRUE(st) << f;
    EXPECT_EQ(st->detection_valid, f > 0);
    EXPECT_FALSE(st->background.global_change);
    if (f < 3) continue;
    const Track* t = track_over(p, r);
    ASSERT_NE(t, nullptr) << "frame " << f;
    if (id == 0) id = t->id;
    EXPECT_EQ(t->id, id) << "frame " << f;
    if (f > 90) {
      EXPECT_EQ(st->background.phase, BackgroundPhase::kDetecting);
      EXPECT_GT(iou(person_pixels(p), s.truth), 0.9) << "frame " << f;
    }
  }
}

// A person who walks in and stands still for 20 s stays in the foreground and keeps their track: the
// selective update never absorbs them.
TEST(Perception, PersonStandingStillTwentySecondsStaysDetected) {
  Sequence s;
  PerceptionPipeline p = make(s.cam);
  int f = 0;
  for (; f < 90; ++f) {  // empty room, 3 s: the model is built
    s.render(nullptr);
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {}));
  }
  const cv::Rect stop(300, 140, 26, 70);
  std::uint32_t id = 0;
  for (int k = 0; k < 30; ++k, ++f) {  // walks in
    const cv::Rect r(stop.x - 2 * (30 - k), stop.y, stop.width, stop.height);
    s.render(&r);
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {}));
  }
  for (int k = 0; k < 20 * 30; ++k, ++f) {  // stands 20 s
    s.render(&stop);
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {}));
    const Track* t = track_over(p, stop);
    ASSERT_NE(t, nullptr) << f;
    if (id == 0) id = t->id;
    ASSERT_EQ(t->id, id);
    if (k % 60 == 0) {
      EXPECT_GT(iou(person_pixels(p), s.truth), 0.9) << "after " << k / 30.0 << " s";
    }
  }
  EXPECT_GT(iou(person_pixels(p), s.truth), 0.9);
}

// Light switched on while a person stands near: the frame is a global change (model rebuilt, reported), the
// person's track is kept with the same id through the rebuild and afterwards.
TEST(Perception, LightSwitchKeepsTheStandingPersonsTrack) {
  Sequence s;
  PerceptionPipeline p = make(s.cam);
  int f = 0;
  for (; f < 90; ++f) {
    s.render(nullptr);
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {}));
  }
  const cv::Rect stop(330, 150, 26, 70);
  for (int k = 0; k < 30; ++k, ++f) {
    const cv::Rect r(stop.x - 2 * (30 - k), stop.y, stop.width, stop.height);
    s.render(&r);
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {}));
  }
  for (int k = 0; k < 30; ++k, ++f) {
    s.render(&stop);
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {}));
  }
  const Track* before = track_over(p, stop);
  ASSERT_NE(before, nullptr);
  const std::uint32_t id = before->id;
  bool changed = false;
  for (int k = 0; k < 10 * 30; ++k, ++f) {  // light on (gain 1.4) for 10 s
    s.render(&stop, 1.4);
    const auto st = p.process(s.frame, test::frame_time(f), {});
    ASSERT_TRUE(st);
    if (k == 0) {
      EXPECT_TRUE(st->background.global_change);
      changed = true;
    } else {
      EXPECT_FALSE(st->background.global_change) << k;
    }
    const Track* t = track_over(p, stop);
    ASSERT_NE(t, nullptr) << "frame " << k << " after the switch";
    EXPECT_EQ(t->id, id);
  }
  EXPECT_TRUE(changed);
}

// Commissioning reference (the empty workspace, recorded under another light: gain 0.8): a person standing
// still from the very first frame is invisible to frame differencing, but against the reference they are
// foreground on frame 0 already and keep one track for 2 s. Truth: the drawn target.
TEST(Perception, StillPersonFromTheFirstFrameIsFoundAgainstTheReference) {
  Sequence s;
  PerceptionPipeline p = make(s.cam);
  cv::Mat ref;
  s.background.convertTo(ref, CV_32FC3, 0.8);
  const cv::Mat sigma(480, 640, CV_32FC3, cv::Scalar::all(2.0 * 0.8));
  ASSERT_TRUE(p.set_reference(ref, sigma, cv::Mat1b()));
  const cv::Rect stand(300, 150, 26, 70);
  std::uint32_t id = 0;
  for (int f = 0; f < 60; ++f) {
    s.render(&stand);
    const auto st = p.process(s.frame, test::frame_time(f), {});
    ASSERT_TRUE(st) << f;
    EXPECT_TRUE(st->detection_valid) << f;
    EXPECT_FALSE(st->background.global_change) << f;
    EXPECT_GT(iou(person_pixels(p), s.truth), 0.9) << "frame " << f;
    const Track* t = track_over(p, stand);
    ASSERT_NE(t, nullptr) << "frame " << f;
    if (id == 0) id = t->id;
    EXPECT_EQ(t->id, id) << "frame " << f;
  }
  // Without the reference the same still person is learnt as background (the limitation the reference lifts).
  PerceptionPipeline q = make(s.cam);
  for (int f = 0; f < 60; ++f) {
    s.render(&stand);
    ASSERT_TRUE(q.process(s.frame, test::frame_time(f), {}));
  }
  EXPECT_LT(iou(person_pixels(q), s.truth), 0.1);
}

// Light switched while a person stands still since the first frame (found against the reference): the frame is a
// global change, the model is rebuilt, and the person's statistics are carried to the new light through their
// track box, so they stay foreground (not only tracked) right after the switch, while frame differencing
// alone could not see them.
TEST(Perception, LightSwitchCarriesTheStillPersonsPixels) {
  Sequence s;
  PerceptionPipeline p = make(s.cam);
  cv::Mat ref;
  s.background.convertTo(ref, CV_32FC3);
  ASSERT_TRUE(p.set_reference(ref, cv::Mat(480, 640, CV_32FC3, cv::Scalar::all(2.0)), cv::Mat1b()));
  const cv::Rect stand(340, 160, 26, 70);
  int f = 0;
  for (; f < 30; ++f) {
    s.render(&stand);
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {}));
  }
  const Track* before = track_over(p, stand);
  ASSERT_NE(before, nullptr);
  const std::uint32_t id = before->id;
  int changes = 0;
  for (int k = 0; k < 45; ++k, ++f) {  // light dimmed to 0.6 for 1.5 s
    s.render(&stand, 0.6);
    const auto st = p.process(s.frame, test::frame_time(f), {});
    ASSERT_TRUE(st);
    changes += st->background.global_change ? 1 : 0;
    if (k == 0) continue;  // the rebuild frame itself has no classification
    const Track* t = track_over(p, stand);
    ASSERT_NE(t, nullptr) << k;
    EXPECT_EQ(t->id, id) << k;
    EXPECT_GT(iou(person_pixels(p), s.truth), 0.8) << "frame " << k << " after the switch";
  }
  EXPECT_EQ(changes, 1);
}

// Robot self-filter: motion inside the robot mask is labelled robot (128 in the mask) and never becomes a
// person track; a person beside it still does.
TEST(Perception, RobotMaskedMotionIsRobotNotPerson) {
  Sequence s;
  PerceptionPipeline p = make(s.cam);
  cv::Mat1b robot(480, 640, static_cast<std::uint8_t>(0));
  robot(cv::Rect(250, 250, 120, 60)).setTo(255);
  for (int f = 0; f < 120; ++f) {
    s.render(nullptr);
    // The arm: a bright bar sweeping inside its mask.
    cv::rectangle(s.frame, cv::Rect(255 + (f % 40) * 2, 260, 30, 40), cv::Scalar(230, 230, 225), cv::FILLED);
    const cv::Rect person(200 + f, 140, 26, 70);
    if (f >= 60) {
      cv::Mat3b t = s.frame.clone();
      test::draw_target(t, nullptr, person, kTorso, kHead);
      t.copyTo(s.frame);
    }
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), robot));
    for (const Track& t : p.tracks()) EXPECT_EQ((t.box & cv::Rect(250, 250, 120, 60)).area(), 0) << f;
    if (f > 70) {
      EXPECT_NE(track_over(p, person), nullptr) << f;
      EXPECT_EQ(cv::countNonZero(p.foreground()(cv::Rect(250, 250, 120, 60)) == 255), 0);
    }
  }
}

// Nothing outside the image circle is ever foreground.
TEST(Perception, IgnoresChangesOutsideTheImageCircle) {
  Sequence s;
  PerceptionPipeline p = make(s.cam);
  for (int f = 0; f < 60; ++f) {
    s.render(nullptr);
    s.frame(cv::Rect(0, 0, 40, 40)).setTo(cv::Vec3b(static_cast<std::uint8_t>(f * 4), 0, 0));
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {}));
    EXPECT_EQ(cv::countNonZero(p.foreground()), 0);
    EXPECT_EQ(p.tracks().size(), 0u);
  }
}

// Fail closed at the arm: a person who walks up to the arm and stands partly in front of it (inside the robot
// mask) stays a confirmed person track on the pixels outside the mask, in every frame, and never an artefact.
TEST(Perception, PersonTouchingAndOccludingTheArmStaysAPerson) {
  Sequence s;
  PerceptionPipeline p = make(s.cam);
  const cv::Rect arm(300, 200, 60, 120);
  cv::Mat1b robot(480, 640, static_cast<std::uint8_t>(0));
  robot(arm).setTo(255);
  for (int f = 0; f < 200; ++f) {
    s.render(nullptr);
    cv::rectangle(s.frame, arm, cv::Scalar(200, 200, 205), cv::FILLED);  // the arm
    // Walks in from the left until it overlaps the arm by 12 px, then stands there.
    const int x = std::min(180 + 2 * std::max(0, f - 80), arm.x - 26 + 12);
    const cv::Rect person(x, 210, 26, 70);
    if (f >= 80) {
      cv::Mat3b t = s.frame.clone();
      test::draw_target(t, nullptr, person, kTorso, kHead);
      t.copyTo(s.frame);
    }
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), robot));
    if (f >= 84) {
      const cv::Rect outside = person & cv::Rect(0, 0, arm.x, 480);
      const Track* t = track_over(p, outside);
      ASSERT_NE(t, nullptr) << f;
      EXPECT_TRUE(t->confirmed) << f;
      EXPECT_FALSE(t->artefact) << f;
    }
  }
}

// A static object that keeps changing its look in place (a blinking screen) is not a person: its tracks become
// artefacts and none stays as a confirmed person track (the stale "merged" track that never expired, issue 5).
TEST(Perception, BlinkingScreenLeavesNoPersonTrack) {
  Sequence s;
  PerceptionPipeline p = make(s.cam);
  const cv::Rect screen(420, 150, 30, 20);
  int person_tracks_late = 0;
  for (int f = 0; f < 600; ++f) {
    s.render(nullptr);
    const bool bright = f >= 40 && (f / 45) % 2 == 1;  // 1.5 s on, 1.5 s off
    cv::rectangle(s.frame, screen, bright ? cv::Scalar(235, 235, 235) : cv::Scalar(40, 40, 40), cv::FILLED);
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {}));
    if (f >= 480)
      for (const Track& t : p.tracks())
        if (t.confirmed && !t.artefact && (t.box & screen).area() > 0) ++person_tracks_late;
  }
  EXPECT_EQ(person_tracks_late, 0);
}

// --- Session 6: objects that are not people (issues #3 and #5) ---------------------------------------------

// Confirmed person tracks (what the chain turns into persons) overlapping `r`.
int person_tracks_over(const PerceptionPipeline& p, const cv::Rect& r) {
  int n = 0;
  for (const Track& t : p.tracks())
    if (t.confirmed && !t.artefact && (t.box & r).area() > 0) ++n;
  return n;
}

// Commissioning reference the way config::ReferenceRecorder makes it: per pixel and channel the mean and the
// standard deviation of the recorded frames of the empty workspace.
void record_reference(Sequence& s, int frames, const std::function<void(int)>& draw, cv::Mat& mean, cv::Mat& sigma) {
  cv::Mat sum(480, 640, CV_64FC3, cv::Scalar::all(0)), sum2(480, 640, CV_64FC3, cv::Scalar::all(0)), f64;
  for (int f = 0; f < frames; ++f) {
    s.render(nullptr);
    draw(f);
    s.frame.convertTo(f64, CV_64FC3);
    sum += f64;
    sum2 += f64.mul(f64);
  }
  cv::Mat m = sum / frames, var = sum2 / frames - m.mul(m), sd;
  var = cv::max(var, 0.0);
  cv::sqrt(var, sd);
  m.convertTo(mean, CV_32FC3);
  sd.convertTo(sigma, CV_32FC3);
}

// A screen that blinks (2 s on, 2 s off) and was seen doing so while the empty workspace was commissioned (on
// for 0.5 s of the 2 s) is never a person, from its first toggle on: the reference's spread there (two levels
// 195 apart, a quarter of the time on: sigma 195 sqrt(0.25 * 0.75) = 84) is beyond what one Gaussian of the
// model holds (sigma_max 40: the bright state lies 146 levels, more than k sigma_max, from the mean), so its
// pixels are dynamic background. A person who walks in
// beside it and stands still for 20 s keeps one confirmed person track throughout (selective update).
TEST(Perception, ScreenBlinkingDuringCommissioningIsNeverAPersonButAStandingPersonIs) {
  Sequence s;
  const cv::Rect screen(420, 150, 30, 20);
  const auto draw_screen = [&](int f) {
    const bool bright = ((f + 45) / 60) % 2 == 0;  // on 0-14, off 15-74, on 75-134, ...
    cv::rectangle(s.frame, screen, bright ? cv::Scalar(235, 235, 235) : cv::Scalar(40, 40, 40), cv::FILLED);
  };
  cv::Mat mean, sigma;
  record_reference(s, 60, draw_screen, mean, sigma);
  PerceptionPipeline p = make(s.cam);
  ASSERT_TRUE(p.set_reference(mean, sigma, cv::Mat1b()));
  const cv::Rect stop(360, 150, 26, 70);  // 34 px left of the screen
  std::uint32_t id = 0;
  int screen_persons = 0;
  for (int f = 0; f < 90 + 30 + 20 * 30; ++f) {
    const bool walking = f >= 90 && f < 120, standing = f >= 120;
    const cv::Rect r = walking ? cv::Rect(stop.x - 3 * (120 - f), stop.y, stop.width, stop.height) : stop;
    s.render(walking || standing ? &r : nullptr);
    draw_screen(f);
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {})) << f;
    screen_persons += person_tracks_over(p, screen);
    if (standing) {
      const Track* t = track_over(p, stop);
      ASSERT_NE(t, nullptr) << "frame " << f;
      EXPECT_TRUE(t->confirmed && !t->artefact) << "frame " << f;
      if (id == 0) id = t->id;
      EXPECT_EQ(t->id, id) << "frame " << f;
    }
  }
  EXPECT_EQ(screen_persons, 0);
}

// "Text": two light rows, two dark rows.
void draw_poster(cv::Mat3b& img, const cv::Rect& r) {
  for (int y = r.y; y < r.y + r.height; ++y)
    img(cv::Rect(r.x, y, r.width, 1)).setTo((y - r.y) % 4 < 2 ? cv::Vec3b(140, 145, 150) : cv::Vec3b(50, 55, 60));
}

// A textured poster lit by a lamp that is switched on and off (gain 1.6) is the background under another light,
// not an object: every gradient of the blob is the model's times one gain. No person track is ever made of it.
TEST(Perception, PosterLitByALampIsNotAPerson) {
  Sequence s;
  const cv::Rect poster(140, 300, 50, 36);
  draw_poster(s.background, poster);
  PerceptionPipeline p = make(s.cam);
  int persons = 0;
  for (int f = 0; f < 600; ++f) {
    s.render(nullptr);
    const bool lamp = f >= 120 && (f / 90) % 2 == 0;  // on from 4 s, 3 s on / 3 s off
    if (lamp) {
      cv::Mat roi = s.frame(poster);
      roi.convertTo(roi, -1, 1.6);
    }
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {})) << f;
    persons += person_tracks_over(p, poster);
  }
  EXPECT_EQ(persons, 0);
}

// Holding needs positive evidence. With the relit test off, the lit poster becomes a track; once the lamp is off
// the track's pattern still correlates with the poster (correlation ignores gain), but its place is the
// background model again: the track is not held, it is an artefact (it never travelled) and it expires.
TEST(Perception, TrackWhosePlaceShowsTheBackgroundIsNotHeld) {
  Sequence s;
  const cv::Rect poster(140, 300, 50, 36);
  draw_poster(s.background, poster);
  PerceptionParams params;
  params.relit_min_ncc = 0.0;
  PerceptionPipeline p = make(s.cam, params);
  bool tracked = false;
  for (int f = 0; f < 300; ++f) {
    s.render(nullptr);
    if (f >= 120 && f < 180) {  // lamp on for 2 s
      cv::Mat roi = s.frame(poster);
      roi.convertTo(roi, -1, 1.6);
    }
    ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {})) << f;
    if (f == 179) tracked = person_tracks_over(p, poster) > 0;  // without the test it is taken for an object
    if (f >= 182) {
      EXPECT_EQ(person_tracks_over(p, poster), 0) << "frame " << f;
    }
    if (f >= 180 + 3 * 30) {
      for (const Track& t : p.tracks()) EXPECT_EQ((t.box & poster).area(), 0) << "frame " << f;
    }
  }
  EXPECT_TRUE(tracked);
}

// A person stands still from the first frame (no reference: the model is built with them in it), then walks
// away after 5 s. The place they stood then differs from the model (a ghost); 1 s after they left it holds no
// person track. (Leaving after 1 s, while the model still builds, leaves a ghost track until phase 2: open.)
TEST(Perception, GhostLeftByAPersonWhoLeavesIsNotAPerson) {
  for (const int leave : {150}) {
    Sequence s;
    PerceptionPipeline p = make(s.cam);
    const cv::Rect stand(300, 150, 26, 70);
    int ghost_persons = 0, first = -1;
    for (int f = 0; f < leave + 300; ++f) {
      const int dx = f < leave ? 0 : 3 * (f - leave);  // leaves to the right at 3 px per frame
      const cv::Rect r(stand.x + dx, stand.y, stand.width, stand.height);
      s.render(r.x < 640 ? &r : nullptr);
      ASSERT_TRUE(p.process(s.frame, test::frame_time(f), {})) << f;
      if (f >= leave + 30 && person_tracks_over(p, stand) > 0) {
        ++ghost_persons;
        if (first < 0) first = f;
      }
    }
    EXPECT_EQ(ghost_persons, 0) << "left after frame " << leave << ", first at frame " << first;
  }
}

}  // namespace
}  // namespace safetyd::vision

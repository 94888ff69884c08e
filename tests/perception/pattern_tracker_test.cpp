#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include <opencv2/imgproc.hpp>

#include "tests/perception/test_support.hpp"
#include "vision/blobs.hpp"
#include "vision/pattern.hpp"
#include "vision/tracker.hpp"

namespace safetyd::vision {
namespace {

constexpr double kPi = std::numbers::pi;

// Renders an upright textured board (0.5 m wide, from 0.3 m to 1.2 m above the camera) facing the camera at
// horizontal distance `dist` and azimuth `az`, by tracing every pixel's ray through the camera model.
// Texture: bright top third ("head"), vertical stripes below.
void render_board(const Kb4CameraD& cam, double az, double dist, cv::Mat3b& img, cv::Mat1b& mask) {
  img.create(cam.height(), cam.width());
  img.setTo(cv::Vec3b(100, 100, 100));
  mask.create(cam.height(), cam.width());
  mask.setTo(0);
  const Eigen::Vector3d n(std::cos(az), std::sin(az), 0.0), eu(-std::sin(az), std::cos(az), 0.0);
  for (int y = 0; y < cam.height(); ++y) {
    for (int x = 0; x < cam.width(); ++x) {
      const auto ray = cam.unproject(Eigen::Vector2d(x, y));
      if (!ray) continue;
      const double c = n.dot(*ray);
      if (c <= 1e-6) continue;
      const Eigen::Vector3d p = (dist / c) * *ray;
      const double u = p.dot(eu), v = p.z();
      if (std::abs(u) > 0.25 || v < 0.3 || v > 1.2) continue;
      std::uint8_t g;
      if (v > 0.9) g = 230;
      else g = (static_cast<int>(std::floor((u + 0.25) / 0.1)) % 2 == 0) ? 40 : 160;
      img(y, x) = cv::Vec3b(g, g, g);
      mask(y, x) = 255;
    }
  }
}

PatternExtractor extractor(const Kb4CameraD& cam) {
  auto e = PatternExtractor::create(cam, PatternParams{});
  EXPECT_TRUE(e);
  return std::move(e).value();
}

double mean_rows(const Pattern& p, int r0, int r1) {
  double s = 0;
  int n = 0;
  for (int j = r0; j < r1; ++j)
    for (int i = 0; i < kPatternWidth; ++i) {
      const auto k = static_cast<std::size_t>(j * kPatternWidth + i);
      if (p.mask[k] != 1) continue;
      s += p.grey[k];
      ++n;
    }
  return n > 0 ? s / n : 0.0;
}

// The unwarped pattern undoes the fisheye's rotation: the same board seen at three azimuths gives the same
// upright representative image (head on top), which the raw fisheye crops do not.
TEST(Pattern, UnwarpedImageIsUprightAtEveryAzimuth) {
  const Kb4CameraD cam = test::lens185();
  const PatternExtractor pe = extractor(cam);
  Pattern ref;
  for (const double az_deg : {0.0, 90.0, 217.0}) {
    cv::Mat3b img;
    cv::Mat1b mask;
    render_board(cam, az_deg * kPi / 180.0, 1.5, img, mask);
    // The blob as the pipeline sees it: its centroid and extreme pixels span the view.
    auto be = BlobExtractor::create(img.size(), BlobParams{});
    ASSERT_TRUE(be);
    ASSERT_TRUE(be->extract(mask, cv::Rect(0, 0, img.cols, img.rows), img, cv::Mat1b()));
    ASSERT_EQ(be->blobs().size(), 1u);
    const Blob& blob = be->blobs()[0];
    ASSERT_GT(blob.area, 200);
    const cv::Rect box = blob.box;
    const auto view = pe.view_for(blob.centroid, blob.extremes.data(), blob.extremes.size());
    ASSERT_TRUE(view);
    Pattern p;
    pe.sample(img, mask, *view, p);
    // Head (bright, top) above the striped body.
    EXPECT_GT(mean_rows(p, 0, kPatternHeight / 6), 200.0) << az_deg;
    EXPECT_LT(mean_rows(p, kPatternHeight / 2, kPatternHeight), 140.0) << az_deg;
    // The view looks at the board's azimuth, above the horizon.
    PatternFeatures f;
    PatternExtractor::set_features(*view, {230.f, 230.f, 230.f}, static_cast<float>(box.area()), f);
    const double daz = std::remainder(static_cast<double>(f.azimuth) - az_deg * kPi / 180.0, 2 * kPi);
    EXPECT_NEAR(daz, 0.0, 0.05) << az_deg;
    EXPECT_LT(static_cast<double>(f.incidence), kPi / 2);
    if (az_deg == 0.0) {
      ref = p;
    } else {
      EXPECT_GT(PatternExtractor::ncc(ref, p), 0.9) << az_deg;
    }
  }
}

TEST(Pattern, NccProperties) {
  Pattern a;
  for (std::size_t k = 0; k < a.grey.size(); ++k) {
    a.grey[k] = static_cast<std::uint8_t>((k * 37) % 200 + 20);
    a.mask[k] = 1;
  }
  Pattern inv = a, flat = a, shifted = a;
  for (std::size_t k = 0; k < a.grey.size(); ++k) {
    inv.grey[k] = static_cast<std::uint8_t>(255 - a.grey[k]);
    flat.grey[k] = 90;
    shifted.grey[k] = static_cast<std::uint8_t>(a.grey[k] / 2 + 30);  // gain and offset (light change)
  }
  EXPECT_NEAR(PatternExtractor::ncc(a, a), 1.0, 1e-5);
  EXPECT_NEAR(PatternExtractor::ncc(a, inv), -1.0, 1e-5);
  EXPECT_NEAR(PatternExtractor::ncc(a, shifted), 1.0, 1e-2);
  EXPECT_EQ(PatternExtractor::ncc(a, flat), 0.f);
}

TEST(Pattern, RejectsRegionsOutsideTheImageCircle) {
  const Kb4CameraD cam = test::lens185();
  const PatternExtractor pe = extractor(cam);
  EXPECT_EQ(pe.view_for(cv::Rect(0, 0, 5, 5)).error(), PatternError::kOutsideImageCircle);
  EXPECT_EQ(pe.view_for(cv::Rect(10, 10, 0, 5)).error(), PatternError::kBadInput);
  // Straight up (image centre): the "up" direction is undefined there and the view falls back to the image.
  EXPECT_TRUE(pe.view_for(cv::Rect(310, 230, 20, 20)).has_value());
  Kb4Params<double> bad = cam.params();
  bad.fx = -1;
  EXPECT_EQ(PatternExtractor::create(Kb4CameraD(bad), {}).error(), PatternError::kBadCamera);
}

// ---------------------------------------------------------------------------------------------------------
// Tracker on synthetic scenes: targets drawn into a background image, blobs and patterns built from them.

struct Scene {
  Kb4CameraD cam = test::lens185();
  PatternExtractor pe = extractor(cam);
  cv::Mat3b background = test::textured_background({640, 480});
  cv::Mat3b image;
  cv::Mat1b mask;
  BlobExtractor::Blobs blobs;
  BlobPatterns patterns;

  void begin() {
    image = background.clone();
    mask.create(480, 640);
    mask.setTo(0);
    blobs.clear();
    patterns.clear();
  }
  // Draws a target and, when `detected`, reports it as a blob.
  void target(const cv::Rect& r, const cv::Scalar& torso, const cv::Scalar& head, bool detected = true) {
    cv::Mat1b m(480, 640, static_cast<std::uint8_t>(0));
    test::draw_target(image, &m, r, torso, head);
    mask |= m;
    if (!detected) return;
    add_blob(r, torso);
  }
  void add_blob(const cv::Rect& r, const cv::Scalar& colour) {
    Blob b;
    b.box = r;
    b.area = r.area();
    b.centroid = cv::Point2f(static_cast<float>(r.x) + 0.5f * static_cast<float>(r.width - 1),
                             static_cast<float>(r.y) + 0.5f * static_cast<float>(r.height - 1));
    b.mean_bgr = {static_cast<float>(colour[0]), static_cast<float>(colour[1]), static_cast<float>(colour[2])};
    ASSERT_TRUE(blobs.push_back(b));
    BlobPattern* bp = patterns.emplace_slot();
    ASSERT_NE(bp, nullptr);
    pending_.push_back(r);
  }
  // Patterns are sampled once the whole frame is drawn.
  void finish() {
    for (std::size_t i = 0; i < pending_.size(); ++i) {
      const auto view = pe.view_for(pending_[i]);
      patterns[i].valid = view.has_value();
      if (!view) continue;
      pe.sample(image, mask, *view, patterns[i].pattern);
      PatternExtractor::set_features(*view, blobs[i].mean_bgr, static_cast<float>(blobs[i].area),
                                     patterns[i].pattern.features);
    }
    pending_.clear();
  }
  std::vector<cv::Rect> pending_;
};

Tracker make_tracker(TrackerParams p = {}) {
  auto t = Tracker::create(p);
  EXPECT_TRUE(t);
  return std::move(t).value();
}

const cv::Scalar kRed(40, 40, 200), kBlue(200, 60, 30), kSkin(120, 150, 200), kDark(30, 30, 30);

TEST(Tracker, FollowsOneMovingTargetWithOneId) {
  Scene s;
  Tracker tr = make_tracker();
  std::uint32_t id = 0;
  for (int f = 0; f < 40; ++f) {
    s.begin();
    s.target(cv::Rect(200 + 3 * f, 150, 24, 60), kRed, kSkin);
    s.finish();
    ASSERT_TRUE(tr.update(s.blobs, s.patterns, s.image, s.pe, test::frame_time(f), false));
    ASSERT_EQ(tr.tracks().size(), 1u);
    if (f == 0) id = tr.tracks()[0].id;
    EXPECT_EQ(tr.tracks()[0].id, id);
    EXPECT_EQ(tr.tracks()[0].confirmed, f >= 1);
  }
  EXPECT_NEAR(tr.tracks()[0].velocity.x, 90.f, 5.f);  // 3 px per frame at 30 fps
  EXPECT_NEAR(tr.tracks()[0].velocity.y, 0.f, 5.f);
}

// Two people cross: while they overlap the segmentation gives one blob; afterwards each track is on its own
// person again (pixel and feature likelihoods tell them apart).
TEST(Tracker, KeepsIdentitiesThroughACrossing) {
  Scene s;
  Tracker tr = make_tracker();
  std::uint32_t id_a = 0, id_b = 0;
  for (int f = 0; f < 60; ++f) {
    s.begin();
    const cv::Rect a(180 + 4 * f, 160, 24, 60), b(420 - 4 * f, 166, 24, 56);
    const bool overlap = (a & cv::Rect(b.x - 4, b.y, b.width + 8, b.height)).area() > 0;
    s.target(a, kRed, kSkin, !overlap);
    s.target(b, kBlue, kDark, !overlap);
    if (overlap) s.add_blob(a | b, (kRed + kBlue) * 0.5);
    s.finish();
    ASSERT_TRUE(tr.update(s.blobs, s.patterns, s.image, s.pe, test::frame_time(f), false));
    if (f == 5) {
      ASSERT_EQ(tr.tracks().size(), 2u);
      for (const Track& t : tr.tracks()) (t.centroid.x < 300 ? id_a : id_b) = t.id;
    }
  }
  ASSERT_NE(id_a, 0u);
  ASSERT_EQ(tr.tracks().size(), 2u);
  for (const Track& t : tr.tracks()) {
    EXPECT_EQ(t.support, TrackSupport::kDetected);
    // After the crossing A (red, moving right) is on the right.
    EXPECT_EQ(t.id, t.centroid.x > 300 ? id_a : id_b) << t.centroid;
  }
}

// Full occlusion shorter than the timeout: the track coasts and takes the person back; longer: it is dropped.
TEST(Tracker, SurvivesOcclusionForTheConfiguredTime) {
  for (const double gap_s : {1.0, 3.0}) {
    Scene s;
    Tracker tr = make_tracker();  // occlusion_timeout_s = 2
    std::uint32_t id = 0;
    const int gap = static_cast<int>(gap_s * 30);
    for (int f = 0; f < 20 + gap + 10; ++f) {
      s.begin();
      const cv::Rect r(200 + 2 * f, 150, 24, 60);
      const bool hidden = f >= 20 && f < 20 + gap;
      if (!hidden) s.target(r, kRed, kSkin);
      s.finish();
      ASSERT_TRUE(tr.update(s.blobs, s.patterns, s.image, s.pe, test::frame_time(f), false));
      if (f == 10) id = tr.tracks()[0].id;
      if (hidden && f < 20 + 55) {
        ASSERT_EQ(tr.tracks().size(), 1u) << f;
        EXPECT_EQ(tr.tracks()[0].support, TrackSupport::kCoasting);
      }
    }
    ASSERT_EQ(tr.tracks().size(), 1u);
    if (gap_s < 2.0) {
      EXPECT_EQ(tr.tracks()[0].id, id);
    } else {
      EXPECT_NE(tr.tracks()[0].id, id);
    }
  }
}

// A target walks in from the left over 10 frames (f = 0..9, detected) and stops at `stop` (24 x 60).
void walk_in_to(Scene& s, Tracker& tr, const cv::Rect& stop, int& f) {
  for (; f < 10; ++f) {
    s.begin();
    s.target(cv::Rect(stop.x - 3 * (10 - f), stop.y, 24, 60), kRed, kSkin);
    s.finish();
    ASSERT_TRUE(tr.update(s.blobs, s.patterns, s.image, s.pe, test::frame_time(f), false));
  }
}

// A person who stops while only frame differencing runs gives no blob; the track is held as long as the
// image still shows them (here 60 s), and released once they are gone.
TEST(Tracker, HoldsAStoppedUndetectedPersonWhileTheyAreThere) {
  Scene s;
  Tracker tr = make_tracker();
  const cv::Rect stop(260, 150, 24, 60);
  int f = 0;
  walk_in_to(s, tr, stop, f);
  const std::uint32_t id = tr.tracks()[0].id;
  for (; f < 10 + 60 * 30; ++f) {
    s.begin();
    s.target(stop, kRed, kSkin, /*detected=*/false);
    s.finish();
    ASSERT_TRUE(tr.update(s.blobs, s.patterns, s.image, s.pe, test::frame_time(f), false));
    ASSERT_EQ(tr.tracks().size(), 1u) << f;
    ASSERT_EQ(tr.tracks()[0].id, id);
    ASSERT_EQ(tr.tracks()[0].support, TrackSupport::kHeld) << f;
  }
  // Gone: the background shows; the track coasts for the occlusion timeout and is removed.
  const int gone = f;
  for (; f < gone + 90; ++f) {
    s.begin();
    s.finish();
    ASSERT_TRUE(tr.update(s.blobs, s.patterns, s.image, s.pe, test::frame_time(f), false));
    if (f == gone) {
      ASSERT_EQ(tr.tracks().size(), 1u);
      EXPECT_EQ(tr.tracks()[0].support, TrackSupport::kCoasting);
    }
  }
  EXPECT_EQ(tr.tracks().size(), 0u);
}

// The hold test's positive evidence comes from pixels that are not the robot. A place the robot mask covers shows
// the arm, which (standing still) matches its own image and is no sign of a person: a track whose pattern lies
// wholly on it is not held, coasts and is removed after the occlusion timeout. A person the arm hides in part is
// still held by the part that shows.
TEST(Tracker, HoldsOnlyOnPixelsThatAreNotTheRobot) {
  const cv::Rect stop(260, 150, 24, 60);
  for (const bool whole : {true, false}) {
    Scene s;
    TrackerParams p;
    Tracker tr = make_tracker(p);
    int f = 0;
    walk_in_to(s, tr, stop, f);
    ASSERT_EQ(tr.tracks().size(), 1u);
    cv::Mat1b robot(480, 640, static_cast<std::uint8_t>(0));
    const cv::Rect margin(stop.x - 8, stop.y - 8, stop.width + 16, stop.height + 16);
    robot(whole ? margin : cv::Rect(margin.x, margin.y, margin.width, margin.height / 2)).setTo(255);
    const int covered = f;
    const int timeout_frames = static_cast<int>(p.occlusion_timeout_s * 30.0);
    for (; f < covered + timeout_frames + 10; ++f) {
      s.begin();
      s.target(stop, kRed, kSkin, /*detected=*/false);  // the image stays as it was: the arm standing still
      s.finish();
      ASSERT_TRUE(tr.update(s.blobs, s.patterns, s.image, s.pe, test::frame_time(f), false, cv::Mat(), cv::Mat(),
                            robot));
      if (!whole) {
        ASSERT_EQ(tr.tracks().size(), 1u) << f;
        ASSERT_EQ(tr.tracks()[0].support, TrackSupport::kHeld) << f;
      } else if (f == covered) {
        ASSERT_EQ(tr.tracks().size(), 1u);
        EXPECT_EQ(tr.tracks()[0].support, TrackSupport::kCoasting);
      }
    }
    if (whole) {
      EXPECT_EQ(tr.tracks().size(), 0u);
    }
  }
  Scene s;
  Tracker tr = make_tracker();
  s.begin();
  s.finish();
  EXPECT_EQ(tr.update(s.blobs, s.patterns, s.image, s.pe, test::frame_time(0), false, cv::Mat(), cv::Mat(),
                      cv::Mat1b(10, 10, static_cast<std::uint8_t>(0)))
                .error(),
            TrackerError::kBadInput)
      << "a robot mask of another size";
}

// A person is not an artefact because their pixels flicker: one who ranged widely stays a person even when their
// largest extent came from a merged blob and they never got far from where they were born (session 13, the soak
// scene: a person reported for 27 s became an "artefact" while walking toward the robot). A fragment flickering in
// place stays an artefact.
TEST(Tracker, APersonWhoRangedIsNoArtefactWhenTheirPixelsFlicker) {
  for (const bool walks : {true, false}) {
    Scene s;
    Tracker tr = make_tracker();
    const int w = 24, h = 60, y = 200;
    int f = 0;
    const auto frame = [&](const cv::Rect& box, float dyn) {
      s.begin();
      s.target(box, kRed, kSkin);
      s.blobs[0].dynamic_share = dyn;
      s.finish();
      ASSERT_TRUE(tr.update(s.blobs, s.patterns, s.image, s.pe, test::frame_time(f++), false));
    };
    const int x0 = 300;
    // Close to the lens for a moment, in place: its blob grows to 180 px and back (the largest extent).
    for (int k = 0; k < 5; ++k) frame(cv::Rect(x0, y, w, h), 0.f);
    for (int k = 0; k <= 20; ++k) {
      const int g = 6 * (10 - std::abs(10 - k));  // 0 .. 60 .. 0
      frame(cv::Rect(x0 - g, y - g, w + 2 * g, h + 2 * g), 0.f);
    }
    // Walks 80 px to one side and 80 px to the other (never 90 px, half that extent, from the origin), or jitters
    // by 3 px; then flickers (dynamic share 0.9) while it keeps going.
    for (int k = 0; k <= 80; k += 4) frame(cv::Rect(x0 - (walks ? k : k % 3), y, w, h), 0.f);
    for (int k = -80; k <= 80; k += 4) frame(cv::Rect(x0 + (walks ? k : k % 3), y, w, h), k > 40 ? 0.9f : 0.f);
    ASSERT_EQ(tr.tracks().size(), 1u);
    EXPECT_EQ(tr.tracks()[0].artefact, !walks) << (walks ? "the person who ranged" : "the fragment in place");
  }
}

TEST(Tracker, ReportsOverflowAndBadInput) {
  Scene s;
  Tracker tr = make_tracker();
  s.begin();
  for (int i = 0; i < 40; ++i) s.target(cv::Rect(120 + (i % 10) * 40, 100 + (i / 10) * 70, 20, 50), kRed, kSkin);
  s.finish();
  const auto st = tr.update(s.blobs, s.patterns, s.image, s.pe, test::frame_time(0), false);
  ASSERT_TRUE(st);
  EXPECT_EQ(tr.tracks().size(), Tracker::kMaxTracks);
  EXPECT_EQ(st->overflow, 40u - Tracker::kMaxTracks);
  BlobPatterns none;
  EXPECT_EQ(tr.update(s.blobs, none, s.image, s.pe, test::frame_time(1), false).error(), TrackerError::kBadInput);
  EXPECT_EQ(tr.update(s.blobs, s.patterns, s.image, s.pe, test::frame_time(0), false).error(),
            TrackerError::kTimeNotIncreasing);
  TrackerParams bad;
  bad.occlusion_timeout_s = 0;
  EXPECT_EQ(Tracker::create(bad).error(), TrackerError::kBadParams);
}

}  // namespace
}  // namespace safetyd::vision

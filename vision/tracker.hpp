// Tracking moving targets (paper, section II): blobs of consecutive frames are matched by combining a
// pixel-similarity likelihood (normalised cross-correlation of the unwarped representative images) with a
// feature-similarity likelihood (position, angular size, brightness, chromaticity).
//
// What keeps a track alive in a frame ("support"):
//   detected  a blob was matched to it;
//   merged    it was not matched but a matched blob covers its predicted box (people crossing, partial
//             occlusion): it follows its prediction and keeps its pattern;
//   held      no blob, but its representative image still matches the image at its place: a person who stopped
//             (frame differencing in phase 1 sees nothing) or was absorbed by a rebuilt model is still there;
//   coasting  nothing: full occlusion. The track survives `occlusion_timeout_s` on its prediction.
// Capacity is fixed (kMaxTracks); blobs that find no free slot are counted as overflow, never silently lost.
#pragma once

#include <cmath>
#include <cstdint>

#include <opencv2/core.hpp>

#include "core/clock.hpp"
#include "core/expected.hpp"
#include "core/fixed_vector.hpp"
#include "vision/blobs.hpp"
#include "vision/pattern.hpp"

namespace safetyd::vision {

enum class TrackerError : std::uint8_t { kBadParams, kBadInput, kTimeNotIncreasing };
[[nodiscard]] const char* to_string(TrackerError e) noexcept;

enum class TrackSupport : std::uint8_t { kDetected, kMerged, kHeld, kCoasting };
[[nodiscard]] const char* to_string(TrackSupport s) noexcept;

struct TrackerParams {
  // A track with no support at all (full occlusion) is kept this long on its prediction.
  double occlusion_timeout_s = 2.0;
  // NCC between a track's representative image and the image at its place that keeps an undetected track.
  // A person's silhouette against the background correlates above 0.9 with itself under new light (NCC is
  // invariant to gain and offset); against the bare background well below.
  double hold_ncc = 0.7;
  // The hold test searches shifts of up to this many pattern samples (of 16 x 32) around the last view.
  int hold_search = 3;
  // Detections before a track is confirmed; only confirmed tracks may be merged, held or coast.
  int confirm_hits = 2;
  // Feature likelihood widths: centroid distance in units of the track's diagonal, log size ratio (angular
  // width/height), brightness in grey levels, chromaticity.
  double sigma_position = 0.5;
  double sigma_log_size = 0.5;
  double sigma_brightness = 30.0;
  double sigma_chroma = 0.05;
  // Pixel likelihood exp(-(1 - ncc) / ncc_scale).
  double ncc_scale = 0.3;
  // Pairs below this combined likelihood are not matched.
  double min_likelihood = 1e-4;
  // Smoothing of the velocity estimate (share of the newest measurement) and its decay time without detection.
  double velocity_gain = 0.5;
  double velocity_decay_s = 0.5;
  // A track whose blob has at least this share of flickering pixels (see BackgroundParams::flicker_*) is a
  // blinking screen or similar, not a person: it is never held by its pattern and not protected from learning.
  double artefact_dynamic_share = 0.5;
  // ... provided it has not travelled more than this share of its largest size since it was born.
  double artefact_max_travel = 0.5;
  // An unmatched, never-travelled track whose predicted box lies at least this share inside a blob an artefact
  // track claimed is that artefact too (it was born before the flicker was known).
  double artefact_inherit_cover = 0.8;
  // A matched blob this much larger than its track while another track's prediction lies inside it is a group.
  double group_area_ratio = 1.3;
  // Share of a track's predicted box that a matched blob must cover for the track to count as merged.
  double merge_cover = 0.3;
  // Positive evidence for holding: NCC ignores gain and offset, so the pattern of a screen still "matches" the
  // screen switched off, and a ghost's pattern matches the background it was. A hold candidate whose place lies
  // within the background model (|i - mu| <= k sigma) in at least this share of its pattern's samples shows
  // the background, not an object: it is not held, and if it never travelled it is an artefact (it was the
  // background under another light all along). A person standing still is not absorbed (selective update), so
  // their place keeps differing from the model.
  double absent_share = 0.9;

  [[nodiscard]] bool valid() const noexcept;
};

struct Track {
  std::uint32_t id = 0;
  bool confirmed = false;
  TrackSupport support = TrackSupport::kDetected;
  cv::Rect box;
  cv::Point2f centroid;
  cv::Point2f velocity;  // px/s
  float area = 0.f;
  MonoTime born{};
  MonoTime last_detected{};
  MonoTime last_supported{};
  std::uint32_t hits = 0;
  float travel_px = 0.f;  // largest distance from where it was born
  // Bounding box of every centroid it had; its diagonal (range_px()) is how far it has ranged, also when it walked
  // away and back or was born on a large merged blob (session 13: a person reported for 27 s in the soak scene
  // became an "artefact" while walking toward the robot: 84.7 px from their origin, the extent 178 px from their
  // first, merged blob, over a 130 x 85 px range).
  cv::Point2f range_lo, range_hi;
  [[nodiscard]] float range_px() const noexcept {
    const cv::Point2f d = range_hi - range_lo;
    return std::sqrt(d.dot(d));
  }
  float extent_px = 0.f;  // largest max(width, height) of its detected blobs
  cv::Point2f origin;
  bool has_pattern = false;
  Pattern pattern;
  int blob = -1;  // index of the blob matched in this frame, -1 when none
  float match_ncc = 0.f;
  float dynamic_share = 0.f;  // of its last blob
  bool relit = false;         // its last blob was the background under another gain (Blob::relit)
  float background_share = 0.f;  // of the last hold test (TrackerParams::absent_share)
  // Not a person: flickering (dynamic_share >= TrackerParams::artefact_dynamic_share), relit, or held by a
  // pattern that matches the background, without having travelled.
  bool artefact = false;
};

struct TrackerStep {
  std::uint32_t created = 0;
  std::uint32_t removed = 0;
  std::uint32_t overflow = 0;  // person blobs that found no free track slot
};

// A pattern per blob, aligned with BlobExtractor::blobs(); `valid` false where no view could be formed.
struct BlobPattern {
  bool valid = false;
  Pattern pattern;
};
using BlobPatterns = FixedVector<BlobPattern, BlobExtractor::kMaxBlobs>;

class Tracker {
 public:
  static constexpr std::size_t kMaxTracks = 32;
  using Tracks = FixedVector<Track, kMaxTracks>;

  [[nodiscard]] static Expected<Tracker, TrackerError> create(const TrackerParams& params);

  // One frame. appearance_unreliable: the light just changed (brightness and colour features are ignored).
  // bgr: the frame, for the hold test of unmatched tracks. model_mean, model_threshold: the background model's
  // mean and k sigma (CV_8UC3, BackgroundModel::mean_image / threshold_image) for the hold test's positive
  // evidence, or empty (no such test). robot_mask (CV_8UC1, may be empty): the hold test uses no pixel of the robot
  // (the arm standing still matches its own image and differs from the model, which never learnt it there:
  // session 13, a track held on the arm for 190 s in the soak scene).
  [[nodiscard]] Expected<TrackerStep, TrackerError> update(const BlobExtractor::Blobs& blobs,
                                                           const BlobPatterns& patterns, const cv::Mat& bgr,
                                                           const PatternExtractor& extractor, MonoTime t,
                                                           bool appearance_unreliable,
                                                           const cv::Mat& model_mean = cv::Mat(),
                                                           const cv::Mat& model_threshold = cv::Mat(),
                                                           const cv::Mat1b& robot_mask = cv::Mat1b());

  [[nodiscard]] const Tracks& tracks() const noexcept { return tracks_; }
  void clear() noexcept { tracks_.clear(); }

 private:
  Tracker() = default;
  [[nodiscard]] double likelihood(const Track& tr, const cv::Point2f& pred, const Blob& b, const BlobPattern& bp,
                                  bool appearance_unreliable, float& ncc_out) const noexcept;

  [[nodiscard]] bool travelled(const Track& tr) const noexcept;

  TrackerParams p_{};
  Tracks tracks_;
  std::uint32_t next_id_ = 1;
  bool started_ = false;
  MonoTime last_t_{};
};

}  // namespace safetyd::vision

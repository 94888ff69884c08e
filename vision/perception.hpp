// The per-camera perception pipeline: background model -> morphology -> blobs -> patterns -> tracker.
//
// One object per camera, created once at start-up (every buffer is allocated there); process() is the per-frame
// call and does not allocate in steady state. Pure computation: the frame's time is a parameter.
//
// Protection from the first frame: the first frame can only initialise the model (there is nothing to compare
// it with), so `detection_valid` is false on it; from the second frame on, frame differencing (phase 1) or the
// statistical model (phase 2) classifies every valid pixel, and tracks carry people through what the pixel
// level cannot see (a person who stops during phase 1, a rebuild after a light switch).
#pragma once

#include <array>
#include <cstdint>

#include <opencv2/core.hpp>

#include "core/clock.hpp"
#include "core/expected.hpp"
#include "vision/background_model.hpp"
#include "vision/blobs.hpp"
#include "vision/kb4_camera.hpp"
#include "vision/morphology.hpp"
#include "vision/pattern.hpp"
#include "vision/tracker.hpp"

namespace safetyd::vision {

enum class PerceptionError : std::uint8_t {
  kBadParams,
  kBadCamera,
  kBadFrame,           // frame not CV_8UC3 of the camera's size
  kBadRobotMask,       // robot mask not CV_8UC1 of the camera's size
  kTimeNotIncreasing,  // frame timestamps must increase strictly
  kTooManyRuns,        // foreground is noise: the camera or the model is broken
  kTooManyComponents,
  kTooManyBlobs,
};
[[nodiscard]] const char* to_string(PerceptionError e) noexcept;

// Every tunable of the pipeline, with documented defaults (see each struct). The daemon maps TOML onto it.
struct PerceptionParams {
  BackgroundParams background;
  BlobParams blobs;
  PatternParams pattern;
  TrackerParams tracker;
  // After a global illumination change, brightness and colour features are ignored this long by the tracker.
  double appearance_settle_s = 3.0;
  // Ghost test (phase 2): a new blob whose outline is an edge of the background model but not of the image is
  // what an object that left behind (a "ghost"); it is re-learnt instead of tracked. The model's edge energy
  // along the outline must exceed the image's by this factor. 0 disables the test.
  double ghost_edge_ratio = 2.0;
  // Relit test (pixels with valid statistics only): a new blob whose image gradients are those of the background
  // model scaled by one gain (normalised correlation of the gradient fields >= relit_min_ncc, both textured) is
  // the background under another light -- a screen that switched, a lamp's spot, a shadow -- not an object in
  // front of it: an opaque object brings its own texture and outline, which the model does not have. Its track
  // is an artefact unless it travels (tracker). Blobs touching the robot mask are never relit (fail closed at
  // the arm). 0 disables the test.
  double relit_min_ncc = 0.8;
  // ... both the frame's and the model's RMS gradient over the blob must reach this (grey levels; sensor noise
  // of 2 levels per channel gives about 2.3), else the correlation is noise and the blob stays an object.
  double relit_min_gradient = 6.0;

  [[nodiscard]] bool valid() const noexcept;
};

struct PerceptionStep {
  MonoTime t{};
  BackgroundStep background;
  bool detection_valid = false;  // false on the first frame after start or reset
  std::uint32_t person_blobs = 0;
  std::uint32_t robot_blobs = 0;
  std::uint32_t ghosts_relearnt = 0;
  std::uint32_t track_overflow = 0;  // person blobs that found no free track slot this frame
  std::uint32_t tracks = 0;
};

class PerceptionPipeline {
 public:
  [[nodiscard]] static Expected<PerceptionPipeline, PerceptionError> create(const Kb4CameraD& camera,
                                                                           const PerceptionParams& params);
  // Same, with an explicit valid-pixel mask (e.g. the image circle minus a lens-hood occlusion).
  [[nodiscard]] static Expected<PerceptionPipeline, PerceptionError> create(const Kb4CameraD& camera,
                                                                           const PerceptionParams& params,
                                                                           const cv::Mat1b& valid_mask);

  // One frame: BGR CV_8UC3 of the camera's size taken at `t`. robot_mask: CV_8UC1, nonzero where the robot arm
  // is expected in this frame (from its joint angles), or empty.
  [[nodiscard]] Expected<PerceptionStep, PerceptionError> process(const cv::Mat& bgr, MonoTime t,
                                                                  const cv::Mat1b& robot_mask);

  // Final foreground of the last frame: 255 person pixels, 128 robot pixels, 0 background.
  [[nodiscard]] const cv::Mat1b& foreground() const noexcept { return final_; }
  // Raw pixel-level classification of the last frame (before morphology), for diagnostics.
  [[nodiscard]] const cv::Mat1b& raw_foreground() const noexcept { return raw_; }
  [[nodiscard]] const BlobExtractor::Blobs& blobs() const noexcept { return blobs_.blobs(); }
  [[nodiscard]] const Tracker::Tracks& tracks() const noexcept { return tracker_.tracks(); }
  [[nodiscard]] const BackgroundModel& background() const noexcept { return bg_; }
  [[nodiscard]] const cv::Mat1b& valid_mask() const noexcept { return valid_; }
  [[nodiscard]] const PerceptionParams& params() const noexcept { return p_; }

  // Forgets the model and the tracks (after a camera fault): the next frame is a first frame again.
  void reset() noexcept;

  // Commissioning reference of the empty workspace (see BackgroundModel::set_reference): the next frame is
  // classified against it at once, so a person present (and standing still) from the first frame is found.
  [[nodiscard]] Expected<void, PerceptionError> set_reference(const cv::Mat& mean_bgr, const cv::Mat& sigma_bgr,
                                                              const cv::Mat1b& known);

 private:
  PerceptionPipeline(BackgroundModel bg, MaskCleaner cleaner, BlobExtractor blobs, PatternExtractor patterns,
                     Tracker tracker)
      : bg_(std::move(bg)),
        cleaner_(std::move(cleaner)),
        blobs_(std::move(blobs)),
        patterns_(std::move(patterns)),
        tracker_(std::move(tracker)) {}
  [[nodiscard]] bool is_ghost(std::size_t blob, const cv::Mat& bgr) const noexcept;
  // Gradient correlation of blob i (rendered into scratch_) with the model; relit per PerceptionParams.
  [[nodiscard]] float structure_ncc(std::size_t blob, const cv::Mat& bgr, bool& relit) const noexcept;
  void build_no_update(const cv::Mat1b& robot_mask) noexcept;
  void split_robot(const cv::Mat1b& robot_mask, const cv::Rect& box) noexcept;

  PerceptionParams p_{};
  cv::Mat1b valid_;
  BackgroundModel bg_;
  MaskCleaner cleaner_;
  BlobExtractor blobs_;
  PatternExtractor patterns_;
  Tracker tracker_;
  BlobPatterns blob_patterns_;
  cv::Mat1b raw_;
  cv::Mat1b final_;
  cv::Mat1b no_update_;
  cv::Mat1b scratch_;  // one blob's pixels (ghost test)
  cv::Mat1b robot_fg_; // foreground inside the robot mask (128), zero outside robot_fg_box_
  cv::Rect robot_fg_box_;
  cv::Rect overlay_box_;  // where the robot overlay was written into final_ last frame
  cv::Mat1b prev_final_;  // person pixels of the previous frame (inside prev_final_box_)
  cv::Rect prev_final_box_;
  cv::Rect person_box_;   // box of the person pixels written into final_ this frame
  std::array<cv::Rect, Tracker::kMaxTracks> keep_{};  // people's track boxes, carried through a rebuild
  bool have_previous_ = false;
  MonoTime last_global_change_{};
  bool had_global_change_ = false;
};

}  // namespace safetyd::vision

// Blobs: connected components of the cleaned foreground, merged per target, with their rectangles and features.
//
// Labelling is run-based (one union-find over horizontal runs, 8-connectivity): it visits only the foreground's
// box, writes no label image and gathers every statistic on the way. cv::connectedComponentsWithStats gives the
// same components (the tests compare against it) but labels the whole image and reallocates its outputs as the
// component count changes. Capacities are fixed; running out is an error the caller must fail closed on.
//
// Merge (paper, section II): segmentation errors split one target into several components, so components whose
// rectangles lie within `merge_gap_px` of each other are joined when their mean colours are similar or one is a
// small fragment of the other. Robot self-filter: pixels inside the caller's robot mask never count towards a
// person blob's rectangle or features; a component lying mostly inside the mask is labelled robot.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "core/expected.hpp"
#include "core/fixed_vector.hpp"

namespace safetyd::vision {

enum class BlobError : std::uint8_t {
  kBadParams,
  kBadInput,          // mask/image/robot mask of the wrong type or size
  kTooManyRuns,       // more foreground runs than kMaxRuns: the mask is noise, not people
  kTooManyComponents, // more components than kMaxComponents
  kTooManyBlobs       // more blobs after merging than kMaxBlobs
};
[[nodiscard]] const char* to_string(BlobError e) noexcept;

enum class BlobClass : std::uint8_t { kPerson, kRobot };

struct BlobParams {
  // Blobs with fewer (non-robot) pixels are dropped as noise. A person at the edge of the workspace seen by a
  // 640x480 185-degree lens still covers a few hundred pixels.
  int min_area_px = 40;
  // Blobs larger than this are kept but flagged `oversized` (never dropped: a person very close fills the view).
  int max_area_px = 640 * 480;
  // Components whose rectangles are at most this far apart (Chebyshev gap, px) are candidates for merging;
  // -1 disables merging.
  int merge_gap_px = 6;
  // ... and merge when their mean colours differ by at most this (Euclidean, BGR grey levels) ...
  double merge_colour_distance = 45.0;
  // ... or when the smaller has at most this share of the larger's area (a fragment of the same target).
  double merge_fragment_ratio = 0.25;
  // A component with at least this share of its pixels inside the robot mask is the robot.
  double robot_fraction = 0.5;
  // render() fills holes of person blobs: background pixels enclosed by the blob (not 4-connected to the edge of
  // its rectangle) whose region has at most this share of the blob's area. A person's body is solid; holes
  // are camouflage (a dark jacket against dark foliage), and filling them is also the conservative side.
  // 0 disables filling.
  double fill_holes_max_share = 0.5;

  [[nodiscard]] bool valid() const noexcept;
};

struct Blob {
  cv::Rect box;                  // minimum bounding rectangle of the blob's non-robot pixels
  std::int32_t area = 0;         // non-robot pixels
  std::int32_t robot_area = 0;   // pixels inside the robot mask
  cv::Point2f centroid;          // of the non-robot pixels
  // Extreme non-robot pixels in 8 directions (min/max of x, y, x+y, x-y): an octagon around the blob, so
  // that a rotated target's extent is known without its pixel list.
  std::array<cv::Point, 8> extremes{};
  std::array<float, 3> mean_bgr{};
  BlobClass cls = BlobClass::kPerson;
  std::uint16_t components = 0;  // labelled components merged into it
  bool oversized = false;
  bool suppressed = false;       // dropped after extraction (e.g. a ghost): not rendered, not tracked
  float dynamic_share = 0.f;     // share of its pixels that keep toggling (blinking screen), set by the caller
  // Image structure of its pixels against the background model's (set by the caller): correlation of the
  // gradients, and whether the blob is the background seen under another gain (a screen that switched, a
  // local light or shadow) rather than an object in front of it.
  float structure_ncc = 0.f;
  bool relit = false;
};

class BlobExtractor {
 public:
  static constexpr std::size_t kMaxRuns = 1u << 16;
  static constexpr std::size_t kMaxComponents = 1024;
  static constexpr std::size_t kMaxBlobs = 64;
  using Blobs = FixedVector<Blob, kMaxBlobs>;

  [[nodiscard]] static Expected<BlobExtractor, BlobError> create(cv::Size size, const BlobParams& params);

  // mask: CV_8UC1, nonzero = foreground, zero outside `box`. bgr: the frame (CV_8UC3) for colour features.
  // robot: CV_8UC1, nonzero = robot pixel, or empty.
  [[nodiscard]] Expected<void, BlobError> extract(const cv::Mat1b& mask, const cv::Rect& box, const cv::Mat& bgr,
                                                  const cv::Mat1b& robot);

  [[nodiscard]] const Blobs& blobs() const noexcept { return blobs_; }
  // Number of labelled components before merging and size filtering (for tests and diagnostics).
  [[nodiscard]] std::size_t component_count() const noexcept { return components_; }

  // Writes the pixels of the kept blobs into `out` (CV_8UC1 of the frame size; zero elsewhere): 255 for person
  // blob pixels outside the robot mask, 128 for robot pixels (robot blobs and robot-mask pixels of person
  // blobs). Only the area written by the previous call is cleared, so reuse the same `out` every frame.
  void render(cv::Mat1b& out, const cv::Mat1b& robot) noexcept;
  // Hole pixels the last render() filled (see BlobParams::fill_holes_max_share).
  [[nodiscard]] std::size_t filled_pixels() const noexcept { return filled_; }
  // Box outside which the last render() wrote nothing.
  [[nodiscard]] const cv::Rect& rendered_box() const noexcept { return rendered_; }
  // Writes the pixels of blob i only (value 255) into out within the blob's full box. For patterns and ghosts.
  void render_blob(std::size_t i, cv::Mat1b& out) const noexcept;
  // Marks blob i as not a target (not rendered, ignored by the tracker).
  void suppress(std::size_t i) noexcept {
    if (i < blobs_.size()) blobs_[i].suppressed = true;
  }
  void set_dynamic_share(std::size_t i, float share) noexcept {
    if (i < blobs_.size()) blobs_[i].dynamic_share = share;
  }
  void set_structure(std::size_t i, float ncc, bool relit) noexcept {
    if (i < blobs_.size()) blobs_[i].structure_ncc = ncc, blobs_[i].relit = relit;
  }
  // Full rectangle of blob i including robot pixels.
  [[nodiscard]] cv::Rect full_box(std::size_t i) const noexcept { return full_boxes_[i]; }

 private:
  struct Run {
    std::int32_t y = 0, x0 = 0, x1 = 0;  // [x0, x1)
  };
  struct Component {
    std::int64_t sx = 0, sy = 0;
    std::array<std::int64_t, 3> sbgr{};
    std::int32_t area = 0, robot_area = 0;
    int x0 = 0, y0 = 0, x1 = -1, y1 = -1;  // non-robot pixels, inclusive
    int fx0 = 0, fy0 = 0, fx1 = -1, fy1 = -1;  // all pixels, inclusive
    std::array<cv::Point, 8> ext{};            // non-robot extremes, see Blob::extremes
  };

  BlobExtractor() = default;
  std::uint32_t find(std::uint32_t i) noexcept;
  void fill_holes(cv::Mat1b& out, const cv::Rect& box, std::int32_t area, const cv::Mat1b& robot) noexcept;

  BlobParams p_{};
  cv::Size size_;
  std::vector<Run> runs_;
  std::vector<std::uint32_t> parent_;
  std::vector<std::uint16_t> run_comp_;     // component index of each run
  std::vector<Component> comps_;
  std::vector<std::int16_t> comp_blob_;     // blob index of each component, -1 = dropped
  std::vector<std::uint16_t> merge_parent_;
  std::size_t nruns_ = 0;
  std::size_t components_ = 0;
  Blobs blobs_;
  std::array<cv::Rect, kMaxBlobs> full_boxes_{};
  cv::Rect rendered_;
  std::vector<std::uint8_t> mark_;    // hole filling: 1 outside, 2 hole (zero elsewhere between calls)
  std::vector<std::int32_t> queue_;   // hole filling: flood-fill queue ((y << 16) | x per pixel)
  std::size_t filled_ = 0;
};

}  // namespace safetyd::vision

// Patterns (paper, section II): what the tracker remembers of a target.
//
// A fisheye image turns an object with its position in the scene, so two views of one person cannot be compared
// pixel by pixel. Each blob therefore gets a small perspective image, unwarped through the camera model (only
// the blob's region, never the whole image): a virtual pinhole camera looks along the ray of the blob's centre,
// with its image "up" along the world's up direction, and its field of view spans exactly the blob's rectangle.
// Upright people then look upright at every azimuth, and the patch size normalises distance.
// Beside the image, a feature array (direction, angular size, brightness, chromaticity, area).
#pragma once

#include <array>
#include <cstdint>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/expected.hpp"
#include "vision/kb4_camera.hpp"

namespace safetyd::vision {

inline constexpr int kPatternWidth = 16;
inline constexpr int kPatternHeight = 32;
inline constexpr int kPatternSamples = kPatternWidth * kPatternHeight;

enum class PatternError : std::uint8_t { kBadCamera, kBadInput, kOutsideImageCircle, kDegenerate };
[[nodiscard]] const char* to_string(PatternError e) noexcept;

// The virtual perspective camera of one pattern: rays r = z + a x + b y for a in [a0, a1], b in [b0, b1].
struct PatternView {
  Eigen::Vector3f x = Eigen::Vector3f::UnitX();  // image right
  Eigen::Vector3f y = Eigen::Vector3f::UnitY();  // image down (opposite to world up)
  Eigen::Vector3f z = Eigen::Vector3f::UnitZ();  // viewing direction (ray of the blob centre)
  float a0 = 0.f, a1 = 0.f, b0 = 0.f, b1 = 0.f;  // tangent-plane extents
};

struct PatternFeatures {
  float azimuth = 0.f;     // rad, around the optical axis
  float incidence = 0.f;   // rad, from the optical axis
  float width = 0.f;       // angular width  (tangent-plane units, ~rad)
  float height = 0.f;      // angular height (tangent-plane units, ~rad)
  float brightness = 0.f;  // mean grey level of the blob's pixels
  float chroma_r = 0.f;    // r / (b + g + r)
  float chroma_g = 0.f;    // g / (b + g + r)
  float area = 0.f;        // pixels
};

struct Pattern {
  PatternView view;
  std::array<std::uint8_t, kPatternSamples> grey{};
  // 1 where the sample falls on the target's foreground, 0 on background; 2 marks samples outside the image.
  std::array<std::uint8_t, kPatternSamples> mask{};
  PatternFeatures features;
};

struct PatternParams {
  // World "up" expressed in the camera frame (upward-pointing camera: the optical axis).
  Eigen::Vector3d up_in_camera = Eigen::Vector3d::UnitZ();
  [[nodiscard]] bool valid() const noexcept;
};

class PatternExtractor {
 public:
  [[nodiscard]] static Expected<PatternExtractor, PatternError> create(const Kb4CameraD& camera,
                                                                       const PatternParams& params);

  // The virtual camera looking at `centre` whose field of view spans the image points `outline` (e.g. a blob's
  // extreme pixels; each is taken with its pixel's full extent).
  [[nodiscard]] Expected<PatternView, PatternError> view_for(const cv::Point2f& centre, const cv::Point* outline,
                                                             std::size_t n) const;
  // The virtual camera spanning `box` (image pixels): its centre, corners and edge midpoints.
  [[nodiscard]] Expected<PatternView, PatternError> view_for(const cv::Rect& box) const;

  // Samples the representative image of `view` from the frame; mask: CV_8UC1 foreground (nonzero) or empty.
  void sample(const cv::Mat& bgr, const cv::Mat1b& mask, const PatternView& view, Pattern& out) const noexcept;

  // Fills the feature array from the view and the blob's colour statistics.
  static void set_features(const PatternView& view, const std::array<float, 3>& mean_bgr, float area,
                           PatternFeatures& out) noexcept;

  // Zero-mean normalised cross-correlation of the grey images over the samples that are foreground in either
  // pattern (all samples when neither has any); in [-1, 1], 0 when the overlap has no texture.
  [[nodiscard]] static float ncc(const Pattern& a, const Pattern& b) noexcept;
  // NCC over the samples that are foreground in `reference` only (for "is the target still there?").
  [[nodiscard]] static float ncc_on(const Pattern& reference, const Pattern& current) noexcept;

  // Is the target of `reference` still at its place? Samples the image around the reference's view and returns
  // the best ncc_on() over shifts of up to `max_shift` samples in each direction (a person never stops exactly
  // where they were last segmented); `best` receives the view at the best shift.
  // Samples on `hidden` (CV_8UC1 nonzero, e.g. the robot mask; may be empty) are not used: the arm standing
  // still matches itself, which says nothing about a person.
  [[nodiscard]] float match_nearby(const cv::Mat& bgr, const Pattern& reference, int max_shift, PatternView& best,
                                   const cv::Mat1b& hidden = cv::Mat1b()) const noexcept;

  // Share of the foreground samples of `reference`, taken at `view`, where the frame lies within the
  // background model: |grey(bgr) - grey(mean)| <= grey(threshold) (mean: the model's CV_8UC3 mean, threshold: its
  // CV_8UC3 k sigma). 1 means the place shows the background, whatever the pattern's correlation says; 0 when
  // nothing could be sampled.
  // Samples on `hidden` do not count (the model does not know the pixels behind the robot).
  [[nodiscard]] float background_share(const cv::Mat& bgr, const cv::Mat& mean, const cv::Mat& threshold,
                                       const Pattern& reference, const PatternView& view,
                                       const cv::Mat1b& hidden = cv::Mat1b()) const noexcept;

  [[nodiscard]] const Kb4CameraF& camera() const noexcept { return camf_; }

  static constexpr int kMaxShift = 4;

 private:
  // Grey value at the ray (bilinear), or -1 outside the image or the model's field of view.
  [[nodiscard]] int sample_ray(const cv::Mat& bgr, const Eigen::Vector3f& ray, float* u_out,
                               float* v_out) const noexcept;

  PatternExtractor() = default;
  Kb4CameraD cam_;
  Kb4CameraF camf_;
  Eigen::Vector3f up_ = Eigen::Vector3f::UnitZ();
  // Scratch of match_nearby (grey values of the enlarged window, -1 = outside).
  mutable std::array<std::int16_t, (kPatternWidth + 2 * kMaxShift) * (kPatternHeight + 2 * kMaxShift)> window_{};
  // Scratch of match_nearby: the reference samples that take part (window offset at zero shift, grey level).
  mutable std::array<int, kPatternSamples> ref_offset_{};
  mutable std::array<std::uint8_t, kPatternSamples> ref_grey_{};
};

}  // namespace safetyd::vision

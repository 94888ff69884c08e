// The calibration solvers behind safety-calib: chessboard detection, Kannala–Brandt intrinsics with
// cv::fisheye::calibrate (ill-conditioned views dropped one by one, with a message), stereo extrinsics with
// cv::fisheye::stereoCalibrate, and the report image. OpenCV exceptions stop here.
//
// Not on the frame path: allocation and file access are fine.
#pragma once

#include <array>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "config/calibration_formats.hpp"
#include "core/expected.hpp"
#include "vision/kb4_camera.hpp"

namespace safetyd::calib {

enum class CalibErrc { kInput, kImage, kTooFewViews, kSolver };

struct CalibError {
  CalibErrc code = CalibErrc::kInput;
  std::string message;
};

using Log = std::function<void(const std::string&)>;

struct Board {
  int cols = 0;  // inner corners per row
  int rows = 0;  // inner corners per column
  double square_m = 0.0;
};

// "COLSxROWS" (inner corners), e.g. "8x6".
[[nodiscard]] std::optional<Board> parse_board(const std::string& text, double square_m);
// Board corners in the board frame (z = 0), row-major as OpenCV's detectors order them.
[[nodiscard]] std::vector<cv::Point3d> board_points(const Board& board);
// "WxH".
[[nodiscard]] std::optional<cv::Size> parse_size(const std::string& text);

// Sorted file names matching a shell glob; an error when none match.
[[nodiscard]] Expected<std::vector<std::string>, CalibError> expand_glob(const std::string& pattern);

struct View {
  std::string name;
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
};

// How corners are refined to sub-pixel accuracy.
//   kFullResolution: detect and refine at full resolution with a window of half the smallest corner spacing.
//   kTwoScale: the ROS calibrator's procedure (image_pipeline camera_calibration): detect and refine at about VGA
//     size, then refine again at full resolution with a window of ceil(scale) pixels. Use it to reproduce or
//     compare with a calibration made by ROS; on images of VGA size or smaller both are the same.
enum class CornerRefinement { kFullResolution, kTwoScale };

// Inner corners of the board, refined to sub-pixel accuracy; no value when the whole board is not found.
[[nodiscard]] std::optional<std::vector<cv::Point2d>> find_chessboard(
    const cv::Mat& image, const Board& board, CornerRefinement refine = CornerRefinement::kFullResolution);

struct Detections {
  std::vector<View> views;
  std::vector<std::string> missed;  // files where the board was not found
  cv::Size image_size;
};

[[nodiscard]] Expected<Detections, CalibError> detect_views(
    const std::vector<std::string>& files, const Board& board, const Log& log,
    CornerRefinement refine = CornerRefinement::kFullResolution);

// Views from points files (config::load_object_points / load_image_points): one board layout for every view
// when the object file has a single view.
[[nodiscard]] Expected<std::vector<View>, CalibError> views_from_points(
    const std::vector<std::vector<cv::Point3d>>& object, const std::vector<std::vector<cv::Point2d>>& image,
    const std::string& name_prefix);

struct IntrinsicOptions {
  double max_incidence_deg = 92.5;  // written into the calibration; checked against monotonicity and the data
  int min_views = 3;
  int max_iterations = 200;
  double epsilon = 1e-12;
};

struct ViewError {
  std::string name;
  double rms_px = 0.0;
  double max_px = 0.0;
};

struct IntrinsicResult {
  vision::Kb4CameraD model;
  double rms_px = 0.0;  // sqrt(mean over all points of the squared reprojection error), as OpenCV reports it
  std::vector<ViewError> views;  // the views used, in input order
  std::vector<std::size_t> used;  // their indices into the input
  std::vector<cv::Vec3d> rvecs, tvecs;
  std::vector<std::string> dropped;  // "name: reason"
  double max_observed_incidence_deg = 0.0;  // the calibration is extrapolated beyond this
};

[[nodiscard]] Expected<IntrinsicResult, CalibError> calibrate_intrinsic(const std::vector<View>& views,
                                                                        cv::Size image_size,
                                                                        const IntrinsicOptions& options,
                                                                        const Log& log);

struct StereoView {
  std::string name;
  std::vector<cv::Point3d> object;
  std::array<std::vector<cv::Point2d>, 2> image;
};

struct StereoOptions {
  bool refine_intrinsics = false;  // default: intrinsics fixed (from their own calibration)
  int max_iterations = 200;
  double epsilon = 1e-12;
};

struct StereoResult {
  config::StereoCalibration calibration;
  double rms_px = 0.0;
  std::vector<ViewError> views;  // per pair, over both images (left poses by PnP on the fixed model)
};

// Relative pose of camera 1 to camera 0 (cv::stereoCalibrate's R, T) from pairs that show the board in both
// images, with both cameras' intrinsics given.
[[nodiscard]] Expected<StereoResult, CalibError> calibrate_stereo(const std::vector<StereoView>& pairs,
                                                                  const std::array<vision::Kb4CameraD, 2>& models,
                                                                  const StereoOptions& options, const Log& log);

// Report picture: corner coverage over the image circle (one colour per view) beside per-view errors.
[[nodiscard]] cv::Mat render_intrinsic_report(const IntrinsicResult& result, const std::vector<View>& views,
                                              const std::string& title);

// Reprojection through the KB4 model (valid past 90 degrees); used for per-view errors.
[[nodiscard]] std::vector<cv::Point2d> reproject(const vision::Kb4CameraD& model, const std::vector<cv::Point3d>& object,
                                                 const cv::Vec3d& rvec, const cv::Vec3d& tvec);

}  // namespace safetyd::calib

// Calibration formats people already have, besides safetyd's own camera YAML (config/calibration_io.hpp):
//
//  * ROS camera_info YAML (camera_calibration_parsers): image_width, image_height, camera_name,
//    camera_matrix {rows, cols, data}, distortion_model, distortion_coefficients, rectification_matrix,
//    projection_matrix. safetyd's model is "equidistant" (Kannala–Brandt k1..k4); files that say plumb_bob
//    are refused unless the caller states that their 4 coefficients are equidistant ones (ROS's own fisheye
//    calibrator writes plumb_bob for them).
//  * Kalibr camchain YAML: cam0, cam1, ... each with camera_model (pinhole), distortion_model (equidistant),
//    intrinsics [fu fv pu pv], distortion_coeffs [k1 k2 k3 k4], resolution [w h], T_cn_cnm1 (4x4, maps points
//    of camera n-1 into camera n), rostopic, cam_overlaps.
//  * safetyd stereo YAML (written by OpenCV FileStorage, read by the strict reader of config/strict_yaml.hpp):
//    camera_0 and camera_1 with the keys of the camera YAML, and R, T of camera 1 relative to camera 0 as
//    cv::stereoCalibrate defines them (X1 = R X0 + T, metres), rms_px and baseline_m.
//  * Detected-point files (OpenCV FileStorage YAML or XML, the layout of OpenCV's fisheye test data): nodes
//    image_0, image_1, ... each a flat sequence, x y per image point or x y z per board point.
//
// ROS and Kalibr files are plain YAML that cv::FileStorage cannot read (no %YAML header, sequences indented
// like their key), so they go through a small reader for the YAML subset these tools write: block mappings,
// block and flow sequences, scalars, comments. Anything else is an error that names the file and line.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core/types.hpp>

#include "config/toml_schema.hpp"
#include "core/expected.hpp"
#include "vision/camera_rig.hpp"

namespace safetyd::config {

// What a file says about the distortion model when it is not literally "equidistant".
enum class PlumbBobPolicy { kReject, kTreatAsEquidistant };

// Incidence limit given to models read from formats that carry none (ROS, Kalibr): the caller's choice.
inline constexpr double kDefaultMaxIncidenceDeg = 90.0;

// --- ROS camera_info ---------------------------------------------------------------------------------------

struct RosCameraInfo {
  std::string camera_name;
  std::string distortion_model;  // as written in the file
  vision::Kb4CameraD model;
  Eigen::Matrix3d rectification = Eigen::Matrix3d::Identity();
  Eigen::Matrix<double, 3, 4> projection = Eigen::Matrix<double, 3, 4>::Zero();
};

[[nodiscard]] Expected<RosCameraInfo, ConfigError> load_ros_camera_info(
    const std::string& path, PlumbBobPolicy plumb_bob = PlumbBobPolicy::kReject,
    double max_incidence_deg = kDefaultMaxIncidenceDeg);
[[nodiscard]] Expected<RosCameraInfo, ConfigError> parse_ros_camera_info(
    const std::string& text, const std::string& name, PlumbBobPolicy plumb_bob = PlumbBobPolicy::kReject,
    double max_incidence_deg = kDefaultMaxIncidenceDeg);
// Writes distortion_model: equidistant; R = identity and P = [K | 0] unless `info` carries others.
[[nodiscard]] std::string format_ros_camera_info(const RosCameraInfo& info);
[[nodiscard]] Expected<void, ConfigError> save_ros_camera_info(const std::string& path, const RosCameraInfo& info);

// --- Kalibr camchain ---------------------------------------------------------------------------------------

struct KalibrCamera {
  vision::Kb4CameraD model;
  std::optional<Eigen::Isometry3d> T_cn_cnm1;  // absent for cam0
  std::string rostopic;
  std::vector<int> cam_overlaps;
};

struct KalibrCamchain {
  std::vector<KalibrCamera> cameras;  // cam0, cam1, ...
};

[[nodiscard]] Expected<KalibrCamchain, ConfigError> load_kalibr_camchain(
    const std::string& path, double max_incidence_deg = kDefaultMaxIncidenceDeg);
[[nodiscard]] Expected<KalibrCamchain, ConfigError> parse_kalibr_camchain(
    const std::string& text, const std::string& name, double max_incidence_deg = kDefaultMaxIncidenceDeg);
[[nodiscard]] std::string format_kalibr_camchain(const KalibrCamchain& chain);
[[nodiscard]] Expected<void, ConfigError> save_kalibr_camchain(const std::string& path, const KalibrCamchain& chain);

// --- safetyd stereo YAML -----------------------------------------------------------------------------------

struct StereoCalibration {
  std::array<vision::Kb4CameraD, 2> models;
  // X1 = R X0 + T: camera 0 coordinates to camera 1 coordinates (cv::stereoCalibrate's R, T).
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d T = Eigen::Vector3d::Zero();
  double rms_px = 0.0;  // 0 when unknown
  // Optional: camera 0's pose on the robot; with it the file describes a whole StereoRig.
  std::optional<Eigen::Isometry3d> T_robot_camera0;

  [[nodiscard]] double baseline_m() const { return T.norm(); }
  // Camera 1's pose relative to camera 0 (maps camera-1 points into camera 0): the inverse of [R | T].
  [[nodiscard]] Eigen::Isometry3d T_cam0_cam1() const;
  // Both cameras on the robot; needs T_robot_camera0.
  [[nodiscard]] std::optional<vision::StereoRig> rig() const;
};

// R, T of a rig (camera 1 relative to camera 0).
[[nodiscard]] StereoCalibration stereo_from_rig(const vision::StereoRig& rig);

// Read by the strict calibration reader (config/strict_yaml.hpp), not cv::FileStorage; unknown keys are errors.
[[nodiscard]] Expected<StereoCalibration, ConfigError> load_stereo_yaml(const std::string& path);
// The same from text; `name` names the source in errors.
[[nodiscard]] Expected<StereoCalibration, ConfigError> parse_stereo_yaml(const std::string& text, const std::string& name);
[[nodiscard]] Expected<void, ConfigError> save_stereo_yaml(const std::string& path, const StereoCalibration& stereo);

// --- Detected points ---------------------------------------------------------------------------------------

// Reads image_0, image_1, ... until the first missing index. Errors name the file and the node.
[[nodiscard]] Expected<std::vector<std::vector<cv::Point2d>>, ConfigError> load_image_points(const std::string& path);
[[nodiscard]] Expected<std::vector<std::vector<cv::Point3d>>, ConfigError> load_object_points(const std::string& path);
[[nodiscard]] Expected<void, ConfigError> save_image_points(const std::string& path,
                                                            const std::vector<std::vector<cv::Point2d>>& views);
[[nodiscard]] Expected<void, ConfigError> save_object_points(const std::string& path,
                                                             const std::vector<std::vector<cv::Point3d>>& views);

}  // namespace safetyd::config

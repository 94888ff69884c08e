// Camera calibration files in OpenCV FileStorage YAML, the format safetyd writes and reads natively:
//
//   model: "kannala_brandt4"            (optional; "equidistant" is accepted as the same model)
//   image_width: 640
//   image_height: 480
//   camera_matrix: !!opencv-matrix 3x3  [fx 0 cx; 0 fy cy; 0 0 1]
//   distortion_coefficients: !!opencv-matrix 4x1 (or 1x4)  k1 k2 k3 k4
//   max_incidence_deg: 92.5             (optional, default 90: the model is not trusted past what was declared)
//   T_robot_camera: !!opencv-matrix 4x4 (optional in intrinsic-only files; required where a pose is needed)
//
// Reading uses our strict reader (config/strict_yaml.hpp), not cv::FileStorage (untrusted text; see
// docs/reliability.md); XML and JSON are refused. Unknown keys are errors. Every error names the file, the line
// where there is one, and the key.
#pragma once

#include <string>

#include <string_view>

#include "config/toml_schema.hpp"
#include "core/expected.hpp"
#include "vision/camera_rig.hpp"

namespace safetyd::config {

struct LoadedCamera {
  vision::CameraCalibration calibration;
  bool has_pose = false;
};

enum class PoseRequirement { kOptional, kRequired };

[[nodiscard]] Expected<LoadedCamera, ConfigError> load_camera_yaml(const std::string& path,
                                                                   PoseRequirement pose = PoseRequirement::kOptional);
// The same from text in memory; `name` stands for the file in messages.
[[nodiscard]] Expected<LoadedCamera, ConfigError> parse_camera_yaml(const std::string& text, const std::string& name,
                                                                    PoseRequirement pose = PoseRequirement::kOptional);

// Writes the file in YAML whatever its extension (overwriting). `with_pose` false writes intrinsics only.
[[nodiscard]] Expected<void, ConfigError> save_camera_yaml(const std::string& path,
                                                           const vision::CameraCalibration& calibration,
                                                           bool with_pose = true);

// Text that OpenCV 4.6's cv::FileStorage must not be given (it crashes or hangs on it; found by fuzzing, see
// docs/reliability.md): the reason, or nullptr when the text may be parsed. Every FileStorage loader checks it.
[[nodiscard]] const char* filestorage_text_problem(std::string_view text) noexcept;

// Checks a rotation+translation read from a file: orthonormal rotation with det +1, finite values.
[[nodiscard]] bool is_rigid_transform(const Eigen::Matrix4d& m, double tolerance = 1e-6);

}  // namespace safetyd::config

// Pieces of the strict calibration reader (config/calibration_io.cpp) that other calibration files share: the
// safetyd stereo YAML (config/calibration_formats.cpp) nests camera nodes and matrices of the same form, and is
// read by the same strict reader instead of cv::FileStorage (docs/reliability.md: OpenCV's parser crashes or
// hangs on some malformed text).
#pragma once

#include <string>
#include <string_view>

#include <opencv2/core/mat.hpp>

#include "config/calibration_io.hpp"
#include "config/strict_yaml.hpp"

namespace safetyd::config {

// parent[key] as a rows x cols !!opencv-matrix (dt d or f) of finite numbers, as CV_64F; a vector (rows or cols
// 1) may be written the other way round when allow_transpose. Errors name `path`, the key as prefix + key, and
// the line.
[[nodiscard]] Expected<cv::Mat, ConfigError> read_yaml_matrix(const YamlNode& parent, const char* key, int rows,
                                                              int cols, bool allow_transpose, const std::string& path,
                                                              const std::string& prefix = "");

// A camera node with the keys of a camera calibration file (config/calibration_io.hpp); error keys are prefixed
// with `prefix` (e.g. "camera_0.").
[[nodiscard]] Expected<LoadedCamera, ConfigError> camera_from_yaml(const YamlNode& node, const std::string& path,
                                                                   PoseRequirement pose, const std::string& prefix = "");

// A calibration file's text, at most one byte past the strict reader's size limit (a huge file is refused by the
// reader without being read whole).
[[nodiscard]] Expected<std::string, ConfigError> read_calibration_text(const std::string& path);

// The root of a calibration document read by the strict reader; XML or JSON text is refused ("only <what> files
// are read") without being handed to any parser.
[[nodiscard]] Expected<YamlNode, ConfigError> parse_calibration_document(std::string_view text, const std::string& name,
                                                                         const char* what);

}  // namespace safetyd::config

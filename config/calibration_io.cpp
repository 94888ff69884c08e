#include "config/calibration_io.hpp"

#include "config/calibration_yaml_nodes.hpp"
#include "config/strict_yaml.hpp"

#include <algorithm>
#include <string_view>

#include <fstream>
#include <iterator>

#include <cmath>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>

namespace safetyd::config {
namespace {

constexpr double kRadPerDeg = std::numbers::pi / 180.0;

ConfigError make_error(const std::string& path, ConfigErrc code, std::string key, std::string message) {
  ConfigError e;
  e.code = code;
  e.file = path;
  e.key = std::move(key);
  e.message = std::move(message);
  return e;
}

const char* model_error_text(vision::CameraModelError e) {
  switch (e) {
    case vision::CameraModelError::kBadFocalLength: return "focal lengths must be positive and finite";
    case vision::CameraModelError::kBadImageSize: return "image size must be positive";
    case vision::CameraModelError::kBadMaxIncidence: return "max_incidence_deg must be in (0, 180)";
    case vision::CameraModelError::kNonMonotonic:
      return "distortion polynomial d(theta) is not increasing up to max_incidence_deg (two angles would share a "
             "pixel)";
  }
  return "invalid camera model";
}

bool all_finite(const cv::Mat& m) { return cv::checkRange(m, true, nullptr, -1e12, 1e12); }

// The matrix reader of the strict calibration files (calibration_yaml_nodes.hpp).
Expected<cv::Mat, ConfigError> matrix_impl(const YamlNode& parent, const char* key, int rows, int cols,
                                           bool allow_transpose, const std::string& path) {
  auto at_line = [&](ConfigError e, const YamlNode* n) {
    if (n != nullptr) e.line = n->line;
    return e;
  };
  const YamlNode* n = parent.find(key);
  if (n == nullptr) return unexpected(make_error(path, ConfigErrc::kMissingKey, key, "required key is missing"));
  if (n->kind != YamlNode::Kind::kMap || n->tag != "!!opencv-matrix") {
    return unexpected(at_line(make_error(path, ConfigErrc::kWrongType, key, "expected an !!opencv-matrix"), n));
  }
  for (std::size_t i = 0; i < n->names.size(); ++i) {
    const std::string& k = n->names[i];
    if (k != "rows" && k != "cols" && k != "dt" && k != "data")
      return unexpected(at_line(make_error(path, ConfigErrc::kUnknownKey, std::string(key) + "." + k,
                                           "unknown key in an !!opencv-matrix (rows, cols, dt, data)"),
                                &n->items[i]));
  }
  const YamlNode* nr = n->find("rows");
  const YamlNode* nc = n->find("cols");
  // -1 for missing or not an integer (plain values: GCC's -O1 maybe-uninitialized misfires on optionals here).
  const long long r = nr != nullptr ? nr->as_int().value_or(-1) : -1;
  const long long c = nc != nullptr ? nc->as_int().value_or(-1) : -1;
  const bool straight = r == rows && c == cols;
  const bool transposed = allow_transpose && r == cols && c == rows;
  if (!straight && !transposed) {
    return unexpected(at_line(make_error(path, ConfigErrc::kBadValue, key,
                                         "expected a " + std::to_string(rows) + "x" + std::to_string(cols) +
                                             " !!opencv-matrix (rows, cols)"),
                              n));
  }
  const YamlNode* dt = n->find("dt");
  if (dt == nullptr || !dt->is_scalar() || (dt->text != "d" && dt->text != "f"))
    return unexpected(at_line(make_error(path, ConfigErrc::kBadValue, std::string(key) + ".dt",
                                         "expected d (double) or f (float)"),
                              dt ? dt : n));
  const YamlNode* data = n->find("data");
  if (data == nullptr || data->kind != YamlNode::Kind::kSeq)
    return unexpected(at_line(make_error(path, ConfigErrc::kWrongType, std::string(key) + ".data",
                                         "expected a [ ] list of numbers"),
                              data ? data : n));
  const std::size_t count = static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
  if (data->items.size() != count)
    return unexpected(at_line(make_error(path, ConfigErrc::kBadValue, std::string(key) + ".data",
                                         "expected " + std::to_string(count) + " numbers, found " +
                                             std::to_string(data->items.size())),
                              data));
  cv::Mat read(straight ? rows : cols, straight ? cols : rows, CV_64F);
  for (std::size_t i = 0; i < count; ++i) {
    const auto x = data->items[i].as_real();
    if (!x)
      return unexpected(at_line(make_error(path, ConfigErrc::kWrongType, std::string(key) + ".data",
                                           "item " + std::to_string(i + 1) + " is not a number"),
                                &data->items[i]));
    // dt: f stores floats: read as OpenCV does (the value rounded to float, then widened).
    read.at<double>(static_cast<int>(i)) = dt->text == "f" ? static_cast<double>(static_cast<float>(*x)) : *x;
  }
  cv::Mat m = straight ? read : cv::Mat(read.t());
  if (!all_finite(m))
    return unexpected(at_line(make_error(path, ConfigErrc::kBadValue, key, "contains NaN or Inf"), data));
  return m;
}

// `path` names the source in messages; `root` is the document read by the strict reader (config/strict_yaml.hpp).
Expected<LoadedCamera, ConfigError> load_impl(const YamlNode& root, const std::string& path, PoseRequirement pose) {
  LoadedCamera out;
  auto at_line = [&](ConfigError e, const YamlNode* n) {
    if (n != nullptr) e.line = n->line;
    return e;
  };
  if (const YamlNode* model = root.find("model")) {
    if (!model->is_scalar())
      return unexpected(at_line(make_error(path, ConfigErrc::kWrongType, "model", "expected a string"), model));
    const std::string& m = model->text;
    if (m != "kannala_brandt4" && m != "equidistant") {
      return unexpected(at_line(make_error(path, ConfigErrc::kBadValue, "model",
                                           "\"" + m + "\" is not supported (kannala_brandt4 or equidistant)"),
                                model));
    }
  }

  auto read_int = [&](const char* key, int& v) -> Expected<void, ConfigError> {
    const YamlNode* n = root.find(key);
    if (n == nullptr) return unexpected(make_error(path, ConfigErrc::kMissingKey, key, "required key is missing"));
    const auto i = n->as_int();
    if (!i) return unexpected(at_line(make_error(path, ConfigErrc::kWrongType, key, "expected an integer"), n));
    if (*i <= 0 || *i > 16384) {
      return unexpected(at_line(make_error(path, ConfigErrc::kOutOfRange, key, "must be in [1, 16384]"), n));
    }
    v = static_cast<int>(*i);
    return {};
  };
  auto read_mat = [&](const char* key, int rows, int cols, cv::Mat& m, bool allow_transpose)
      -> Expected<void, ConfigError> {
    auto r = read_yaml_matrix(root, key, rows, cols, allow_transpose, path);
    if (!r) return unexpected(r.error());
    m = *r;
    return {};
  };

  static constexpr std::string_view kKeys[] = {"model", "image_width", "image_height", "camera_matrix",
                                               "distortion_coefficients", "max_incidence_deg", "T_robot_camera"};
  for (std::size_t i = 0; i < root.names.size(); ++i) {
    const std::string& k = root.names[i];
    if (std::find(std::begin(kKeys), std::end(kKeys), k) == std::end(kKeys))
      return unexpected(
          at_line(make_error(path, ConfigErrc::kUnknownKey, k, "unknown key in a camera calibration"), &root.items[i]));
  }

  vision::Kb4Params<double> p;
  if (auto r = read_int("image_width", p.width); !r) return unexpected(r.error());
  if (auto r = read_int("image_height", p.height); !r) return unexpected(r.error());
  cv::Mat K, D;
  if (auto r = read_mat("camera_matrix", 3, 3, K, false); !r) return unexpected(r.error());
  if (auto r = read_mat("distortion_coefficients", 4, 1, D, true); !r) return unexpected(r.error());
  const auto k = [&](int r, int c) { return K.at<double>(r, c); };
  if (std::abs(k(0, 1)) > 1e-9 || std::abs(k(1, 0)) > 1e-9 || std::abs(k(2, 0)) > 1e-9 ||
      std::abs(k(2, 1)) > 1e-9 || std::abs(k(2, 2) - 1.0) > 1e-9) {
    return unexpected(make_error(path, ConfigErrc::kBadValue, "camera_matrix",
                                 "must be [fx 0 cx; 0 fy cy; 0 0 1] (no skew)"));
  }
  p.fx = k(0, 0);
  p.fy = k(1, 1);
  p.cx = k(0, 2);
  p.cy = k(1, 2);
  for (int i = 0; i < 4; ++i) p.k[static_cast<std::size_t>(i)] = D.at<double>(i, 0);

  double max_deg = 90.0;
  if (const YamlNode* n = root.find("max_incidence_deg")) {
    const auto v = n->as_real();
    if (!v) return unexpected(at_line(make_error(path, ConfigErrc::kWrongType, "max_incidence_deg", "expected a number"), n));
    max_deg = *v;
    if (!(max_deg > 0.0 && max_deg < 120.0)) {
      return unexpected(make_error(path, ConfigErrc::kOutOfRange, "max_incidence_deg", "must be in (0, 120)"));
    }
  }
  p.max_incidence = max_deg * kRadPerDeg;
  if (!(p.cx >= 0 && p.cx <= p.width && p.cy >= 0 && p.cy <= p.height)) {
    return unexpected(make_error(path, ConfigErrc::kBadValue, "camera_matrix",
                                 "principal point lies outside the image"));
  }
  const vision::Kb4CameraD camera(p);
  if (auto bad = camera.validate()) {
    return unexpected(make_error(path, ConfigErrc::kBadValue, "distortion_coefficients", model_error_text(*bad)));
  }
  out.calibration.model = camera;

  if (root.find("T_robot_camera") != nullptr) {
    cv::Mat T;
    if (auto r = read_mat("T_robot_camera", 4, 4, T, false); !r) return unexpected(r.error());
    Eigen::Matrix4d m;
    cv::cv2eigen(T, m);
    if (!is_rigid_transform(m)) {
      return unexpected(make_error(path, ConfigErrc::kBadValue, "T_robot_camera",
                                   "not a rigid transform (rotation must be orthonormal with det +1, last row 0 0 0 1)"));
    }
    out.calibration.T_robot_camera.matrix() = m;
    out.has_pose = true;
  } else if (pose == PoseRequirement::kRequired) {
    return unexpected(make_error(path, ConfigErrc::kMissingKey, "T_robot_camera", "the camera pose is required here"));
  }
  return out;
}

}  // namespace

namespace {
template <class T>
Expected<T, ConfigError> with_key_prefix(Expected<T, ConfigError> r, const std::string& prefix) {
  if (r || prefix.empty()) return r;
  ConfigError e = r.error();
  e.key = prefix + e.key;
  return unexpected(std::move(e));
}
}  // namespace

Expected<cv::Mat, ConfigError> read_yaml_matrix(const YamlNode& parent, const char* key, int rows, int cols,
                                                bool allow_transpose, const std::string& path,
                                                const std::string& prefix) {
  return with_key_prefix(matrix_impl(parent, key, rows, cols, allow_transpose, path), prefix);
}

Expected<LoadedCamera, ConfigError> camera_from_yaml(const YamlNode& node, const std::string& path,
                                                     PoseRequirement pose, const std::string& prefix) {
  return with_key_prefix(load_impl(node, path, pose), prefix);
}

Expected<std::string, ConfigError> read_calibration_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return unexpected(make_error(path, ConfigErrc::kFileUnreadable, "", "cannot open file"));
  // Read at most one byte past the reader's limit: a huge file is refused without reading it all.
  const std::size_t limit = YamlLimits{}.max_bytes;
  std::string text(limit + 1, '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  text.resize(static_cast<std::size_t>(in.gcount()));
  if (in.bad()) return unexpected(make_error(path, ConfigErrc::kFileUnreadable, "", "read error"));
  return text;
}

Expected<YamlNode, ConfigError> parse_calibration_document(std::string_view text, const std::string& name,
                                                           const char* what) {
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first != std::string_view::npos && (text[first] == '<' || text[first] == '{'))
    return unexpected(make_error(name, ConfigErrc::kSyntax, "",
                                 std::string("only ") + what +
                                     " files are read (this looks like XML or JSON; OpenCV's parser is not given "
                                     "untrusted text, docs/reliability.md)"));
  auto doc = parse_strict_yaml(text);
  if (!doc) {
    ConfigError e = make_error(name, ConfigErrc::kSyntax, "", doc.error().message);
    e.line = doc.error().line;
    return unexpected(std::move(e));
  }
  return std::move(*doc);
}

bool is_rigid_transform(const Eigen::Matrix4d& m, double tolerance) {
  if (!m.allFinite()) return false;
  const Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
  if ((r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > tolerance) return false;
  if (std::abs(r.determinant() - 1.0) > tolerance) return false;
  return (m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() <= tolerance;
}

const char* filestorage_text_problem(std::string_view text) noexcept {
  // OpenCV 4.6's FileStorage parser dereferences a null pointer on XML text with a NUL byte in it (SEGV).
  if (text.find('\0') != std::string_view::npos) return "not a text file (NUL byte)";
  // It reads past the end of XML text that stops inside a tag (`<?xml versn=`, `<a b=`: SEGV).
  const auto first = text.find_first_not_of(" \t\r\n");
  const auto last = text.find_last_not_of(" \t\r\n");
  if (first != std::string_view::npos && text[first] == '<' && text[last] != '>') return "XML cut off inside a tag";
  // Its YAML parser does not return on a document marker with text glued to it (`---abc`) followed by further
  // lines (tests/fuzz/corpus/fuzz_camera_yaml/regression_glued_marker_hang.yaml). In YAML a marker is `---` alone or followed by a space; OpenCV writes it alone.
  for (std::size_t at = 0; at < text.size();) {
    const std::size_t eol = std::min(text.find('\n', at), text.size());
    const std::string_view line = text.substr(at, eol - at);
    if (line.size() > 3 && line.substr(0, 3) == "---" && line[3] != ' ' && line[3] != '\t' && line[3] != '\r')
      return "YAML document marker with text glued to it";
    at = eol + 1;
  }
  return nullptr;
}

namespace {

Expected<LoadedCamera, ConfigError> parse_text(std::string_view text, const std::string& name, PoseRequirement pose) {
  auto doc = parse_calibration_document(text, name, "OpenCV YAML calibration");
  if (!doc) return unexpected(doc.error());
  return load_impl(*doc, name, pose);
}

}  // namespace

Expected<LoadedCamera, ConfigError> load_camera_yaml(const std::string& path, PoseRequirement pose) {
  auto text = read_calibration_text(path);
  if (!text) return unexpected(text.error());
  return parse_text(*text, path, pose);
}

Expected<LoadedCamera, ConfigError> parse_camera_yaml(const std::string& text, const std::string& name,
                                                      PoseRequirement pose) {
  if (text.empty()) return unexpected(make_error(name, ConfigErrc::kSyntax, "", "empty calibration text"));
  return parse_text(text, name, pose);
}

Expected<void, ConfigError> save_camera_yaml(const std::string& path, const vision::CameraCalibration& calibration,
                                             bool with_pose) {
  try {
    // Always YAML, whatever the file name says: YAML is the only calibration format the loader reads.
    cv::FileStorage fs(path, cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    if (!fs.isOpened()) {
      return unexpected(make_error(path, ConfigErrc::kFileUnreadable, "", "cannot open file for writing"));
    }
    const auto& p = calibration.model.params();
    fs << "model" << "kannala_brandt4";
    fs << "image_width" << p.width;
    fs << "image_height" << p.height;
    fs << "camera_matrix" << cv::Mat(cv::Matx33d(p.fx, 0, p.cx, 0, p.fy, p.cy, 0, 0, 1));
    fs << "distortion_coefficients" << cv::Mat(cv::Vec4d(p.k[0], p.k[1], p.k[2], p.k[3]));
    fs << "max_incidence_deg" << p.max_incidence / kRadPerDeg;
    if (with_pose) {
      cv::Mat T;
      cv::eigen2cv(Eigen::Matrix4d(calibration.T_robot_camera.matrix()), T);
      fs << "T_robot_camera" << T;
    }
    fs.release();
    return {};
  } catch (const cv::Exception& e) {
    return unexpected(make_error(path, ConfigErrc::kFileUnreadable, "", std::string("write failed: ") + e.what()));
  }
}

}  // namespace safetyd::config

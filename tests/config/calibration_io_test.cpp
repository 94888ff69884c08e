#include "config/calibration_io.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <numbers>

namespace safetyd::config {
namespace {

namespace fs = std::filesystem;

class CalibrationIo : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("safetyd_calib_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const char* name) const { return (dir_ / name).string(); }
  void write(const char* name, const std::string& text) const { std::ofstream(path(name)) << text; }

  static vision::CameraCalibration sample() {
    vision::Kb4Params<double> p;
    p.fx = 151.25;
    p.fy = 150.5;
    p.cx = 320.5;
    p.cy = 239.25;
    p.k = {-0.012, 0.0031, -0.0008, 0.0001};
    p.max_incidence = 92.5 * std::numbers::pi / 180.0;
    p.width = 640;
    p.height = 480;
    vision::CameraCalibration c;
    c.model = vision::Kb4CameraD(p);
    c.T_robot_camera = Eigen::Translation3d(0.2, -0.1, 0.5) * Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ());
    return c;
  }

  fs::path dir_;
};

std::string header() { return "%YAML:1.0\n---\n"; }
std::string good_body() {
  return "image_width: 640\nimage_height: 480\n"
         "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n  data: [150., 0., 320., 0., 150., 240., 0., 0., 1.]\n"
         "distortion_coefficients: !!opencv-matrix\n  rows: 1\n  cols: 4\n  dt: d\n  data: [-0.01, 0.002, 0., 0.]\n";
}

TEST_F(CalibrationIo, RoundTripWritesYamlWhateverTheFileName) {
  for (const char* name : {"cam.yaml", "cam.xml"}) {
    const auto c = sample();
    ASSERT_TRUE(save_camera_yaml(path(name), c).has_value());
    auto loaded = load_camera_yaml(path(name), PoseRequirement::kRequired);
    ASSERT_TRUE(loaded) << loaded.error().to_string();
    const auto& a = loaded->calibration.model.params();
    const auto& b = c.model.params();
    EXPECT_DOUBLE_EQ(a.fx, b.fx);
    EXPECT_DOUBLE_EQ(a.cy, b.cy);
    EXPECT_DOUBLE_EQ(a.k[3], b.k[3]);
    EXPECT_NEAR(a.max_incidence, b.max_incidence, 1e-12);
    EXPECT_EQ(a.width, 640);
    EXPECT_TRUE(loaded->has_pose);
    EXPECT_TRUE(loaded->calibration.T_robot_camera.matrix().isApprox(c.T_robot_camera.matrix(), 1e-12));
  }
}

TEST_F(CalibrationIo, AcceptsRowVectorDistortionAndDefaultsTo90Degrees) {
  write("a.yaml", header() + good_body());
  auto loaded = load_camera_yaml(path("a.yaml"));
  ASSERT_TRUE(loaded) << loaded.error().to_string();
  EXPECT_NEAR(loaded->calibration.model.params().max_incidence, std::numbers::pi / 2, 1e-12);
  EXPECT_FALSE(loaded->has_pose);
  EXPECT_FALSE(load_camera_yaml(path("a.yaml"), PoseRequirement::kRequired));
}

struct BadCase {
  const char* what;
  std::string body;
  ConfigErrc code;
  const char* key;
};

TEST_F(CalibrationIo, BadFilesNameTheKey) {
  const std::string K = "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n  data: [150., 0., 320., 0., 150., 240., 0., 0., 1.]\n";
  const std::string size = "image_width: 640\nimage_height: 480\n";
  const std::vector<BadCase> cases = {
      {"missing K", size + "distortion_coefficients: !!opencv-matrix\n  rows: 4\n  cols: 1\n  dt: d\n  data: [0., 0., 0., 0.]\n",
       ConfigErrc::kMissingKey, "camera_matrix"},
      {"3 coefficients", size + K + "distortion_coefficients: !!opencv-matrix\n  rows: 3\n  cols: 1\n  dt: d\n  data: [0., 0., 0.]\n",
       ConfigErrc::kBadValue, "distortion_coefficients"},
      {"non-monotonic", size + K + "distortion_coefficients: !!opencv-matrix\n  rows: 4\n  cols: 1\n  dt: d\n  data: [-0.6, 0., 0., 0.]\n",
       ConfigErrc::kBadValue, "distortion_coefficients"},
      {"negative width", "image_width: -5\nimage_height: 480\n" + K, ConfigErrc::kOutOfRange, "image_width"},
      {"string width", "image_width: \"wide\"\nimage_height: 480\n" + K, ConfigErrc::kWrongType, "image_width"},
      {"bad model", "model: \"pinhole\"\n" + good_body(), ConfigErrc::kBadValue, "model"},
      {"not rigid", good_body() + "T_robot_camera: !!opencv-matrix\n  rows: 4\n  cols: 4\n  dt: d\n  data: [2., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.]\n",
       ConfigErrc::kBadValue, "T_robot_camera"},
      {"fov too wide", good_body() + "max_incidence_deg: 150\n", ConfigErrc::kOutOfRange, "max_incidence_deg"},
      {"skew", size + "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n  data: [150., 3., 320., 0., 150., 240., 0., 0., 1.]\n" +
                   "distortion_coefficients: !!opencv-matrix\n  rows: 4\n  cols: 1\n  dt: d\n  data: [0., 0., 0., 0.]\n",
       ConfigErrc::kBadValue, "camera_matrix"},
  };
  for (const auto& c : cases) {
    write("bad.yaml", header() + c.body);
    auto r = load_camera_yaml(path("bad.yaml"));
    ASSERT_FALSE(r) << c.what;
    EXPECT_EQ(r.error().code, c.code) << c.what << ": " << r.error().to_string();
    EXPECT_EQ(r.error().key, c.key) << c.what;
    EXPECT_EQ(r.error().file, path("bad.yaml")) << c.what;
  }
}

TEST_F(CalibrationIo, XmlJsonAndUnknownKeysAreRefusedWithFileAndLine) {
  // OpenCV's XML and JSON parsers are not given untrusted text (docs/reliability.md): refused before parsing.
  write("cam.xml", "<?xml version=\"1.0\"?>\n<opencv_storage>\n<image_width>640</image_width>\n</opencv_storage>\n");
  auto xml = load_camera_yaml(path("cam.xml"));
  ASSERT_FALSE(xml);
  EXPECT_EQ(xml.error().code, ConfigErrc::kSyntax);
  EXPECT_NE(xml.error().message.find("only OpenCV YAML"), std::string::npos) << xml.error().to_string();
  write("cam.json", "{ \"image_width\": 640 }\n");
  EXPECT_FALSE(load_camera_yaml(path("cam.json")));

  // A misspelt key is an error, not an ignored line: line 3 = after the two header lines.
  write("typo.yaml", header() + "image_widht: 640\n" + good_body());
  auto typo = load_camera_yaml(path("typo.yaml"));
  ASSERT_FALSE(typo);
  EXPECT_EQ(typo.error().code, ConfigErrc::kUnknownKey);
  EXPECT_EQ(typo.error().key, "image_widht");
  EXPECT_EQ(typo.error().line, 3);
  EXPECT_NE(typo.error().to_string().find(path("typo.yaml") + ":3:"), std::string::npos) << typo.error().to_string();

  // Wrong number of data items names the matrix's data line.
  write("short.yaml", header() + "image_width: 640\nimage_height: 480\n"
                      "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n  data: [150., 0., 320.]\n");
  auto shrt = load_camera_yaml(path("short.yaml"));
  ASSERT_FALSE(shrt);
  EXPECT_EQ(shrt.error().key, "camera_matrix.data");
  EXPECT_EQ(shrt.error().line, 9);
  EXPECT_NE(shrt.error().message.find("expected 9 numbers, found 3"), std::string::npos) << shrt.error().message;
}

TEST_F(CalibrationIo, GarbageAndMissingFiles) {
  write("garbage.yaml", "%YAML:1.0\n---\n: : [ unclosed\n");
  EXPECT_FALSE(load_camera_yaml(path("garbage.yaml")));
  auto missing = load_camera_yaml(path("nope.yaml"));
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ConfigErrc::kFileUnreadable);
}

}  // namespace
}  // namespace safetyd::config

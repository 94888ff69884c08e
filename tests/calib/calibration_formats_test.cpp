// ROS camera_info, Kalibr camchain, safetyd stereo YAML and detected-point files: round trips, the layouts the
// other tools actually write, and errors that name the file, line and key.
#include "config/calibration_formats.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <numbers>

#include <opencv2/core.hpp>
#include <unistd.h>

namespace safetyd::config {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

std::string temp_path(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("safetyd_formats_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

vision::Kb4CameraD lens(double fx = 161.25, double k1 = 0.0312) {
  vision::Kb4Params<double> p;
  p.fx = fx;
  p.fy = 160.875;
  p.cx = 321.0625;
  p.cy = 238.4375;
  p.k = {k1, -0.00612, 0.000803, -0.0000514};
  p.max_incidence = 92.5 * kDeg;
  p.width = 640;
  p.height = 480;
  return vision::Kb4CameraD(p);
}

void expect_same(const vision::Kb4CameraD& a, const vision::Kb4CameraD& b) {
  const auto& p = a.params();
  const auto& q = b.params();
  EXPECT_EQ(p.fx, q.fx);
  EXPECT_EQ(p.fy, q.fy);
  EXPECT_EQ(p.cx, q.cx);
  EXPECT_EQ(p.cy, q.cy);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_EQ(p.k[i], q.k[i]) << i;
  EXPECT_EQ(p.width, q.width);
  EXPECT_EQ(p.height, q.height);
}

// --- ROS ---------------------------------------------------------------------------------------------------

// The layout camera_calibration_parsers writes (here with equidistant as distortion model).
constexpr const char* kRosText = R"(image_width: 752
image_height: 480
camera_name: cam_fisheye
camera_matrix:
  rows: 3
  cols: 3
  data: [300.5, 0, 376.25, 0, 301.75, 240.5, 0, 0, 1]
distortion_model: equidistant
distortion_coefficients:
  rows: 1
  cols: 4
  data: [-0.021, 0.0032, -0.0011, 0.0002]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [300.5, 0, 376.25, 0, 0, 301.75, 240.5, 0, 0, 0, 1, 0]
)";

TEST(RosCameraInfo, ReadsTheCalibratorsLayout) {
  const auto info = parse_ros_camera_info(kRosText, "ros.yaml");
  ASSERT_TRUE(info) << info.error().to_string();
  const auto& p = info->model.params();
  EXPECT_EQ(info->camera_name, "cam_fisheye");
  EXPECT_EQ(p.width, 752);
  EXPECT_EQ(p.height, 480);
  EXPECT_DOUBLE_EQ(p.fx, 300.5);
  EXPECT_DOUBLE_EQ(p.fy, 301.75);
  EXPECT_DOUBLE_EQ(p.cx, 376.25);
  EXPECT_DOUBLE_EQ(p.cy, 240.5);
  EXPECT_DOUBLE_EQ(p.k[0], -0.021);
  EXPECT_DOUBLE_EQ(p.k[3], 0.0002);
  EXPECT_NEAR(p.max_incidence, kDefaultMaxIncidenceDeg * kDeg, 1e-15);
  EXPECT_DOUBLE_EQ(info->projection(1, 2), 240.5);
}

TEST(RosCameraInfo, RoundTripIsLossless) {
  RosCameraInfo info;
  info.camera_name = "left";
  info.model = lens();
  const std::string path = temp_path("ros_roundtrip.yaml");
  ASSERT_TRUE(save_ros_camera_info(path, info));
  const auto back = load_ros_camera_info(path, PlumbBobPolicy::kReject, 92.5);
  ASSERT_TRUE(back) << back.error().to_string();
  expect_same(back->model, info.model);
  EXPECT_EQ(back->camera_name, "left");
  EXPECT_EQ(back->distortion_model, "equidistant");
}

TEST(RosCameraInfo, PlumbBobNeedsAnExplicitPolicy) {
  // ROS's fisheye calibrator writes plumb_bob for its four equidistant coefficients.
  std::string text = kRosText;
  text.replace(text.find("equidistant"), std::string("equidistant").size(), "plumb_bob");
  const auto strict = parse_ros_camera_info(text, "ost.yaml");
  ASSERT_FALSE(strict);
  EXPECT_EQ(strict.error().key, "distortion_model");
  EXPECT_EQ(strict.error().line, 8);
  EXPECT_NE(strict.error().message.find("assume-equidistant"), std::string::npos);
  EXPECT_TRUE(parse_ros_camera_info(text, "ost.yaml", PlumbBobPolicy::kTreatAsEquidistant));
  // A genuine plumb_bob file has 5 coefficients: never silently read as equidistant.
  std::string five = text;
  five.replace(five.find("cols: 4\n  data: [-0.021"), std::string("cols: 4\n  data: [-0.021").size(),
               "cols: 5\n  data: [0.1, -0.021");
  const auto bad = parse_ros_camera_info(five, "ost5.yaml", PlumbBobPolicy::kTreatAsEquidistant);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().key, "distortion_coefficients");
}

TEST(RosCameraInfo, ErrorsNameFileLineAndKey) {
  std::string text = kRosText;
  text.replace(text.find("image_height: 480"), 17, "image_hieght: 480");
  auto e = parse_ros_camera_info(text, "typo.yaml");
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().file, "typo.yaml");
  EXPECT_EQ(e.error().code, ConfigErrc::kUnknownKey);
  EXPECT_EQ(e.error().key, "image_hieght");
  EXPECT_EQ(e.error().line, 2);

  text = kRosText;
  text.replace(text.find("  data: [300.5, 0, 376.25"), 25, "  data: [300.5, 0, 376.25, 7");
  e = parse_ros_camera_info(text, "size.yaml");
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().key, "camera_matrix.data");
  EXPECT_EQ(e.error().line, 7);

  text = kRosText;
  text.replace(text.find("300.5, 0, 376.25"), 5, "abc");
  e = parse_ros_camera_info(text, "nan.yaml");
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().code, ConfigErrc::kWrongType);

  e = parse_ros_camera_info("image_width: 10\n  bad: indentation\n", "indent.yaml");
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().line, 2);
  EXPECT_FALSE(load_ros_camera_info("/nonexistent/ost.yaml"));
}

// --- Kalibr ------------------------------------------------------------------------------------------------

// Kalibr's camchain layout: T_cn_cnm1 rows as a block sequence at the key's own indentation, comments allowed.
constexpr const char* kKalibrText = R"(cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.0116, 0.0238, -0.0189, 0.0051]
  distortion_model: equidistant
  intrinsics: [281.25, 280.5, 421.75, 404.0]
  resolution: [848, 800]
  rostopic: /camera/fisheye1/image_raw
cam1:
  T_cn_cnm1:   # camera 0 points into camera 1
  - [0.9999, 0.0, 0.014141782, -0.0641]
  - [0.0, 1.0, 0.0, 0.0002]
  - [-0.014141782, 0.0, 0.9999, 0.0001]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [-0.0103, 0.0216, -0.0174, 0.0046]
  distortion_model: equidistant
  intrinsics: [280.75, 280.0, 418.5, 401.25]
  resolution: [848, 800]
  rostopic: /camera/fisheye2/image_raw
)";

TEST(KalibrCamchain, ReadsTheCamchainLayout) {
  const auto chain = parse_kalibr_camchain(kKalibrText, "camchain.yaml");
  ASSERT_TRUE(chain) << chain.error().to_string();
  ASSERT_EQ(chain->cameras.size(), 2u);
  const auto& c0 = chain->cameras[0];
  const auto& c1 = chain->cameras[1];
  EXPECT_FALSE(c0.T_cn_cnm1);
  ASSERT_TRUE(c1.T_cn_cnm1);
  EXPECT_DOUBLE_EQ(c0.model.params().fx, 281.25);
  EXPECT_DOUBLE_EQ(c0.model.params().cy, 404.0);
  EXPECT_DOUBLE_EQ(c1.model.params().k[2], -0.0174);
  EXPECT_EQ(c1.model.params().width, 848);
  EXPECT_DOUBLE_EQ(c1.T_cn_cnm1->translation().x(), -0.0641);
  EXPECT_DOUBLE_EQ(c1.T_cn_cnm1->linear()(0, 2), 0.014141782);
  EXPECT_EQ(c1.rostopic, "/camera/fisheye2/image_raw");
  ASSERT_EQ(c1.cam_overlaps.size(), 1u);
  EXPECT_EQ(c1.cam_overlaps[0], 0);
}

TEST(KalibrCamchain, CameraOverlapsMustBeSmallIntegers) {
  // Fuzz finding (fuzz_kalibr_camchain long run): cam_overlaps [3.3e88] was cast to int (undefined behaviour).
  for (const char* bad : {"[3.33e88]", "[-1]", "[0.5]", "[.nan]"}) {
    std::string text = kKalibrText;
    text.replace(text.find("[1]"), 3, bad);
    const auto r = parse_kalibr_camchain(text, "camchain.yaml");
    ASSERT_FALSE(r) << bad;
    EXPECT_EQ(r.error().key, "cam0.cam_overlaps") << bad << ": " << r.error().to_string();
    EXPECT_EQ(r.error().line, 2) << bad;
  }
}

TEST(KalibrCamchain, RoundTripIsLossless) {
  KalibrCamchain chain;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 0.9, 0.1).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(-0.40012345678, 0.001, -0.0005);
  chain.cameras.push_back({lens(), std::nullopt, "/cam0/image_raw", {1}});
  chain.cameras.push_back({lens(162.5, 0.028), T, "/cam1/image_raw", {0}});
  const std::string path = temp_path("camchain.yaml");
  ASSERT_TRUE(save_kalibr_camchain(path, chain));
  const auto back = load_kalibr_camchain(path, 92.5);
  ASSERT_TRUE(back) << back.error().to_string();
  ASSERT_EQ(back->cameras.size(), 2u);
  expect_same(back->cameras[0].model, chain.cameras[0].model);
  expect_same(back->cameras[1].model, chain.cameras[1].model);
  ASSERT_TRUE(back->cameras[1].T_cn_cnm1);
  EXPECT_EQ(back->cameras[1].T_cn_cnm1->matrix(), T.matrix());
  EXPECT_EQ(back->cameras[1].rostopic, "/cam1/image_raw");
}

TEST(KalibrCamchain, RejectsOtherModelsAndBadTransforms) {
  std::string text = kKalibrText;
  text.replace(text.find("distortion_model: equidistant"), 29, "distortion_model: radtan");
  auto e = parse_kalibr_camchain(text, "radtan.yaml");
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().key, "cam0.distortion_model");
  EXPECT_EQ(e.error().line, 5);

  text = kKalibrText;
  text.replace(text.find("camera_model: pinhole"), 21, "camera_model: omni");
  e = parse_kalibr_camchain(text, "omni.yaml");
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().key, "cam0.camera_model");

  text = kKalibrText;
  text.replace(text.find("- [0.9999, 0.0"), 14, "- [1.5, 0.0");
  e = parse_kalibr_camchain(text, "nonrigid.yaml");
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().key, "cam1.T_cn_cnm1");
  EXPECT_EQ(e.error().line, 10);

  text = kKalibrText;
  const auto t0 = text.find("  T_cn_cnm1:");
  const auto t1 = text.find("  cam_overlaps: [0]");
  text.erase(t0, t1 - t0);
  e = parse_kalibr_camchain(text, "missing.yaml");
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().code, ConfigErrc::kMissingKey);
  EXPECT_EQ(e.error().key, "cam1.T_cn_cnm1");

  e = parse_kalibr_camchain("cam1:\n  camera_model: pinhole\n", "order.yaml");
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().key, "cam1");
}

// --- Stereo YAML -------------------------------------------------------------------------------------------

vision::StereoRig sample_rig() {
  vision::StereoRig rig;
  rig.cameras[0].model = lens();
  rig.cameras[1].model = lens(159.5, 0.0295);
  rig.cameras[0].T_robot_camera =
      Eigen::Translation3d(0.2, 0.01, 0.5) * Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitX());
  rig.cameras[1].T_robot_camera = Eigen::Translation3d(-0.2, -0.005, 0.502) *
                                  Eigen::AngleAxisd(1.57, Eigen::Vector3d::UnitZ()) *
                                  Eigen::AngleAxisd(-0.02, Eigen::Vector3d::UnitY());
  return rig;
}

TEST(StereoYaml, RoundTripKeepsModelsAndOpenCvsRAndT) {
  const vision::StereoRig rig = sample_rig();
  StereoCalibration s = stereo_from_rig(rig);
  s.rms_px = 0.4321;
  // OpenCV's definition: X1 = R X0 + T for a point given in both camera frames.
  const Eigen::Vector3d X_robot(1.0, 2.0, 1.5);
  const Eigen::Vector3d X0 = rig.cameras[0].T_robot_camera.inverse() * X_robot;
  const Eigen::Vector3d X1 = rig.cameras[1].T_robot_camera.inverse() * X_robot;
  EXPECT_LT((s.R * X0 + s.T - X1).norm(), 1e-12);
  EXPECT_NEAR(s.baseline_m(), (rig.cameras[0].T_robot_camera.translation() - rig.cameras[1].T_robot_camera.translation()).norm(), 1e-12);

  const std::string path = temp_path("stereo.yaml");
  ASSERT_TRUE(save_stereo_yaml(path, s));
  const auto back = load_stereo_yaml(path);
  ASSERT_TRUE(back) << back.error().to_string();
  expect_same(back->models[0], s.models[0]);
  expect_same(back->models[1], s.models[1]);
  EXPECT_LT((back->R - s.R).norm(), 1e-15);
  EXPECT_LT((back->T - s.T).norm(), 1e-15);
  EXPECT_DOUBLE_EQ(back->rms_px, 0.4321);
  const auto r2 = back->rig();
  ASSERT_TRUE(r2);
  EXPECT_LT((r2->cameras[1].T_robot_camera.matrix() - rig.cameras[1].T_robot_camera.matrix()).norm(), 1e-12);
}

TEST(StereoYaml, RejectsInconsistentFiles) {
  const std::string path = temp_path("stereo_bad.yaml");
  StereoCalibration s = stereo_from_rig(sample_rig());
  ASSERT_TRUE(save_stereo_yaml(path, s));
  // Edit the baseline so that it no longer equals |T|.
  {
    std::ifstream f(path);
    std::string text((std::istreambuf_iterator<char>(f)), {});
    const auto at = text.find("baseline_m: ");
    ASSERT_NE(at, std::string::npos);
    text.replace(at, text.find('\n', at) - at, "baseline_m: 0.5");
    std::ofstream(path) << text;
  }
  const auto e = load_stereo_yaml(path);
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().code, ConfigErrc::kCrossField);
  EXPECT_EQ(e.error().key, "baseline_m");
  EXPECT_FALSE(load_stereo_yaml("/nonexistent/stereo.yaml"));
}

std::string read_all(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), {}};
}

int line_of(const std::string& text, const std::string& needle) {
  const auto at = text.find(needle);
  if (at == std::string::npos) return -1;
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(at), '\n'));
}

// The stereo file is read by the strict reader (not cv::FileStorage): what OpenCV wrote reads back from text as from
// the file, and errors name the key and the line, as for a camera file.
TEST(StereoYaml, StrictReaderNamesKeyAndLine) {
  const std::string path = temp_path("stereo_strict.yaml");
  ASSERT_TRUE(save_stereo_yaml(path, stereo_from_rig(sample_rig())));
  const std::string text = read_all(path);
  const auto from_text = parse_stereo_yaml(text, "stereo.yaml");
  ASSERT_TRUE(from_text) << from_text.error().to_string();
  const auto from_file = load_stereo_yaml(path);
  ASSERT_TRUE(from_file);
  EXPECT_EQ((from_text->R - from_file->R).norm(), 0.0);
  EXPECT_EQ((from_text->T - from_file->T).norm(), 0.0);

  // An unknown key is an error at its line.
  const std::string extra = text + "reprojection_error: 0.3\n";
  const auto unknown = parse_stereo_yaml(extra, "stereo.yaml");
  ASSERT_FALSE(unknown);
  EXPECT_EQ(unknown.error().code, ConfigErrc::kUnknownKey);
  EXPECT_EQ(unknown.error().key, "reprojection_error");
  EXPECT_EQ(unknown.error().line, line_of(extra, "reprojection_error"));

  // A bad number inside camera 1's matrix names camera_1's key and the line of its data.
  std::string bad = text;
  const auto cam1 = bad.find("camera_1:");
  ASSERT_NE(cam1, std::string::npos);
  const auto data = bad.find("data: [", bad.find("camera_matrix:", cam1));
  ASSERT_NE(data, std::string::npos);
  bad.insert(data + 7, "x");
  const auto e = parse_stereo_yaml(bad, "stereo.yaml");
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().code, ConfigErrc::kWrongType) << e.error().to_string();
  EXPECT_EQ(e.error().key, "camera_1.camera_matrix.data");
  EXPECT_EQ(e.error().line, line_of(bad, "data: [x"));
  EXPECT_EQ(e.error().file, "stereo.yaml");

  // Missing camera, wrong format tag, XML: refused with the key (XML is never handed to OpenCV's parser).
  std::string no_cam1 = text.substr(0, cam1);
  const auto m = parse_stereo_yaml(no_cam1, "stereo.yaml");
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().key, "camera_1");
  std::string fmt = text;
  fmt.replace(fmt.find("safetyd-stereo"), 14, "opencv-stereo");
  const auto f = parse_stereo_yaml(fmt, "stereo.yaml");
  ASSERT_FALSE(f);
  EXPECT_EQ(f.error().key, "format");
  const auto xml = parse_stereo_yaml("<?xml version=\"1.0\"?>\n<opencv_storage>\n</opencv_storage>\n", "s.xml");
  ASSERT_FALSE(xml);
  EXPECT_EQ(xml.error().code, ConfigErrc::kSyntax);
  EXPECT_FALSE(parse_stereo_yaml("", "empty.yaml"));
}

// The writer writes YAML whatever the name ends with, so what it writes can always be read back.
TEST(StereoYaml, AnXmlFileNameStillGetsYaml) {
  const std::string path = temp_path("stereo_named.xml");
  ASSERT_TRUE(save_stereo_yaml(path, stereo_from_rig(sample_rig())));
  const auto back = load_stereo_yaml(path);
  ASSERT_TRUE(back) << back.error().to_string();
}

// --- Points ------------------------------------------------------------------------------------------------

TEST(PointsFiles, RoundTripInYamlAndXml) {
  std::vector<std::vector<cv::Point2d>> img{{{1.5, 2.25}, {3.0, 4.125}}, {{5.5, 6.5}, {7.0, 8.0}, {9.25, 10.5}}};
  std::vector<std::vector<cv::Point3d>> obj{{{0, 0, 0}, {0.03, 0, 0}}, {{0, 0, 0}, {0.03, 0, 0}, {0.06, 0, 0}}};
  for (const char* ext : {".yaml", ".xml"}) {
    const std::string ip = temp_path(std::string("img") + ext);
    const std::string op = temp_path(std::string("obj") + ext);
    ASSERT_TRUE(save_image_points(ip, img));
    ASSERT_TRUE(save_object_points(op, obj));
    const auto i2 = load_image_points(ip);
    const auto o2 = load_object_points(op);
    ASSERT_TRUE(i2) << i2.error().to_string();
    ASSERT_TRUE(o2) << o2.error().to_string();
    EXPECT_EQ(*i2, img);
    EXPECT_EQ(*o2, obj);
  }
}

TEST(PointsFiles, OpenCvTestDataLayoutAndErrors) {
  // OpenCV's fisheye test data: flat sequences of numbers per view.
  const std::string p = temp_path("flat.xml");
  std::ofstream(p) << "<?xml version=\"1.0\"?>\n<opencv_storage>\n<image_0>\n  1. 2. 3. 4.</image_0>\n"
                      "<image_1>\n  5. 6.</image_1>\n</opencv_storage>\n";
  const auto pts = load_image_points(p);
  ASSERT_TRUE(pts) << pts.error().to_string();
  ASSERT_EQ(pts->size(), 2u);
  EXPECT_EQ((*pts)[0][1], cv::Point2d(3, 4));
  // Three numbers are not a whole number of image points.
  const std::string q = temp_path("odd.yaml");
  std::ofstream(q) << "%YAML:1.0\n---\nimage_0: [1., 2., 3.]\n";
  const auto odd = load_image_points(q);
  ASSERT_FALSE(odd);
  EXPECT_EQ(odd.error().key, "image_0");
  const std::string r = temp_path("none.yaml");
  std::ofstream(r) << "%YAML:1.0\n---\nfoo: 1\n";
  EXPECT_FALSE(load_object_points(r));
}

}  // namespace
}  // namespace safetyd::config

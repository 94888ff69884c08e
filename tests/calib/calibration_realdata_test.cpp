// Real fisheye calibration images (../shared/data, see its README): ROS image_pipeline's fisheye reference set
// against the ROS calibrator's own result (ost.yaml), and the OCamCalib test images (RMS reported).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "calibration.hpp"
#include "config/calibration_formats.hpp"

namespace safetyd::calib {
namespace {

std::filesystem::path data_dir() {
  if (const char* env = std::getenv("SAFETYD_DATA")) return env;
  return std::filesystem::path(SAFETYD_SOURCE_DIR) / ".." / "shared" / "data";
}

#define REQUIRE_DATA(sub)                                                                                 \
  const std::filesystem::path dir = data_dir() / (sub);                                                   \
  if (!std::filesystem::is_directory(dir))                                                                \
  GTEST_SKIP() << "real data folder " << dir << " is absent (set SAFETYD_DATA to the shared data folder)"

// Calibrates the ROS reference images and compares the result with ost.yaml.
void ros_reference(const std::filesystem::path& dir, CornerRefinement refine, double max_mapping_px) {
  // The square size is not recorded; the intrinsics do not depend on it.
  const Board board{8, 6, 0.025};
  auto files = expand_glob((dir / "left-*.png").string());
  ASSERT_TRUE(files) << files.error().message;
  auto det = detect_views(*files, board, nullptr, refine);
  ASSERT_TRUE(det) << det.error().message;
  std::printf("board found in %zu of %zu images\n", det->views.size(), files->size());
  IntrinsicOptions opt;
  opt.max_incidence_deg = 90.0;
  auto res = calibrate_intrinsic(det->views, det->image_size, opt, [](const std::string& s) { std::printf("%s\n", s.c_str()); });
  ASSERT_TRUE(res) << res.error().message;
  // ost.yaml says plumb_bob, but its four coefficients are the ROS fisheye calibrator's equidistant ones.
  const auto ost = config::load_ros_camera_info((dir / "ost.yaml").string(), config::PlumbBobPolicy::kTreatAsEquidistant);
  ASSERT_TRUE(ost) << ost.error().to_string();
  const auto& p = res->model.params();
  const auto& q = ost->model.params();
  std::printf("rms %.4f px over %zu views (%zu dropped)\n", res->rms_px, res->used.size(), res->dropped.size());
  std::printf("K: fx %.3f (ost %.3f) fy %.3f (%.3f) cx %.3f (%.3f) cy %.3f (%.3f)\n", p.fx, q.fx, p.fy, q.fy, p.cx, q.cx,
              p.cy, q.cy);
  std::printf("D: %.6f %.6f %.6f %.6f (ost %.6f %.6f %.6f %.6f)\n", p.k[0], p.k[1], p.k[2], p.k[3], q.k[0], q.k[1],
              q.k[2], q.k[3]);
  ::testing::Test::RecordProperty("rms_px", std::to_string(res->rms_px));
  EXPECT_NEAR(p.fx, q.fx, 1.0);
  EXPECT_NEAR(p.fy, q.fy, 1.0);
  EXPECT_NEAR(p.cx, q.cx, 1.0);
  EXPECT_NEAR(p.cy, q.cy, 1.0);
  // The four KB4 coefficients trade off against each other, so what any calibration must agree on is the mapping:
  // every ray the boards covered (incidence 0-76 degrees) must land close to where ost.yaml's model puts it.
  double worst_px = 0.0, worst_dk = 0.0;
  for (double th = 0.0; th <= 76.0; th += 0.5) {
    for (double ph = 0.0; ph < 360.0; ph += 15.0) {
      const double t = th * M_PI / 180.0, f = ph * M_PI / 180.0;
      const Eigen::Vector3d ray(std::sin(t) * std::cos(f), std::sin(t) * std::sin(f), std::cos(t));
      const auto a = res->model.project(ray);
      const auto b = ost->model.project(ray);
      ASSERT_TRUE(a && b) << "incidence " << th << " deg";
      worst_px = std::max(worst_px, (*a - *b).norm());
    }
  }
  for (std::size_t i = 0; i < 4; ++i) worst_dk = std::max(worst_dk, std::abs(p.k[i] - q.k[i]));
  std::printf("largest pixel difference to ost.yaml's model over 0-76 deg: %.3f px; largest |dk| %.4f\n", worst_px,
              worst_dk);
  ::testing::Test::RecordProperty("max_mapping_difference_px", std::to_string(worst_px));
  ::testing::Test::RecordProperty("max_coefficient_difference", std::to_string(worst_dk));
  EXPECT_LT(worst_px, max_mapping_px);
  EXPECT_LT(res->rms_px, 1.0);
  if (refine == CornerRefinement::kTwoScale) {
    // With the ROS calibrator's own corner procedure the coefficients themselves must agree (issue 4: D within
    // 2e-3 of ost.yaml).
    for (std::size_t i = 0; i < 4; ++i) EXPECT_NEAR(p.k[i], q.k[i], 2e-3) << "k" << i + 1;
  }
}

// Our default refinement (half-spacing window at full resolution): the mapping within 1 px of ost.yaml's. Its
// coefficients differ by up to 3.1e-3 (k3): the corners differ from the ones ROS refined.
TEST(RealData, RosFisheyeReferenceMatchesOstYaml) {
  REQUIRE_DATA("fisheye-calib-ros-mono");
  ros_reference(dir, CornerRefinement::kFullResolution, 1.0);
}

// The ROS calibrator's two-scale refinement (safety-calib intrinsic --corner-refinement ros): the same corners
// procedure as the tool that wrote ost.yaml, so K within 1 px, D within 2e-3 and the mapping within 0.5 px.
TEST(RealData, RosFisheyeWithRosCornerRefinementReproducesOstYaml) {
  REQUIRE_DATA("fisheye-calib-ros-mono");
  ros_reference(dir, CornerRefinement::kTwoScale, 0.5);
}

void ocam_set(const std::filesystem::path& dir, const std::string& prefix, double square_m, std::size_t min_found) {
  // The data README gives a 5 x 7 board (4 x 6 inner corners), but the boards in the images have 6 x 8 inner
  // corners: OpenCV finds 6 x 8 in 15 of 15 (Fisheye1) and 12 of 16 (Fisheye2) images, and 4 x 6 only as a
  // piece of the larger board (which find_chessboard rejects).
  const Board board{6, 8, square_m};
  auto files = expand_glob((dir / (prefix + "_*.jpg")).string());
  ASSERT_TRUE(files) << files.error().message;
  auto det = detect_views(*files, board, nullptr);
  ASSERT_TRUE(det) << det.error().message;
  std::printf("%s: board found in %zu of %zu images\n", prefix.c_str(), det->views.size(), files->size());
  EXPECT_GE(det->views.size(), min_found);
  IntrinsicOptions opt;
  opt.max_incidence_deg = 90.0;
  auto res = calibrate_intrinsic(det->views, det->image_size, opt, [](const std::string& s) { std::printf("%s\n", s.c_str()); });
  ASSERT_TRUE(res) << res.error().message;
  const auto& p = res->model.params();
  std::printf("%s: rms %.4f px over %zu views (%zu dropped); fx %.2f fy %.2f cx %.2f cy %.2f k %.5f %.5f %.5f %.5f; "
              "boards reach %.1f deg\n",
              prefix.c_str(), res->rms_px, res->used.size(), res->dropped.size(), p.fx, p.fy, p.cx, p.cy, p.k[0], p.k[1],
              p.k[2], p.k[3], res->max_observed_incidence_deg);
  ::testing::Test::RecordProperty(prefix + "_rms_px", std::to_string(res->rms_px));
  // No reference numbers exist for this set: the RMS is reported; it must at least be a sub-pixel-class fit
  // (corner detection noise), which a wrong model or a mismatched corner order would not give.
  EXPECT_LT(res->rms_px, 2.0);
  EXPECT_GT(p.cx, 0.3 * p.width);
  EXPECT_LT(p.cx, 0.7 * p.width);
}

TEST(RealData, OcamCalibFisheye1) {
  REQUIRE_DATA("fisheye-ocamcalib");
  ocam_set(dir, "Fisheye1", 0.0325, 15);
}

TEST(RealData, OcamCalibFisheye2) {
  REQUIRE_DATA("fisheye-ocamcalib");
  ocam_set(dir, "Fisheye2", 0.117, 12);
}

}  // namespace
}  // namespace safetyd::calib

#include "daemon/annotate.hpp"

#include <algorithm>
#include <cmath>
#include <optional>

#include <opencv2/imgproc.hpp>

namespace safetyd::daemon {

cv::Scalar state_colour(safety::SafetyState s) {
  switch (s) {
    case safety::SafetyState::kRun: return {60, 170, 60};
    case safety::SafetyState::kSlow: return {0, 200, 230};
    case safety::SafetyState::kStop: return {40, 40, 220};
    case safety::SafetyState::kFault: return {160, 40, 160};
  }
  return {0, 0, 0};
}

// By bisection along 72 rays from the base centre (the distance to a convex solid grows monotonically along a ray
// from inside it).
std::vector<Eigen::Vector3d> iso_distance_contour(const safety::BaseFootprint& base, double d) {
  std::vector<Eigen::Vector3d> pts;
  const double z = base.height_m;
  for (int k = 0; k <= 72; ++k) {
    const double a = 2.0 * M_PI * k / 72.0;
    const Eigen::Vector3d dir(std::cos(a), std::sin(a), 0.0);
    const Eigen::Vector3d c(base.centre_xy.x(), base.centre_xy.y(), z);
    double lo = 0.0, hi = d + std::max(base.length_m, std::max(base.width_m, 2.0 * base.radius_m));
    for (int it = 0; it < 40; ++it) {
      const double mid = 0.5 * (lo + hi);
      (safety::point_base_distance(c + mid * dir, base) < d ? lo : hi) = mid;
    }
    pts.push_back(c + hi * dir);
  }
  return pts;
}

void draw_contour(cv::Mat3b& img, const vision::CameraCalibration& cam, const std::vector<Eigen::Vector3d>& pts,
                  const cv::Scalar& colour) {
  const Eigen::Isometry3d T = cam.T_robot_camera.inverse();
  std::optional<cv::Point> prev;
  for (const auto& p : pts) {
    const auto px = cam.model.project(T * p);
    if (!px) {
      prev.reset();
      continue;
    }
    const cv::Point q(static_cast<int>(std::lround(px->x())), static_cast<int>(std::lround(px->y())));
    if (prev) cv::line(img, *prev, q, colour, 1, cv::LINE_AA);
    prev = q;
  }
}

void draw_zones(cv::Mat3b& view, const vision::CameraCalibration& cam, const safety::BaseFootprint& base,
                const DemoZones& zones) {
  draw_contour(view, cam, iso_distance_contour(base, zones.warning_m), {0, 200, 230});
  draw_contour(view, cam, iso_distance_contour(base, zones.protective_m), {40, 40, 220});
}

}  // namespace safetyd::daemon

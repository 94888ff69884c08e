#include "safety/detectability.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

namespace safetyd::safety {

bool sphere_image(const vision::CameraCalibration& cam, const Eigen::Vector3d& c, double r, SphereImage& out) noexcept {
  constexpr int kOutline = 32;
  const Eigen::Vector3d o = cam.T_robot_camera.translation();
  const Eigen::Vector3d v = c - o;
  const double dist = v.norm();
  if (!(dist > r) || !(r > 0.0)) return false;
  const Eigen::Vector3d a = v / dist;
  // Any two unit vectors perpendicular to the view direction.
  const Eigen::Vector3d helper = std::abs(a.z()) < 0.9 ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitX();
  const Eigen::Vector3d u = a.cross(helper).normalized();
  const Eigen::Vector3d w = a.cross(u);
  // The outline is the cone of tangent rays: half-angle asin(r / dist) around the view direction.
  const double s = r / dist;
  const double ca = std::sqrt(1.0 - s * s);
  const Eigen::Matrix3d R_cam_robot = cam.T_robot_camera.linear().transpose();
  // Outline points past the field of view are moved onto its rim (same azimuth): the polygon is then the sphere's
  // image clipped to the image circle, i.e. the part a camera sees of a large sphere that reaches below its horizon.
  const double rim = cam.model.params().max_incidence - 1e-6;
  std::array<Eigen::Vector2d, kOutline> px;
  int inside = 0;
  for (int k = 0; k < kOutline; ++k) {
    const double phi = 2.0 * std::numbers::pi * k / kOutline;
    Eigen::Vector3d d = R_cam_robot * (ca * a + s * (std::cos(phi) * u + std::sin(phi) * w));
    const double rho = d.head<2>().norm();
    if (std::atan2(rho, d.z()) > rim) {
      if (!(rho > 0.0)) return false;
      d = Eigen::Vector3d(std::sin(rim) * d.x() / rho, std::sin(rim) * d.y() / rho, std::cos(rim));
    } else {
      ++inside;
    }
    const auto q = cam.model.project(d);  // central model: a direction projects like any point on it
    if (!q) return false;
    px[static_cast<std::size_t>(k)] = *q;
  }
  if (inside == 0) return false;
  // The sensor may crop the image circle (a 185-degree circle wider than a 4:3 sensor's height): clip the outline
  // to the image's pixel area (Sutherland-Hodgman against its four sides).
  std::array<Eigen::Vector2d, kOutline + 8> a_buf, b_buf;
  std::size_t n = kOutline;
  for (std::size_t k = 0; k < n; ++k) a_buf[k] = px[k];
  const double lo_x = -0.5, lo_y = -0.5, hi_x = cam.model.width() - 0.5, hi_y = cam.model.height() - 0.5;
  for (int side = 0; side < 4 && n > 0; ++side) {
    const auto in = [&](const Eigen::Vector2d& p) {
      switch (side) {
        case 0:
          return p.x() >= lo_x;
        case 1:
          return p.x() <= hi_x;
        case 2:
          return p.y() >= lo_y;
        default:
          return p.y() <= hi_y;
      }
    };
    const auto cut = [&](const Eigen::Vector2d& p, const Eigen::Vector2d& q) {
      const double t = side == 0   ? (lo_x - p.x()) / (q.x() - p.x())
                       : side == 1 ? (hi_x - p.x()) / (q.x() - p.x())
                       : side == 2 ? (lo_y - p.y()) / (q.y() - p.y())
                                   : (hi_y - p.y()) / (q.y() - p.y());
      return Eigen::Vector2d(p + t * (q - p));
    };
    std::size_t m = 0;
    for (std::size_t k = 0; k < n; ++k) {
      const Eigen::Vector2d& p = a_buf[k];
      const Eigen::Vector2d& q = a_buf[(k + 1) % n];
      const bool pi = in(p), qi = in(q);
      if (pi && m < b_buf.size()) b_buf[m++] = p;
      if (pi != qi && m < b_buf.size()) b_buf[m++] = cut(p, q);
    }
    a_buf = b_buf;
    n = m;
  }
  if (n < 3) return false;
  double twice_area = 0.0, perimeter = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d& p0 = a_buf[k];
    const Eigen::Vector2d& p1 = a_buf[(k + 1) % n];
    twice_area += p0.x() * p1.y() - p1.x() * p0.y();
    perimeter += (p1 - p0).norm();
  }
  if (!(perimeter > 0.0)) return false;
  // Smallest width of the (convex) polygon: over its edges, the farthest vertex from the edge's line.
  double width = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d e = a_buf[(k + 1) % n] - a_buf[k];
    const double len = e.norm();
    if (!(len > 1e-9)) continue;
    double far = 0.0;
    for (std::size_t j = 0; j < n; ++j) {
      const Eigen::Vector2d vj = a_buf[j] - a_buf[k];
      far = std::max(far, std::abs(e.x() * vj.y() - e.y() * vj.x()) / len);
    }
    width = std::min(width, far);
  }
  out.area_px = 0.5 * std::abs(twice_area);
  out.width_px = std::isfinite(width) ? width : 0.0;
  return true;
}

double monitored_radius_m(const RobotGeometry& robot, double field_m) noexcept {
  const BaseFootprint& b = robot.base;
  const double base =
      b.centre_xy.norm() + (b.shape == BaseShape::kBox ? 0.5 * std::hypot(b.length_m, b.width_m) : b.radius_m);
  double arm = robot.arm.T_robot_armbase.translation().head<2>().norm() + robot.arm.tool_length_m;
  for (const DhJoint& j : robot.arm.dh) arm += std::abs(j.a_prev_m) + std::abs(j.d_m);
  arm += *std::max_element(robot.arm.radius_m.begin(), robot.arm.radius_m.end());
  return field_m + std::max(base, arm) + robot.margin_m;
}

Expected<DetectabilityResult, DetectabilityErrc> check_detectability(const vision::StereoRig& rig,
                                                                     const DetectabilityParams& p) {
  const auto pos = [](double x) { return std::isfinite(x) && x > 0.0; };
  if (!pos(p.detection_capability_m) || !pos(p.monitored_radius_m) || !std::isfinite(p.z_min_m) ||
      !std::isfinite(p.z_max_m) || p.z_min_m > p.z_max_m || p.min_blob_px < 1 || !std::isfinite(p.min_width_px) ||
      p.min_width_px < 0.0 || p.azimuth_steps < 1 || p.height_steps < 1)
    return unexpected(DetectabilityErrc::kBadParams);
  const double r = 0.5 * p.detection_capability_m;
  DetectabilityResult res;
  res.worst_area_px = std::numeric_limits<double>::infinity();
  res.ok = true;
  for (int i = 0; i < p.azimuth_steps; ++i) {
    const double az = 2.0 * std::numbers::pi * i / p.azimuth_steps;
    // A person standing here is seen if some part of their upper body (one of the heights) is resolved by some
    // camera; a camera whose image of the part is too thin does not count.
    double best_area = 0.0, best_width = 0.0;
    Eigen::Vector3d best_c(0, 0, 0);
    for (int j = 0; j < p.height_steps; ++j) {
      const double z = p.height_steps == 1 ? p.z_min_m : p.z_min_m + (p.z_max_m - p.z_min_m) * j / (p.height_steps - 1);
      const Eigen::Vector3d c(p.monitored_radius_m * std::cos(az), p.monitored_radius_m * std::sin(az), z);
      if (j == 0) best_c = c;
      for (const auto& cam : rig.cameras) {
        SphereImage im;
        if (!sphere_image(cam, c, r, im)) continue;
        const double area = im.width_px >= p.min_width_px ? im.area_px : 0.0;
        if (area > best_area || (best_area == 0.0 && im.width_px > best_width)) {
          best_area = area;
          best_width = im.width_px;
          best_c = c;
        }
      }
    }
    if (best_area < res.worst_area_px) {
      res.worst_area_px = best_area;
      res.worst_width_px = best_width;
      res.worst_point = best_c;
    }
    if (best_area < static_cast<double>(p.min_blob_px)) res.ok = false;
  }
  return res;
}

}  // namespace safetyd::safety

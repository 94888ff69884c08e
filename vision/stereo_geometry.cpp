#include "vision/stereo_geometry.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace safetyd::vision {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kTinyAngle = 1e-9;

// The local angular frame of a pixel's ray: unit vectors along increasing incidence (radial in the image) and
// along the azimuth (tangential), in the robot frame, with the angle one pixel spans along each. For a KB4
// lens the radial step is 1 / (f d'(theta)) and the tangential one sin(theta) / (f d(theta)); using them as
// weights makes the refinement maximum-likelihood for isotropic pixel noise, which matters near the rim where
// the two differ.
struct AngularFrame {
  Eigen::Vector3d e_radial, e_tangential;
  double rad_per_px_radial = 0.0, rad_per_px_tangential = 0.0;
};

AngularFrame angular_frame(const CameraCalibration& cam, const Eigen::Vector3d& ray_cam) {
  const auto& p = cam.model.params();
  const double f = std::sqrt(p.fx * p.fy);
  const double rho = ray_cam.head<2>().norm();
  const double theta = std::atan2(rho, ray_cam.z());
  AngularFrame a;
  Eigen::Vector3d er, et;
  if (rho < 1e-12) {
    er = Eigen::Vector3d::UnitX();
    et = Eigen::Vector3d::UnitY();
    a.rad_per_px_radial = a.rad_per_px_tangential = 1.0 / f;
  } else {
    const double c = ray_cam.x() / rho;
    const double s = ray_cam.y() / rho;
    er = Eigen::Vector3d(std::cos(theta) * c, std::cos(theta) * s, -std::sin(theta));
    et = Eigen::Vector3d(-s, c, 0.0);
    a.rad_per_px_radial = 1.0 / (f * cam.model.distortion_derivative(theta));
    a.rad_per_px_tangential = std::sin(theta) / (f * cam.model.distort(theta));
  }
  a.e_radial = cam.T_robot_camera.linear() * er;
  a.e_tangential = cam.T_robot_camera.linear() * et;
  return a;
}

double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  // atan2 of cross and dot: accurate for small and for large angles alike.
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

}  // namespace

const char* to_string(TriangulationErrc e) {
  switch (e) {
    case TriangulationErrc::kInvalidPixel: return "pixel outside the field of view";
    case TriangulationErrc::kNearlyParallel: return "rays nearly parallel";
    case TriangulationErrc::kBehindCamera: return "rays meet behind a camera";
    case TriangulationErrc::kRaysDoNotMeet: return "rays do not meet within their error bounds";
    case TriangulationErrc::kTooClose: return "point too close to a camera";
  }
  return "triangulation error";
}

std::optional<Ray> pixel_ray(const CameraCalibration& camera, const Eigen::Vector2d& px) {
  const auto d = camera.model.unproject(px);
  if (!d) return std::nullopt;
  Ray r;
  r.origin = camera.T_robot_camera.translation();
  r.dir = (camera.T_robot_camera.linear() * *d).normalized();
  return r;
}

std::optional<double> pixel_angle_rad(const Kb4CameraD& model, const Eigen::Vector2d& px) {
  const auto d = model.unproject(px);
  if (!d) return std::nullopt;
  const double theta = std::atan2(d->head<2>().norm(), d->z());
  const double f = std::min(model.params().fx, model.params().fy);
  const double radial = 1.0 / (f * model.distortion_derivative(theta));
  // sin(theta) / d(theta) -> 1 on the axis.
  const double dist = model.distort(theta);
  const double tangential = theta > 1e-9 ? std::sin(theta) / (f * dist) : 1.0 / f;
  return std::max(radial, tangential);
}

std::optional<Eigen::Vector2d> intersect_bearings(const Eigen::Vector2d& o0, const Eigen::Vector2d& u0,
                                                  const Eigen::Vector2d& o1, const Eigen::Vector2d& u1,
                                                  double min_sin) {
  // Cramer's rule on [u0 -u1] (s t)^T = o1 - o0; the determinant is sin of the angle between the bearings.
  const double det = u1.x() * u0.y() - u0.x() * u1.y();
  if (!(std::abs(det) >= min_sin)) return std::nullopt;
  const Eigen::Vector2d r = o1 - o0;
  const double s = (u1.x() * r.y() - r.x() * u1.y()) / det;
  const double t = (u0.x() * r.y() - r.x() * u0.y()) / det;
  if (!(s > 0.0) || !(t > 0.0)) return std::nullopt;
  return Eigen::Vector2d(o0 + s * u0);
}

double point_to_segment(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double l2 = ab.squaredNorm();
  const double t = l2 > 0.0 ? std::clamp((p - a).dot(ab) / l2, 0.0, 1.0) : 0.0;
  return (p - (a + t * ab)).norm();
}

Expected<StereoPoint, TriangulationErrc> triangulate(const StereoRig& rig, const std::array<Eigen::Vector2d, 2>& px,
                                                     const std::array<PixelNoise, 2>& noise,
                                                     const TriangulationParams& params) {
  std::array<Ray, 2> ray;
  std::array<double, 2> delta{};  // angular error bound per camera (worst direction)
  std::array<AngularFrame, 2> frame;
  std::array<std::array<double, 2>, 2> sigma{};  // angular 1-sigma per camera, radial and tangential
  for (std::size_t i = 0; i < 2; ++i) {
    const CameraCalibration& cam = rig.cameras[i];
    const auto d = cam.model.unproject(px[i]);
    const auto a = pixel_angle_rad(cam.model, px[i]);
    if (!d || !a) return unexpected(TriangulationErrc::kInvalidPixel);
    ray[i].origin = cam.T_robot_camera.translation();
    ray[i].dir = (cam.T_robot_camera.linear() * *d).normalized();
    delta[i] = std::max(noise[i].bound_px, 0.0) * *a;
    frame[i] = angular_frame(cam, *d);
    const double s_px = std::max(noise[i].sigma_px, 1e-6);
    sigma[i] = {s_px * frame[i].rad_per_px_radial, s_px * frame[i].rad_per_px_tangential};
  }
  const Eigen::Vector3d& c0 = ray[0].origin;
  const Eigen::Vector3d& c1 = ray[1].origin;
  const Eigen::Vector3d& d0 = ray[0].dir;
  const Eigen::Vector3d& d1 = ray[1].dir;

  // Parallel and anti-parallel rays both leave depth undetermined.
  const double sin_parallax = d0.cross(d1).norm();
  if (sin_parallax < std::sin(params.min_parallax_rad)) return unexpected(TriangulationErrc::kNearlyParallel);

  // Closest points of the two lines c0 + s d0 and c1 + t d1.
  const Eigen::Vector3d w0 = c0 - c1;
  const double b = d0.dot(d1);
  const double d = d0.dot(w0);
  const double e = d1.dot(w0);
  const double denom = 1.0 - b * b;
  const double s = (b * e - d) / denom;
  const double t = (e - b * d) / denom;
  if (!(s > 0.0) || !(t > 0.0)) return unexpected(TriangulationErrc::kBehindCamera);
  Eigen::Vector3d X = 0.5 * ((c0 + s * d0) + (c1 + t * d1));

  // Gauss-Newton on the 2D angular residual of each ray, weighted by its angular sigma: the maximum-likelihood
  // point for isotropic pixel noise, which the midpoint is not when the cameras see it at different resolution.
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  const auto accumulate = [&](const Eigen::Vector3d& P, Eigen::Vector3d* g) {
    H.setZero();
    if (g) g->setZero();
    for (std::size_t i = 0; i < 2; ++i) {
      const Eigen::Vector3d v = P - ray[i].origin;
      const double rho = v.norm();
      const Eigen::Vector3d u = v / rho;
      const Eigen::Matrix3d P_perp = (Eigen::Matrix3d::Identity() - u * u.transpose()) / rho;
      Eigen::Matrix<double, 2, 3> J;
      J.row(0) = frame[i].e_radial.transpose() * P_perp / sigma[i][0];
      J.row(1) = frame[i].e_tangential.transpose() * P_perp / sigma[i][1];
      const Eigen::Vector2d r(frame[i].e_radial.dot(u) / sigma[i][0], frame[i].e_tangential.dot(u) / sigma[i][1]);
      H += J.transpose() * J;
      if (g) *g += J.transpose() * r;
    }
  };
  for (int it = 0; it < params.refine_iterations; ++it) {
    Eigen::Vector3d g;
    accumulate(X, &g);
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(H);
    if (ldlt.info() != Eigen::Success) break;
    const Eigen::Vector3d step = ldlt.solve(g);
    if (!step.allFinite()) break;
    const Eigen::Vector3d next = X - step;
    // A step that crosses behind a camera means the linearisation failed; keep the midpoint-side estimate.
    if ((next - c0).dot(d0) <= 0.0 || (next - c1).dot(d1) <= 0.0) break;
    X = next;
    if (step.norm() < 1e-9) break;
  }

  // If both pixel errors are within their bounds, the true point has residual <= delta_i in each ray, so the
  // weighted least-squares point has |r_i| <= delta_i * sqrt(k0^2 + k1^2), k_j being camera j's anisotropy
  // (largest over smallest angle per pixel). Beyond that the rays cannot belong to one point.
  double consistency_sq = 0.0;
  for (std::size_t i = 0; i < 2; ++i) {
    const double hi = std::max(frame[i].rad_per_px_radial, frame[i].rad_per_px_tangential);
    const double lo = std::min(frame[i].rad_per_px_radial, frame[i].rad_per_px_tangential);
    consistency_sq += (hi / lo) * (hi / lo);
  }
  const double consistency = std::sqrt(consistency_sq);

  StereoPoint out;
  out.point = X;
  accumulate(X, nullptr);
  const Eigen::Matrix3d cov = H.inverse();
  out.covariance = cov.allFinite() ? cov : Eigen::Matrix3d::Constant(std::numeric_limits<double>::infinity());
  for (std::size_t i = 0; i < 2; ++i) {
    const Eigen::Vector3d v = X - ray[i].origin;
    out.range_m[i] = v.norm();
    if (v.dot(ray[i].dir) <= 0.0) return unexpected(TriangulationErrc::kBehindCamera);
    if (out.range_m[i] < params.min_range_m) return unexpected(TriangulationErrc::kTooClose);
    out.residual_rad[i] = angle_between(v, ray[i].dir);
    if (out.residual_rad[i] > params.residual_gate * consistency * delta[i] + kTinyAngle)
      return unexpected(TriangulationErrc::kRaysDoNotMeet);
  }
  out.parallax_rad = angle_between(X - c0, X - c1);

  // The guaranteed region. In the plane through both centres and X, the true point's direction from camera i
  // lies within delta_i (error bound) + residual_i of the direction to X, so its in-plane angles are
  // alpha +- D0 at c0 and beta +- D1 at c1: the intersection of two wedges, a convex quadrilateral whose corners
  // follow from the triangle (law of sines). Out of the plane it is at most range * sin(D) away.
  const Eigen::Vector3d base = c1 - c0;
  const double B = base.norm();
  const Eigen::Vector3d u = base / B;
  Eigen::Vector3d w = (X - c0) - (X - c0).dot(u) * u;
  if (w.norm() < 1e-12) return unexpected(TriangulationErrc::kNearlyParallel);
  w.normalize();
  const double alpha = std::atan2((X - c0).dot(w), (X - c0).dot(u));
  const double beta = std::atan2((X - c1).dot(w), -(X - c1).dot(u));
  const double D0 = delta[0] + out.residual_rad[0];
  const double D1 = delta[1] + out.residual_rad[1];

  bool unbounded = false;
  double max_range0 = 0.0;
  double max_range1 = 0.0;
  // corner(sa, sb): in-plane angles alpha + sa*D0, beta + sb*D1. Angles are kept inside (0, pi): a wedge that
  // crosses the baseline reaches the baseline, and clamping there keeps the near end on the robot side.
  const auto corner = [&](double sa, double sb, Eigen::Vector3d& P) -> bool {
    const double a = std::clamp(alpha + sa * D0, kTinyAngle, kPi - kTinyAngle);
    const double bb = std::clamp(beta + sb * D1, kTinyAngle, kPi - kTinyAngle);
    const double sum = a + bb;
    if (sum >= kPi - kTinyAngle) return false;  // the boundary rays do not meet in front of the cameras
    const double r0 = B * std::sin(bb) / std::sin(sum);
    const double r1 = B * std::sin(a) / std::sin(sum);
    if (!(r0 < params.max_range_m) || !(r1 < params.max_range_m)) return false;
    P = c0 + r0 * (std::cos(a) * u + std::sin(a) * w);
    max_range0 = std::max(max_range0, r0);
    max_range1 = std::max(max_range1, r1);
    return true;
  };
  Eigen::Vector3d near, far, side_a, side_b;
  // Turning both rays toward the baseline (smaller alpha, beta) widens the parallax: the near corner. Turning
  // them away narrows it: the far corner, unbounded once D0 + D1 reaches the parallax.
  if (!corner(-1.0, -1.0, near)) return unexpected(TriangulationErrc::kBehindCamera);
  const bool far_ok = corner(+1.0, +1.0, far);
  const bool side_a_ok = corner(+1.0, -1.0, side_a);
  const bool side_b_ok = corner(-1.0, +1.0, side_b);
  PositionInterval& reg = out.region;
  reg.source = PositionSource::kStereo;
  reg.nominal = X;
  reg.near = near;
  double radius = 0.0;
  if (far_ok && side_a_ok && side_b_ok) {
    reg.far = far;
    radius = std::max(point_to_segment(side_a, near, far), point_to_segment(side_b, near, far));
  } else {
    // Depth is not bounded by the data within the workspace: run the region out to the workspace limit along
    // the estimate's direction and widen it by the angular spread there.
    unbounded = true;
    const Eigen::Vector3d mid = 0.5 * (c0 + c1);
    reg.far = mid + params.max_range_m * (X - mid).normalized();
    max_range0 = max_range1 = params.max_range_m + B;
    radius = params.max_range_m * std::sin(std::min(D0 + D1, kPi / 2.0));
    if (side_a_ok) radius = std::max(radius, point_to_segment(side_a, near, reg.far));
    if (side_b_ok) radius = std::max(radius, point_to_segment(side_b, near, reg.far));
  }
  radius = std::max(radius, point_to_segment(X, reg.near, reg.far));
  const double out_of_plane = std::min(max_range0 * std::sin(std::min(D0, kPi / 2.0)),
                                       max_range1 * std::sin(std::min(D1, kPi / 2.0)));
  reg.radius = radius + out_of_plane;
  reg.far_clamped = unbounded;

  // A tighter cover: the cone of the camera k with the smaller angular bound, cut to the ranges from c_k the
  // region can have. One capsule of the largest radius (above) is as wide at the near end as at the far end; at
  // long range, where D0 + D1 approaches the parallax, that radius (max_range * sin(D0 + D1)) reaches a metre and
  // puts the near end of a person 4 m away next to the robot. The frustum is exact for the cone: a point within
  // D_k of the direction to X, at range rho in [rho_min, rho_max] from c_k, lies at axial position
  // rho cos(phi) in [rho_min cos(D_k), rho_max] within axial * tan(D_k) of the axis.
  // Ranges: the point's projection onto the plane (c0, c1, X) keeps in-plane angles within the wedges (an in-plane
  // angle deviation never exceeds the 3-D one), i.e. in the box a in [alpha -+ D0], b in [beta -+ D1]; in the plane
  // rho0 = B sin(b) / sin(a + b) (law of sines) grows with b and is smallest where sin(a + b) is largest (rho1 the
  // same with a and b swapped); out of the plane the range grows by at most 1 / cos(D_k).
  const double a_lo = alpha - D0, a_hi = alpha + D0, b_lo = beta - D1, b_hi = beta + D1;
  const std::size_t k = D0 <= D1 ? 0 : 1;
  const double Dk = k == 0 ? D0 : D1;
  constexpr double kMaxConeAngle = 0.5;  // beyond this the frustum is no tighter than the capsule
  if (a_lo > kTinyAngle && b_lo > kTinyAngle && a_lo + b_lo < kPi - kTinyAngle && Dk < kMaxConeAngle) {
    // In-plane range from c_k as a function of (own angle, other angle): B sin(other) / sin(own + other).
    const double own_lo = k == 0 ? a_lo : b_lo, own_hi = k == 0 ? a_hi : b_hi;
    const double oth_lo = k == 0 ? b_lo : a_lo, oth_hi = k == 0 ? b_hi : a_hi;
    const auto max_sin = [](double lo, double hi) {
      hi = std::min(hi, kPi);
      if (lo <= kPi / 2.0 && hi >= kPi / 2.0) return 1.0;
      return std::max(std::sin(lo), std::sin(hi));
    };
    const double rho_min = B * std::sin(oth_lo) / max_sin(own_lo + oth_lo, own_hi + oth_lo);
    const double limit = params.max_range_m + B;
    double rho_max = limit;
    bool clamp = true;
    if (own_hi + oth_hi < kPi - kTinyAngle && oth_hi < kPi) {
      const double min_sin = std::min(std::sin(own_lo + oth_hi), std::sin(own_hi + oth_hi));
      if (min_sin > 0.0) {
        const double r = B * std::sin(oth_hi) / min_sin / std::cos(Dk);
        if (r < limit) {
          rho_max = r;
          clamp = false;
        }
      }
    }
    const Eigen::Vector3d ck = k == 0 ? c0 : c1;
    const Eigen::Vector3d uk = (X - ck).normalized();
    const double a1 = rho_min * std::cos(Dk);
    if (std::isfinite(rho_min) && a1 > 0.0 && rho_max > a1) {
      const double tan_k = std::tan(Dk);
      reg.near = ck + a1 * uk;
      reg.far = ck + rho_max * uk;
      reg.near_radius = a1 * tan_k;
      reg.radius = rho_max * tan_k;
      reg.far_clamped = clamp;
    }
  }
  return out;
}

double radius_at(const PositionInterval& r, double s) {
  if (!(r.near_radius >= 0.0)) return r.radius;
  return r.near_radius + std::clamp(s, 0.0, 1.0) * (r.radius - r.near_radius);
}

bool clip_to_heights(PositionInterval& r, double z_min_m, double z_max_m) {
  // Points of the region at s lie within radius_at(s) of the axis point: heights z(s) -+ radius_at(s), both
  // linear in s. Keep the s where that band meets [z_min, z_max].
  const double rn = radius_at(r, 0.0), rf = radius_at(r, 1.0);
  const double zn = r.near.z(), zf = r.far.z();
  double lo = 0.0, hi = 1.0;
  const auto keep_where_le = [&](double c0, double c1, double bound) {  // c0 + c1 s <= bound
    if (std::abs(c1) < 1e-15) {
      if (c0 > bound) hi = -1.0;
      return;
    }
    const double s = (bound - c0) / c1;
    if (c1 > 0.0) hi = std::min(hi, s);
    else lo = std::max(lo, s);
  };
  keep_where_le(zn - rn, (zf - zn) - (rf - rn), z_max_m);     // lowest point of the band at or below z_max
  keep_where_le(-(zn + rn), -((zf - zn) + (rf - rn)), -z_min_m);  // highest point at or above z_min
  if (!(hi >= lo) || (lo <= 0.0 && hi >= 1.0)) return false;
  const Eigen::Vector3d d = r.far - r.near;
  const Eigen::Vector3d near = r.near + lo * d, far = r.near + hi * d;
  const double r_lo = radius_at(r, lo), r_hi = radius_at(r, hi);
  r.near = near;
  r.far = far;
  if (r.near_radius >= 0.0) r.near_radius = r_lo;
  r.radius = std::max(r_lo, r_hi);
  if (hi < 1.0) r.far_clamped = false;  // the far end is now bounded by the heights, not by the range limit
  return true;
}

Expected<PositionInterval, SingleCameraErrc> single_camera_interval(const CameraCalibration& camera,
                                                                    int camera_index, const Eigen::Vector2d& px,
                                                                    const PixelNoise& noise,
                                                                    const WorkspaceLimits& limits) {
  const auto ray = pixel_ray(camera, px);
  const auto ang = pixel_angle_rad(camera.model, px);
  if (!ray || !ang) return unexpected(SingleCameraErrc::kInvalidPixel);
  const Eigen::Vector3d& c = ray->origin;
  const Eigen::Vector3d& d = ray->dir;
  double t_lo = 0.0;
  double t_hi = std::numeric_limits<double>::infinity();
  // Heights of a person.
  if (std::abs(d.z()) < 1e-12) {
    if (c.z() < limits.z_min_m || c.z() > limits.z_max_m) return unexpected(SingleCameraErrc::kOutsideWorkspace);
  } else {
    double ta = (limits.z_min_m - c.z()) / d.z();
    double tb = (limits.z_max_m - c.z()) / d.z();
    if (ta > tb) std::swap(ta, tb);
    t_lo = std::max(t_lo, ta);
    t_hi = std::min(t_hi, tb);
  }
  // Inside the monitored radius: |c_xy + t d_xy| <= R.
  const double A = d.head<2>().squaredNorm();
  const double Bq = c.head<2>().dot(d.head<2>());
  const double C = c.head<2>().squaredNorm() - limits.max_range_m * limits.max_range_m;
  if (A < 1e-18) {
    if (C > 0.0) return unexpected(SingleCameraErrc::kOutsideWorkspace);
  } else {
    const double disc = Bq * Bq - A * C;
    if (disc < 0.0) return unexpected(SingleCameraErrc::kOutsideWorkspace);
    const double sq = std::sqrt(disc);
    t_lo = std::max(t_lo, (-Bq - sq) / A);
    t_hi = std::min(t_hi, (-Bq + sq) / A);
  }
  if (!(t_hi >= t_lo) || !std::isfinite(t_hi)) return unexpected(SingleCameraErrc::kOutsideWorkspace);
  const double delta = std::max(noise.bound_px, 0.0) * *ang;
  PositionInterval r;
  r.source = PositionSource::kSingleCamera;
  r.camera = static_cast<std::int8_t>(camera_index);
  r.near = c + t_lo * d;
  r.far = c + t_hi * d;
  r.nominal = r.near;
  r.radius = t_hi * std::sin(std::min(delta, kPi / 2.0));
  r.far_clamped = false;
  return r;
}

std::optional<PositionInterval> narrow_by_prior(const PositionInterval& ray_region, const PositionInterval& prior,
                                                double growth_m) {
  const Eigen::Vector3d a = ray_region.near;
  const Eigen::Vector3d ab = ray_region.far - ray_region.near;
  const double reach = prior.radius + std::max(growth_m, 0.0) + ray_region.radius;
  // Distance from the ray's axis to the prior's segment is convex along the axis: find its minimum, then the
  // two ends of the sub-stretch within reach by bisection.
  const auto f = [&](double t) { return point_to_segment(a + t * ab, prior.near, prior.far); };
  constexpr double kInvPhi = 0.6180339887498949;
  double lo = 0.0, hi = 1.0;
  double x1 = hi - kInvPhi * (hi - lo), x2 = lo + kInvPhi * (hi - lo);
  double f1 = f(x1), f2 = f(x2);
  for (int i = 0; i < 80; ++i) {
    if (f1 <= f2) {
      hi = x2; x2 = x1; f2 = f1; x1 = hi - kInvPhi * (hi - lo); f1 = f(x1);
    } else {
      lo = x1; x1 = x2; f1 = f2; x2 = lo + kInvPhi * (hi - lo); f2 = f(x2);
    }
  }
  double t_min = 0.5 * (lo + hi);
  for (double t : {0.0, 1.0})
    if (f(t) < f(t_min)) t_min = t;
  if (f(t_min) > reach) return std::nullopt;
  const auto boundary = [&](double inside, double outside) {
    if (f(outside) <= reach) return outside;
    for (int i = 0; i < 60; ++i) {
      const double m = 0.5 * (inside + outside);
      (f(m) <= reach ? inside : outside) = m;
    }
    return outside;  // the outer bracket end: never narrower than the true stretch
  };
  const double t_lo = boundary(t_min, 0.0);
  const double t_hi = boundary(t_min, 1.0);
  PositionInterval r = ray_region;
  r.near = a + t_lo * ab;
  r.far = a + t_hi * ab;
  r.nominal = r.near;
  r.far_clamped = false;
  return r;
}

namespace {

// True when camera `other` could have missed a body point at X: its image disc touches a 1 of the mask, leaves the
// image or the field of view.
bool could_hide(const Eigen::Vector3d& X, double extra_radius_m, const CameraCalibration& other,
                const cv::Mat1i& integral, const CarveParams& p) {
  const Eigen::Vector3d x_cam = other.T_robot_camera.inverse() * X;
  const double range = x_cam.norm();
  if (!(range > 1e-6)) return true;
  const auto q = other.model.project(x_cam);
  if (!q) return true;
  // Smallest angle per pixel at q (the larger pixel count: a wider disc keeps more).
  const auto& kp = other.model.params();
  const double f = std::max(kp.fx, kp.fy);
  const double theta = std::atan2(x_cam.head<2>().norm(), x_cam.z());
  const double radial = 1.0 / (f * other.model.distortion_derivative(theta));
  const double dist = other.model.distort(theta);
  const double tangential = theta > 1e-9 ? std::sin(theta) / (f * dist) : 1.0 / f;
  const double rad_per_px = std::min(radial, tangential);
  const double ang = std::atan2(p.body_radius_m + extra_radius_m, range);
  const double r_px = ang / rad_per_px + p.bound_px;
  const int rows = integral.rows - 1, cols = integral.cols - 1;
  const int x0 = static_cast<int>(std::floor(q->x() - r_px)), x1 = static_cast<int>(std::ceil(q->x() + r_px));
  const int y0 = static_cast<int>(std::floor(q->y() - r_px)), y1 = static_cast<int>(std::ceil(q->y() + r_px));
  if (x0 < 0 || y0 < 0 || x1 >= cols || y1 >= rows) return true;
  // The square around the disc: a superset, so more is kept.
  const int sum = integral(y1 + 1, x1 + 1) - integral(y0, x1 + 1) - integral(y1 + 1, x0) + integral(y0, x0);
  return sum > 0;
}

}  // namespace

void build_view_evidence(const cv::Mat1b& foreground, const cv::Mat1b& robot, const cv::Mat1b& invalid,
                         std::span<const cv::Rect> boxes, cv::Mat1b& scratch, cv::Mat1i& explained_integral) {
  // Plain loops instead of cv::compare / cv::integral: those may allocate scratch buffers internally, and this
  // runs in the frame path.
  const int rows = foreground.rows, cols = foreground.cols;
  const bool has_robot = !robot.empty();
  for (int y = 0; y < rows; ++y) {
    const std::uint8_t* f = foreground.ptr<std::uint8_t>(y);
    const std::uint8_t* v = invalid.ptr<std::uint8_t>(y);
    const std::uint8_t* r = has_robot ? robot.ptr<std::uint8_t>(y) : nullptr;
    std::uint8_t* o = scratch.ptr<std::uint8_t>(y);
    for (int x = 0; x < cols; ++x) o[x] = (f[x] != 0 || v[x] != 0 || (r != nullptr && r[x] != 0)) ? 1 : 0;
  }
  for (const cv::Rect& b : boxes) {
    const cv::Rect r = b & cv::Rect(0, 0, cols, rows);
    if (!r.empty()) scratch(r).setTo(1);
  }
  // Outside the image circle the camera sees nothing: anything could be there (hence `invalid` above).
  for (int x = 0; x <= cols; ++x) explained_integral(0, x) = 0;
  for (int y = 0; y < rows; ++y) {
    const std::uint8_t* o = scratch.ptr<std::uint8_t>(y);
    const int* above = explained_integral.ptr<int>(y);
    int* cur = explained_integral.ptr<int>(y + 1);
    cur[0] = 0;
    int row_sum = 0;
    for (int x = 0; x < cols; ++x) {
      row_sum += o[x];
      cur[x + 1] = above[x + 1] + row_sum;
    }
  }
}

std::size_t carve_by_other_view(const PositionInterval& region, const CameraCalibration& other,
                                const cv::Mat1i& explained_integral, const CarveParams& params,
                                std::span<PositionInterval> out) {
  if (out.empty() || explained_integral.rows < 2 || explained_integral.cols < 2 || !(params.step_m > 0.0))
    return 0;
  const Eigen::Vector3d d = region.far - region.near;
  const double len = d.norm();
  constexpr int kMaxSamples = 256;
  const int n = std::clamp(static_cast<int>(std::ceil(len / params.step_m)), 1, kMaxSamples);
  const double step = len / static_cast<double>(n);
  std::size_t pieces = 0;
  int open = -1;  // first kept sample of the current piece
  const auto close = [&](int first, int last) {
    // Padded by one step on each side: the stretch between a kept and an excluded sample is not tested.
    const double s0 = std::max(0.0, static_cast<double>(first - 1) * step) / std::max(len, 1e-12);
    const double s1 = std::min(len, static_cast<double>(last + 1) * step) / std::max(len, 1e-12);
    PositionInterval r = region;
    r.near = region.near + std::clamp(s0, 0.0, 1.0) * d;
    r.far = region.near + std::clamp(s1, 0.0, 1.0) * d;
    r.nominal = r.near;
    r.far_clamped = region.far_clamped && s1 >= 1.0;
    if (pieces < out.size()) {
      out[pieces++] = r;
    } else {
      out[out.size() - 1].far = r.far;  // merge: the last piece runs on to this one's far end
      out[out.size() - 1].far_clamped = r.far_clamped;
    }
  };
  for (int i = 0; i <= n; ++i) {
    const Eigen::Vector3d X = region.near + (len > 0.0 ? (static_cast<double>(i) * step / len) : 0.0) * d;
    // The region's own radius grows along the ray: use the largest (conservative).
    const bool keep = could_hide(X, region.radius + step, other, explained_integral, params);
    if (keep && open < 0) open = i;
    if (!keep && open >= 0) {
      close(open, i - 1);
      open = -1;
    }
  }
  if (open >= 0) close(open, n);
  return pieces;
}

}  // namespace safetyd::vision

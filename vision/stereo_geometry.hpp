// Stereo geometry of the two upward fisheye cameras, in the robot frame: rays from pixels, triangulation with a
// guaranteed position region for a bounded pixel error, and the one-camera bound along a single ray.
//
// The result for a body point is a PositionInterval: a capsule (segment near–far plus radius) that contains
// every position consistent with the measured pixels when their error stays within the stated bound. The
// distance to the robot is then measured capsule to capsule (safety/distance.hpp), which makes the lower end of
// the distance interval conservative by construction, also where the depth error is strongly asymmetric
// (long range, rays near the baseline direction) and for incidence angles past 90 degrees.
//
// Pure computation; nothing here allocates.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>

#include <opencv2/core.hpp>

#include "core/expected.hpp"
#include "vision/camera_rig.hpp"

namespace safetyd::vision {

struct Ray {
  Eigen::Vector3d origin{0, 0, 0};  // camera centre, robot frame
  Eigen::Vector3d dir{0, 0, 1};     // unit direction, robot frame
};

// The ray of pixel px (OpenCV convention: pixel centres at integer coordinates) in the robot frame. No value
// outside the camera's valid field of view.
[[nodiscard]] std::optional<Ray> pixel_ray(const CameraCalibration& camera, const Eigen::Vector2d& px);

// The largest angle (radians) that a one-pixel step in any direction can span at pixel px: radially it is
// 1 / (f d'(theta)), tangentially sin(theta) / (f d(theta)). No value outside the field of view.
[[nodiscard]] std::optional<double> pixel_angle_rad(const Kb4CameraD& model, const Eigen::Vector2d& px);

enum class PositionSource : std::uint8_t {
  kStereo,        // triangulated from both cameras
  kSingleCamera,  // one ray only: the region is the ray's whole stretch inside the workspace
};

// A region that contains the body point: all points within `radius` of the segment near–far.
struct PositionInterval {
  Eigen::Vector3d near{0, 0, 0};     // end nearest to the observing camera(s)
  Eigen::Vector3d far{0, 0, 0};      // end farthest away
  double radius = 0.0;               // metres
  Eigen::Vector3d nominal{0, 0, 0};  // best single estimate (for single-camera regions: the near end)
  PositionSource source = PositionSource::kStereo;
  std::int8_t camera = -1;           // kSingleCamera: which camera's ray (0 or 1)
  bool far_clamped = false;          // the far end was cut at the workspace limit (depth not bounded by the data)
  // A cone's frustum (triangulate()): the radius grows linearly from near_radius at `near` to `radius` at `far`.
  // Negative: `radius` everywhere. `radius` is the largest, so a consumer that ignores the taper stays
  // conservative; one that splits the stretch (the chain's columns) uses radius_at().
  double near_radius = -1.0;
};

// Radius of region r at s in [0, 1] along near-far (the taper, or the uniform radius).
[[nodiscard]] double radius_at(const PositionInterval& r, double s);

// Cuts region r to the stretch whose points can lie at a person's heights [z_min, z_max] (WorkspaceLimits: the
// located point is a body point, so it is never above z_max). Keeps r unchanged when no stretch fits (an estimate
// outside the workspace is evidence of a wrong match, never a reason to drop the person). Returns whether it cut.
bool clip_to_heights(PositionInterval& r, double z_min_m, double z_max_m);

// Pixel error bound of a measured point: detection error plus calibration error, per camera.
struct PixelNoise {
  double sigma_px = 0.5;  // 1-sigma, used for the covariance
  double bound_px = 2.0;  // the region contains the truth while the error stays within this (|error| <= bound)
};

struct TriangulationParams {
  double min_parallax_rad = 0.01745;  // 1 degree: below this the rays are treated as parallel
  double min_range_m = 0.02;          // a point closer than this to a camera centre is not a valid point
  double max_range_m = 15.0;          // workspace limit; far ends beyond it are clamped and flagged
  // Rays of one point meet within their error cones; a larger residual means a wrong match. 1 is the exact
  // limit for errors within bound_px (see triangulate()); more tolerates errors beyond the bound.
  double residual_gate = 1.0;
  int refine_iterations = 12;  // at most this many Gauss-Newton steps after the midpoint (stops on convergence)
};

enum class TriangulationErrc : std::uint8_t {
  kInvalidPixel,    // a pixel lies outside its camera's field of view
  kNearlyParallel,  // parallax below min_parallax_rad (includes points near the baseline direction)
  kBehindCamera,    // the rays meet behind a camera (or diverge)
  kRaysDoNotMeet,   // the closest approach is far outside the error bounds: not one point
  kTooClose,        // the point would lie within min_range_m of a camera centre
};

[[nodiscard]] const char* to_string(TriangulationErrc e);

struct StereoPoint {
  Eigen::Vector3d point{0, 0, 0};                              // refined estimate (robot frame)
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();        // 1-sigma covariance from sigma_px
  PositionInterval region;                                     // contains the truth for errors <= bound_px
  double parallax_rad = 0.0;                                   // angle between the two rays at the point
  std::array<double, 2> range_m{0.0, 0.0};                     // distance from each camera centre
  std::array<double, 2> residual_rad{0.0, 0.0};                // angular residual of each ray at `point`
};

// Triangulates the body point seen at px[0] in camera 0 and px[1] in camera 1: midpoint of the closest points,
// refined by Gauss-Newton on the angular residuals weighted by each camera's angular resolution. Rejects
// nearly parallel rays, rays meeting behind a camera and rays that do not meet within their bounds.
[[nodiscard]] Expected<StereoPoint, TriangulationErrc> triangulate(const StereoRig& rig,
                                                                    const std::array<Eigen::Vector2d, 2>& px,
                                                                    const std::array<PixelNoise, 2>& noise,
                                                                    const TriangulationParams& params);

// Where a person's body points can be, for the one-camera bound.
struct WorkspaceLimits {
  double z_min_m = 0.0;       // floor
  double z_max_m = 2.3;       // highest body point of a person (raised hands included)
  double max_range_m = 10.0;  // horizontal distance from the robot origin beyond which nothing is monitored
};

enum class SingleCameraErrc : std::uint8_t {
  kInvalidPixel,       // outside the field of view
  kOutsideWorkspace,   // the ray never passes through the workspace (e.g. it hits the ceiling first)
};

// The one-camera bound: the stretch of the ray that lies inside the workspace (heights of a person, within the
// monitored radius), widened by the pixel bound. nominal = near end: without a second view the depth is
// unknown, so the estimate never guesses far.
[[nodiscard]] Expected<PositionInterval, SingleCameraErrc> single_camera_interval(const CameraCalibration& camera,
                                                                                  int camera_index,
                                                                                  const Eigen::Vector2d& px,
                                                                                  const PixelNoise& noise,
                                                                                  const WorkspaceLimits& limits);

// Narrows a single-camera region by where the person can be now: a prior region (e.g. the last stereo
// estimate of the same track) grown by `growth_m` (maximum speed times elapsed time). Returns the stretch of
// the ray inside the grown prior, or no value when they do not intersect (then the caller keeps the unnarrowed
// region: a prior that contradicts the ray is evidence of a wrong association, never a reason to guess far).
[[nodiscard]] std::optional<PositionInterval> narrow_by_prior(const PositionInterval& ray_region,
                                                              const PositionInterval& prior, double growth_m);

// Negative evidence from the other camera for a one-camera region. `explained_integral` is the integral image
// (cv::integral, CV_32S, (rows+1) x (cols+1)) of a 0/1 mask of camera `other`: 1 where a person could be there
// without that camera reporting nobody: foreground, a track's box, the robot (it hides what is behind it) and
// pixels outside the valid image circle. A body point at X is excluded only when the whole disc around X's image
// that a body of `body_radius_m` (plus the region's radius and the pixel bound) covers lies in the valid image
// and is 0 in the mask: the other camera then sees that place, unobstructed, and saw nobody. Everything else is
// kept, so the result contains every position the ray region contains and the other view cannot rule out.
struct CarveParams {
  double step_m = 0.05;          // sampling step along the region's axis; kept pieces are padded by one step
  double body_radius_m = 0.22;   // the body around the located point the other camera would have to see
  double bound_px = 2.0;         // pixel error bound of the other camera
};

// Builds `explained_integral` for carve_by_other_view from one camera's masks (CV_8UC1, same size; non-zero
// counts: foreground, the robot's mask, `invalid` = outside the image circle) and its track boxes, using
// `scratch` (same size) for the mask. robot may be empty. Both outputs must be preallocated: scratch of the
// masks' size, explained_integral (rows+1) x (cols+1); nothing is allocated.
void build_view_evidence(const cv::Mat1b& foreground, const cv::Mat1b& robot, const cv::Mat1b& invalid,
                         std::span<const cv::Rect> boxes, cv::Mat1b& scratch, cv::Mat1i& explained_integral);

// Writes the kept sub-stretches of `region` (same radius and flags, nominal = near end) to `out` in order from
// near to far and returns how many; more pieces than out.size() are merged into the last one. Returns 0 when
// nothing is kept (the other view rules the whole stretch out: the caller must treat that as a contradiction,
// not as an absent person, and keep the uncarved region).
[[nodiscard]] std::size_t carve_by_other_view(const PositionInterval& region, const CameraCalibration& other,
                                              const cv::Mat1i& explained_integral, const CarveParams& params,
                                              std::span<PositionInterval> out);

// Where two horizontal bearing lines meet: o0 + s u0 = o1 + t u1 in the floor plane (u0, u1 unit). With upward
// cameras every point of a vertical line has the same bearing from a camera, so the bearings of a body's axis from
// the two cameras meet at the axis, whatever height each camera's pixels lie at. No value when the bearings are
// within asin(min_sin) of parallel, or meet behind either camera (s or t not positive).
[[nodiscard]] std::optional<Eigen::Vector2d> intersect_bearings(const Eigen::Vector2d& o0, const Eigen::Vector2d& u0,
                                                                const Eigen::Vector2d& o1, const Eigen::Vector2d& u1,
                                                                double min_sin);

// Distance from a point to the segment a–b (shared helper for capsule geometry in vision/).
[[nodiscard]] double point_to_segment(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b);

}  // namespace safetyd::vision

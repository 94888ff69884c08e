// Installation check: does the camera rig resolve the smallest object that the separation distance assumes it
// detects, everywhere a person has to be detected?
//
// ISO 13855 sizes the protective field with the intrusion distance C of the sensor's detection capability d
// (safety/separation.hpp: d = 200 mm, C = 850 mm). For a camera that claim depends on the optics and on the
// perception's size limits: a fisheye's pixels span ever larger angles toward its rim, a 4:3 sensor crops the
// 185-degree circle, and perception drops blobs below min_blob_px and erases anything thinner than its 3x3 opening.
// This checks, at configuration time, that a person standing anywhere on the outer edge of the monitored area
// shows at least one part of size d (a sphere of diameter d at one of the heights of a standing person's upper body)
// that covers at least min_blob_px pixels and is at least 3 px across in at least one camera.
//
// What it does not check: occlusion (by the arm, the base, other people), contrast, a person crouching below the
// resolved heights; those are the perception's and the monitor's business at run time. Pure computation, no
// allocation.
#pragma once

#include <Eigen/Core>
#include <cstdint>

#include "core/expected.hpp"
#include "safety/robot_model.hpp"
#include "vision/camera_rig.hpp"

namespace safetyd::safety {

struct DetectabilityParams {
  double detection_capability_m = 0.200;  // d: the test sphere's diameter
  double monitored_radius_m = 0.0;        // horizontal distance from the robot origin out to which d must be seen
  // Heights of the sphere's centre: a standing person's upper body, which the cameras (0.5 m up, looking up) see;
  // a foot near the floor is below their horizon at any range (docs/performance.md, session 14).
  double z_min_m = 0.8;
  double z_max_m = 1.8;
  int min_blob_px = 40;       // perception drops smaller blobs (vision::BlobParams::min_area_px)
  double min_width_px = 3.0;  // the 3x3 opening erases thinner objects (vision/morphology.hpp)
  int azimuth_steps = 72;     // samples around the circle (5 degrees)
  int height_steps = 6;       // samples from z_min_m to z_max_m
};

struct DetectabilityResult {
  // Over the azimuths, the smallest of "the best image over the heights and cameras" (pixel area; 0 where none is
  // in view or wide enough): where a person standing on the circle is least well seen.
  double worst_area_px = 0.0;
  double worst_width_px = 0.0;           // that image's smallest width
  Eigen::Vector3d worst_point{0, 0, 0};  // the sphere's centre of that image, robot frame
  bool ok = false;
};

enum class DetectabilityErrc : std::uint8_t { kBadParams };

// Image of a sphere (centre c, robot frame, radius r) in camera `cam`: area (px^2) and smallest width (px) of the
// polygon through 32 points of its outline, the points past the field of view moved onto its rim (the visible
// part). False when no outline point is in view, or the camera is inside the sphere.
struct SphereImage {
  double area_px = 0.0;
  double width_px = 0.0;
};
[[nodiscard]] bool sphere_image(const vision::CameraCalibration& cam, const Eigen::Vector3d& c, double r,
                                SphereImage& out) noexcept;

// Farthest a point at distance field_m from the robot can be from the robot origin, horizontally, in any pose: the
// field plus the larger of the base's half diagonal and the arm's reach (mount offset plus every DH length, the
// tool, the thickest capsule and the margin). An upper bound, so the check covers the whole field.
[[nodiscard]] double monitored_radius_m(const RobotGeometry& robot, double field_m) noexcept;

[[nodiscard]] Expected<DetectabilityResult, DetectabilityErrc> check_detectability(const vision::StereoRig& rig,
                                                                                   const DetectabilityParams& p);

}  // namespace safetyd::safety

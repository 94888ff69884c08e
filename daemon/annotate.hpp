// Drawing shared by the demo recorder and the incident clips: state colours and the field sizes as iso-distance
// contours projected into each camera. Writer-thread code (allocates, draws); never on the frame path.
#pragma once

#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "safety/decision.hpp"
#include "safety/robot_model.hpp"
#include "vision/camera_rig.hpp"

namespace safetyd::daemon {

// One field set's sizes, for drawing.
struct DemoZones {
  double protective_m = 0.0;
  double warning_m = 0.0;
};

[[nodiscard]] cv::Scalar state_colour(safety::SafetyState s);

// Points at horizontal distance d from the base solid, at the base's top height.
[[nodiscard]] std::vector<Eigen::Vector3d> iso_distance_contour(const safety::BaseFootprint& base, double d);

// The contour through camera `cam`'s model, as a polyline (points outside the image circle break it).
void draw_contour(cv::Mat3b& img, const vision::CameraCalibration& cam, const std::vector<Eigen::Vector3d>& pts,
                  const cv::Scalar& colour);

// The active field set's warning (amber) and protective (red) contours in one camera's view.
void draw_zones(cv::Mat3b& view, const vision::CameraCalibration& cam, const safety::BaseFootprint& base,
                const DemoZones& zones);

}  // namespace safetyd::daemon

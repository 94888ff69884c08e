// The valid-pixel mask of a fisheye camera: pixels whose ray lies within the model's field of view.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "vision/kb4_camera.hpp"

namespace safetyd::vision {

// 255 where unproject() succeeds at the pixel centre, 0 elsewhere. Computed once at start-up.
[[nodiscard]] cv::Mat1b valid_pixel_mask(const Kb4CameraD& camera);

// Moves a (sub-pixel) image point along the line to the principal point to the outermost point of that line that
// lies inside the image and that the model can unproject (unchanged if it already does). Returns false only when
// even the principal point has no ray. Used for pixels carried from earlier frames: a coasting track follows its
// prediction and can run far past the rim when the person left the view there. Toward the centre is the lower
// incidence, the robot's side. The test is the point itself, not its rounded pixel: the rim cuts through
// pixels, and a point whose pixel centre is valid can still be outside (it then has no ray at all).
[[nodiscard]] bool pull_into_image_circle(const Kb4CameraD& camera, Eigen::Vector2d& px);

}  // namespace safetyd::vision

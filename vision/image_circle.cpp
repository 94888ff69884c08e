#include "vision/image_circle.hpp"

namespace safetyd::vision {

cv::Mat1b valid_pixel_mask(const Kb4CameraD& camera) {
  cv::Mat1b mask(camera.height(), camera.width(), static_cast<unsigned char>(0));
  for (int v = 0; v < camera.height(); ++v) {
    auto* row = mask.ptr<unsigned char>(v);
    for (int u = 0; u < camera.width(); ++u) {
      if (camera.unproject(Eigen::Vector2d(u, v)).has_value()) row[u] = 255;
    }
  }
  return mask;
}

bool pull_into_image_circle(const Kb4CameraD& camera, Eigen::Vector2d& px) {
  const auto inside = [&](const Eigen::Vector2d& q) {
    return q.x() >= 0.0 && q.y() >= 0.0 && q.x() <= static_cast<double>(camera.width() - 1) &&
           q.y() <= static_cast<double>(camera.height() - 1) && camera.unproject(q).has_value();
  };
  if (inside(px)) return true;
  const Eigen::Vector2d centre(camera.params().cx, camera.params().cy);
  if (!inside(centre)) return false;
  // Bisection on the segment centre -> px for the outermost point with a ray (the image circle is star-shaped
  // around the principal point: the distortion is radially monotonic). Any distance, fixed cost.
  double lo = 0.0, hi = 1.0;  // lo inside, hi outside
  for (int i = 0; i < 40; ++i) {
    const double mid = 0.5 * (lo + hi);
    (inside(centre + mid * (px - centre)) ? lo : hi) = mid;
  }
  px = centre + lo * (px - centre);
  return true;
}

}  // namespace safetyd::vision

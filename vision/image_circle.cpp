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

bool pull_into_image_circle(const Kb4CameraD& camera, Eigen::Vector2d& px, int max_steps) {
  const auto& kp = camera.params();
  const Eigen::Vector2d centre(kp.cx, kp.cy);
  for (int step = 0;; ++step) {
    const bool in_image = px.x() >= 0.0 && px.y() >= 0.0 && px.x() <= static_cast<double>(camera.width() - 1) &&
                          px.y() <= static_cast<double>(camera.height() - 1);
    if (in_image && camera.unproject(px).has_value()) return true;
    if (step >= max_steps) break;
    const Eigen::Vector2d to_c = centre - px;
    const double len = to_c.norm();
    if (len < 1.0) {
      px = centre;  // the last partial step
      continue;
    }
    px += to_c / len;
  }
  return false;
}

}  // namespace safetyd::vision

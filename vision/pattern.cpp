#include "vision/pattern.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

namespace safetyd::vision {

const char* to_string(PatternError e) noexcept {
  switch (e) {
    case PatternError::kBadCamera:
      return "pattern: invalid camera model";
    case PatternError::kBadInput:
      return "pattern: bad input";
    case PatternError::kOutsideImageCircle:
      return "pattern: region outside the image circle";
    case PatternError::kDegenerate:
      return "pattern: region has no angular extent";
  }
  return "pattern: unknown error";
}

bool PatternParams::valid() const noexcept { return up_in_camera.allFinite() && up_in_camera.norm() > 1e-6; }

Expected<PatternExtractor, PatternError> PatternExtractor::create(const Kb4CameraD& camera,
                                                                  const PatternParams& params) {
  if (camera.validate().has_value()) return unexpected(PatternError::kBadCamera);
  if (!params.valid()) return unexpected(PatternError::kBadInput);
  PatternExtractor e;
  e.cam_ = camera;
  e.camf_ = camera.cast<float>();
  e.up_ = params.up_in_camera.normalized().cast<float>();
  return e;
}

Expected<PatternView, PatternError> PatternExtractor::view_for(const cv::Rect& box) const {
  if (box.width <= 0 || box.height <= 0) return unexpected(PatternError::kBadInput);
  const int x1 = box.x + box.width - 1, y1 = box.y + box.height - 1;
  const int xm = box.x + box.width / 2, ym = box.y + box.height / 2;
  const cv::Point pts[8] = {{box.x, box.y}, {xm, box.y}, {x1, box.y}, {box.x, ym},
                            {x1, ym},       {box.x, y1}, {xm, y1},    {x1, y1}};
  const cv::Point2f centre(static_cast<float>(box.x) + 0.5f * static_cast<float>(box.width - 1),
                           static_cast<float>(box.y) + 0.5f * static_cast<float>(box.height - 1));
  return view_for(centre, pts, 8);
}

Expected<PatternView, PatternError> PatternExtractor::view_for(const cv::Point2f& c, const cv::Point* outline,
                                                               std::size_t n) const {
  if (outline == nullptr || n == 0) return unexpected(PatternError::kBadInput);
  const double cx = c.x, cy = c.y;
  const auto centre = cam_.unproject(Eigen::Vector2d(cx, cy));
  if (!centre) return unexpected(PatternError::kOutsideImageCircle);
  PatternView v;
  v.z = centre->cast<float>().normalized();
  Eigen::Vector3f up = up_ - up_.dot(v.z) * v.z;
  if (up.norm() < 1e-3f) {
    // Looking straight up: no "up" in the view; use the image's -y direction instead.
    const auto above = cam_.unproject(Eigen::Vector2d(cx, cy - 1.0));
    if (!above) return unexpected(PatternError::kDegenerate);
    const Eigen::Vector3f a = above->cast<float>();
    up = a - a.dot(v.z) * v.z;
    if (up.norm() < 1e-6f) return unexpected(PatternError::kDegenerate);
  }
  v.y = -up.normalized();
  v.x = v.y.cross(v.z).normalized();
  // Extents: the outline points, each with the four corners of its pixel.
  float a0 = 1e9f, a1 = -1e9f, b0 = 1e9f, b1 = -1e9f;
  int used = 0;
  for (std::size_t i = 0; i < n; ++i) {
    for (int corner = 0; corner < 4; ++corner) {
      const double px = outline[i].x + ((corner & 1) != 0 ? 0.5 : -0.5);
      const double py = outline[i].y + ((corner & 2) != 0 ? 0.5 : -0.5);
      const auto r = cam_.unproject(Eigen::Vector2d(px, py));
      if (!r) continue;
      const Eigen::Vector3f rf = r->cast<float>();
      const float zc = rf.dot(v.z);
      if (zc < 0.05f) continue;  // more than ~87 degrees off the view axis: the extent would explode
      const float a = rf.dot(v.x) / zc, b = rf.dot(v.y) / zc;
      a0 = std::min(a0, a), a1 = std::max(a1, a), b0 = std::min(b0, b), b1 = std::max(b1, b);
      ++used;
    }
  }
  if (used < 2 || !(a1 - a0 > 1e-5f) || !(b1 - b0 > 1e-5f)) return unexpected(PatternError::kDegenerate);
  v.a0 = a0, v.a1 = a1, v.b0 = b0, v.b1 = b1;
  return v;
}

namespace {
// Bilinear grey level (mean of the channels) of a CV_8UC3 image at (u, v), inside the image.
float grey_bilinear(const cv::Mat& img, float u, float v) noexcept {
  const int w = img.cols, h = img.rows;
  const int x0 = std::min(static_cast<int>(u), std::max(w - 2, 0));
  const int y0 = std::min(static_cast<int>(v), std::max(h - 2, 0));
  const float fx = u - static_cast<float>(x0), fy = v - static_cast<float>(y0);
  const std::uint8_t* r0 = img.ptr<std::uint8_t>(y0) + 3 * x0;
  const std::uint8_t* r1 = img.ptr<std::uint8_t>(std::min(y0 + 1, h - 1)) + 3 * x0;
  const int s00 = r0[0] + r0[1] + r0[2], s01 = r0[3] + r0[4] + r0[5];
  const int s10 = r1[0] + r1[1] + r1[2], s11 = r1[3] + r1[4] + r1[5];
  const float top = static_cast<float>(s00) + fx * static_cast<float>(s01 - s00);
  const float bot = static_cast<float>(s10) + fx * static_cast<float>(s11 - s10);
  return (top + fy * (bot - top)) / 3.f;
}
}  // namespace

int PatternExtractor::sample_ray(const cv::Mat& bgr, const Eigen::Vector3f& ray, float* u_out,
                                 float* v_out) const noexcept {
  const auto& p = camf_.params();
  const int w = bgr.cols, h = bgr.rows;
  // KB4 projection inline (float): theta = atan2(r, z), d(theta), pixel.
  const float rr = std::sqrt(ray.x() * ray.x() + ray.y() * ray.y());
  const float theta = std::atan2(rr, ray.z());
  if (theta > p.max_incidence) return -1;
  float u = p.cx, v = p.cy;
  if (rr > 1e-7f) {
    const float t2 = theta * theta;
    const float d = theta * (1.f + t2 * (p.k[0] + t2 * (p.k[1] + t2 * (p.k[2] + t2 * p.k[3]))));
    u = p.fx * d * ray.x() / rr + p.cx;
    v = p.fy * d * ray.y() / rr + p.cy;
  }
  if (!(u >= 0.f && v >= 0.f && u <= static_cast<float>(w - 1) && v <= static_cast<float>(h - 1))) return -1;
  if (u_out != nullptr) *u_out = u;
  if (v_out != nullptr) *v_out = v;
  return static_cast<int>(std::clamp(grey_bilinear(bgr, u, v) + 0.5f, 0.f, 255.f));
}

void PatternExtractor::sample(const cv::Mat& bgr, const cv::Mat1b& mask, const PatternView& view,
                              Pattern& out) const noexcept {
  out.view = view;
  const int w = bgr.cols, h = bgr.rows;
  const bool have_mask = !mask.empty() && mask.size() == bgr.size();
  const float da = (view.a1 - view.a0) / static_cast<float>(kPatternWidth);
  const float db = (view.b1 - view.b0) / static_cast<float>(kPatternHeight);
  for (int j = 0; j < kPatternHeight; ++j) {
    const float b = view.b0 + (static_cast<float>(j) + 0.5f) * db;
    for (int i = 0; i < kPatternWidth; ++i) {
      const float a = view.a0 + (static_cast<float>(i) + 0.5f) * da;
      const auto k = static_cast<std::size_t>(j * kPatternWidth + i);
      float u = 0.f, v = 0.f;
      const int g = sample_ray(bgr, view.z + a * view.x + b * view.y, &u, &v);
      if (g < 0) {
        out.grey[k] = 0;
        out.mask[k] = 2;
        continue;
      }
      out.grey[k] = static_cast<std::uint8_t>(g);
      if (have_mask) {
        const int xn = std::min(static_cast<int>(u + 0.5f), w - 1), yn = std::min(static_cast<int>(v + 0.5f), h - 1);
        out.mask[k] = mask(yn, xn) != 0 ? 1 : 0;
      } else {
        out.mask[k] = 1;
      }
    }
  }
}

namespace {
// Whether image point (u, v) falls on a nonzero pixel of `hidden` (empty: never).
bool on_hidden(const cv::Mat1b& hidden, float u, float v) noexcept {
  if (hidden.empty()) return false;
  const int x = std::clamp(static_cast<int>(u + 0.5f), 0, hidden.cols - 1);
  const int y = std::clamp(static_cast<int>(v + 0.5f), 0, hidden.rows - 1);
  return hidden(y, x) != 0;
}
}  // namespace

float PatternExtractor::match_nearby(const cv::Mat& bgr, const Pattern& ref, int max_shift, PatternView& best,
                                     const cv::Mat1b& hidden) const noexcept {
  const bool use_hidden = !hidden.empty() && hidden.size() == bgr.size();
  const int s = std::clamp(max_shift, 0, kMaxShift);
  const int ww = kPatternWidth + 2 * s, wh = kPatternHeight + 2 * s;
  const PatternView& view = ref.view;
  const float da = (view.a1 - view.a0) / static_cast<float>(kPatternWidth);
  const float db = (view.b1 - view.b0) / static_cast<float>(kPatternHeight);
  for (int j = 0; j < wh; ++j) {
    const float b = view.b0 + (static_cast<float>(j - s) + 0.5f) * db;
    for (int i = 0; i < ww; ++i) {
      const float a = view.a0 + (static_cast<float>(i - s) + 0.5f) * da;
      float u = 0.f, v = 0.f;
      int g = sample_ray(bgr, view.z + a * view.x + b * view.y, &u, &v);
      if (g >= 0 && use_hidden && on_hidden(hidden, u, v)) g = -1;
      window_[static_cast<std::size_t>(j * ww + i)] = static_cast<std::int16_t>(g);
    }
  }
  // The reference samples that take part, in sample order: its foreground ones when it has any, else all but
  // those outside the image. Listed once with their window offsets instead of tested at every shift.
  bool any = false;
  for (std::size_t k = 0; k < static_cast<std::size_t>(kPatternSamples); ++k) any = any || ref.mask[k] == 1;
  std::size_t nref = 0;
  for (int j = 0; j < kPatternHeight; ++j) {
    for (int i = 0; i < kPatternWidth; ++i) {
      const auto k = static_cast<std::size_t>(j * kPatternWidth + i);
      if (ref.mask[k] == 2 || (any && ref.mask[k] != 1)) continue;
      ref_offset_[nref] = (j + s) * ww + (i + s);
      ref_grey_[nref] = ref.grey[k];
      ++nref;
    }
  }
  float best_ncc = -1.f;
  int best_dx = 0, best_dy = 0;
  for (int dy = -s; dy <= s; ++dy) {
    for (int dx = -s; dx <= s; ++dx) {
      // Integer sums: grey levels are integers, so these equal the double sums exactly (far below 2^31).
      std::int32_t sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
      int n = 0;
      const int shift = dy * ww + dx;
      for (std::size_t t = 0; t < nref; ++t) {
        const int g = window_[static_cast<std::size_t>(ref_offset_[t] + shift)];
        if (g < 0) continue;
        const int x = ref_grey_[t];
        sa += x, sb += g, saa += x * x, sbb += g * g, sab += x * g;
        ++n;
      }
      if (n < 8) continue;
      const double dsa = sa, dsb = sb;
      const double va = saa - dsa * dsa / n, vb = sbb - dsb * dsb / n;
      if (va < n * 1.0 || vb < n * 1.0) continue;
      const auto c = static_cast<float>((sab - dsa * dsb / n) / std::sqrt(va * vb));
      if (c > best_ncc) best_ncc = c, best_dx = dx, best_dy = dy;
    }
  }
  best = view;
  best.a0 += static_cast<float>(best_dx) * da, best.a1 += static_cast<float>(best_dx) * da;
  best.b0 += static_cast<float>(best_dy) * db, best.b1 += static_cast<float>(best_dy) * db;
  return best_ncc < -0.999f ? 0.f : best_ncc;
}

namespace {
bool any_fg(const Pattern& p) noexcept;
}  // namespace

float PatternExtractor::background_share(const cv::Mat& bgr, const cv::Mat& mean, const cv::Mat& threshold,
                                         const Pattern& ref, const PatternView& view,
                                         const cv::Mat1b& hidden) const noexcept {
  if (mean.size() != bgr.size() || threshold.size() != bgr.size() || mean.type() != CV_8UC3 ||
      threshold.type() != CV_8UC3)
    return 0.f;
  const bool use_hidden = !hidden.empty() && hidden.size() == bgr.size();
  const bool any = any_fg(ref);
  const float da = (view.a1 - view.a0) / static_cast<float>(kPatternWidth);
  const float db = (view.b1 - view.b0) / static_cast<float>(kPatternHeight);
  int n = 0, within = 0;
  for (int j = 0; j < kPatternHeight; ++j) {
    const float b = view.b0 + (static_cast<float>(j) + 0.5f) * db;
    for (int i = 0; i < kPatternWidth; ++i) {
      const auto k = static_cast<std::size_t>(j * kPatternWidth + i);
      if (ref.mask[k] == 2 || (any && ref.mask[k] != 1)) continue;
      const float a = view.a0 + (static_cast<float>(i) + 0.5f) * da;
      float u = 0.f, v = 0.f;
      const int g = sample_ray(bgr, view.z + a * view.x + b * view.y, &u, &v);
      if (g < 0 || (use_hidden && on_hidden(hidden, u, v))) continue;
      ++n;
      within += std::abs(static_cast<float>(g) - grey_bilinear(mean, u, v)) <= grey_bilinear(threshold, u, v) ? 1 : 0;
    }
  }
  return n > 0 ? static_cast<float>(within) / static_cast<float>(n) : 0.f;
}

void PatternExtractor::set_features(const PatternView& view, const std::array<float, 3>& mean_bgr, float area,
                                    PatternFeatures& f) noexcept {
  f.azimuth = std::atan2(view.z.y(), view.z.x());
  f.incidence = std::acos(std::clamp(view.z.z(), -1.f, 1.f));
  f.width = view.a1 - view.a0;
  f.height = view.b1 - view.b0;
  const float sum = mean_bgr[0] + mean_bgr[1] + mean_bgr[2];
  f.brightness = sum / 3.f;
  f.chroma_r = sum > 1.f ? mean_bgr[2] / sum : 1.f / 3.f;
  f.chroma_g = sum > 1.f ? mean_bgr[1] / sum : 1.f / 3.f;
  f.area = area;
}

namespace {
float ncc_where(const Pattern& a, const Pattern& b, bool use_a, bool use_b) noexcept {
  double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
  int n = 0;
  for (std::size_t k = 0; k < static_cast<std::size_t>(kPatternSamples); ++k) {
    if (a.mask[k] == 2 || b.mask[k] == 2) continue;
    const bool in = (use_a && a.mask[k] == 1) || (use_b && b.mask[k] == 1) || (!use_a && !use_b);
    if (!in) continue;
    const double x = a.grey[k], y = b.grey[k];
    sa += x, sb += y, saa += x * x, sbb += y * y, sab += x * y;
    ++n;
  }
  if (n < 8) return 0.f;
  const double va = saa - sa * sa / n, vb = sbb - sb * sb / n;
  // Below ~1 grey level of spread per sample the correlation is noise.
  if (va < n * 1.0 || vb < n * 1.0) return 0.f;
  return static_cast<float>((sab - sa * sb / n) / std::sqrt(va * vb));
}
bool any_fg(const Pattern& p) noexcept {
  return std::any_of(p.mask.begin(), p.mask.end(), [](std::uint8_t m) { return m == 1; });
}
}  // namespace

float PatternExtractor::ncc(const Pattern& a, const Pattern& b) noexcept {
  const bool fa = any_fg(a), fb = any_fg(b);
  return ncc_where(a, b, fa, fb);
}
float PatternExtractor::ncc_on(const Pattern& reference, const Pattern& current) noexcept {
  return ncc_where(reference, current, any_fg(reference), false);
}

}  // namespace safetyd::vision

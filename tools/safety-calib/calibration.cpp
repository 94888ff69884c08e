#include "calibration.hpp"

#include <glob.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace safetyd::calib {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

CalibError fail(CalibErrc c, std::string m) { return CalibError{c, std::move(m)}; }

void say(const Log& log, const std::string& s) {
  if (log) log(s);
}

// v with `prec` digits after the point.
std::string fmt(int prec, double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", prec, v);
  return b;
}

// The view index in OpenCV's CALIB_CHECK_COND message ("... for input array N ..."), if present.
std::optional<std::size_t> ill_conditioned_index(const std::string& what) {
  static constexpr const char* kKey = "Ill-conditioned matrix for input array ";
  const auto at = what.find(kKey);
  if (at == std::string::npos) return std::nullopt;
  std::size_t i = at + std::char_traits<char>::length(kKey);
  std::size_t v = 0;
  bool any = false;
  while (i < what.size() && what[i] >= '0' && what[i] <= '9') {
    v = v * 10 + static_cast<std::size_t>(what[i] - '0');
    ++i;
    any = true;
  }
  if (!any) return std::nullopt;
  return v;
}

vision::Kb4CameraD to_model(const cv::Matx33d& K, const cv::Vec4d& D, cv::Size size, double max_incidence_deg) {
  vision::Kb4Params<double> p;
  p.fx = K(0, 0);
  p.fy = K(1, 1);
  p.cx = K(0, 2);
  p.cy = K(1, 2);
  p.k = {D[0], D[1], D[2], D[3]};
  p.width = size.width;
  p.height = size.height;
  p.max_incidence = max_incidence_deg * kDeg;
  return vision::Kb4CameraD(p);
}

cv::Matx33d K_of(const vision::Kb4CameraD& m) {
  const auto& p = m.params();
  return {p.fx, 0, p.cx, 0, p.fy, p.cy, 0, 0, 1};
}
cv::Vec4d D_of(const vision::Kb4CameraD& m) {
  const auto& p = m.params();
  return {p.k[0], p.k[1], p.k[2], p.k[3]};
}

// The largest incidence up to which d(theta) keeps increasing (the model stays invertible).
double monotonic_limit_deg(const vision::Kb4CameraD& m, double up_to_deg) {
  for (double t = 0.0; t <= up_to_deg; t += 0.05)
    if (!(m.distortion_derivative(t * kDeg) > 0.0)) return std::max(0.0, t - 0.05);
  return up_to_deg;
}

ViewError view_error(const std::string& name, const std::vector<cv::Point2d>& measured,
                     const std::vector<cv::Point2d>& predicted) {
  ViewError e;
  e.name = name;
  double sum = 0.0;
  for (std::size_t i = 0; i < measured.size(); ++i) {
    const double d = cv::norm(measured[i] - predicted[i]);
    sum += d * d;
    e.max_px = std::max(e.max_px, d);
  }
  e.rms_px = measured.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(measured.size()));
  return e;
}

// Pose of a board view for a known fisheye model: PnP on the undistorted (normalised, ideal pinhole) points.
// Valid for boards in front of the camera (below 90 degrees), which every board OpenCV calibrates with is.
bool board_pose(const vision::Kb4CameraD& model, const std::vector<cv::Point3d>& object,
                const std::vector<cv::Point2d>& image, cv::Vec3d& rvec, cv::Vec3d& tvec) {
  std::vector<cv::Point2d> normalised;
  cv::fisheye::undistortPoints(image, normalised, K_of(model), D_of(model));
  return cv::solvePnP(object, normalised, cv::Matx33d::eye(), cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_ITERATIVE);
}

// Both detectors can lock onto part of a larger board (a 4x6 window of a 6x8 board): every view would then be
// a different piece of the board and the calibration garbage. On a whole board the squares one row beyond the
// outer corners (the border squares) alternate in colour and the row beyond them is the plain margin; on a
// piece, the alternation continues. Samples square centres 0.5 and 1.5 squares outside each edge.
bool is_part_of_larger_board(const cv::Mat& gray, const std::vector<cv::Point2f>& corners, const Board& b) {
  const auto at = [&](int c, int r) { return corners[static_cast<std::size_t>(r * b.cols + c)]; };
  const auto sample = [&](cv::Point2f p, double& v) {
    const int x = static_cast<int>(std::lround(p.x)), y = static_cast<int>(std::lround(p.y));
    if (x < 1 || y < 1 || x > gray.cols - 2 || y > gray.rows - 2) return false;
    v = cv::mean(gray(cv::Rect(x - 1, y - 1, 3, 3)))[0];
    return true;
  };
  // One edge: corners e(k) on the edge, i(k) one row/column inward, k = 0..n-1.
  // The checker continues when the squares beyond alternate in step with the border squares, opposite in colour
  // (a checkerboard): their neighbour-to-neighbour differences are then anti-correlated. Texture or an edge
  // behind a whole board's margin is not.
  const auto edge_continues = [&](auto e, auto in, int n) {
    double cross = 0.0, border_energy = 0.0, beyond_energy = 0.0;
    double prev_border = 0.0, prev_beyond = 0.0;
    for (int k = 0; k + 1 < n; ++k) {
      const cv::Point2f mid = 0.5f * (e(k) + e(k + 1));
      const cv::Point2f step = mid - 0.5f * (in(k) + in(k + 1));  // one square outward
      double vb = 0.0, vo = 0.0;
      if (!sample(mid + 0.5f * step, vb) || !sample(mid + 1.5f * step, vo)) return false;  // off the image
      if (k > 0) {
        const double db = vb - prev_border, dout = vo - prev_beyond;
        cross -= db * dout;
        border_energy += db * db;
        beyond_energy += dout * dout;
      }
      prev_border = vb;
      prev_beyond = vo;
    }
    if (!(border_energy > 0.0) || !(beyond_energy > 0.0)) return false;
    const double correlation = cross / std::sqrt(border_energy * beyond_energy);
    return correlation > 0.85 && beyond_energy > 0.5 * border_energy;
  };
  const int C = b.cols, R = b.rows;
  return edge_continues([&](int k) { return at(k, 0); }, [&](int k) { return at(k, 1); }, C) ||
         edge_continues([&](int k) { return at(k, R - 1); }, [&](int k) { return at(k, R - 2); }, C) ||
         edge_continues([&](int k) { return at(0, k); }, [&](int k) { return at(1, k); }, R) ||
         edge_continues([&](int k) { return at(C - 1, k); }, [&](int k) { return at(C - 2, k); }, R);
}

}  // namespace

std::optional<Board> parse_board(const std::string& text, double square_m) {
  int c = 0, r = 0;
  char x = 0;
  if (std::sscanf(text.c_str(), "%d%c%d", &c, &x, &r) != 3 || (x != 'x' && x != 'X')) return std::nullopt;
  if (c < 2 || r < 2 || c > 100 || r > 100 || !(square_m > 0.0) || !std::isfinite(square_m)) return std::nullopt;
  return Board{c, r, square_m};
}

std::optional<cv::Size> parse_size(const std::string& text) {
  int w = 0, h = 0;
  char x = 0;
  if (std::sscanf(text.c_str(), "%d%c%d", &w, &x, &h) != 3 || (x != 'x' && x != 'X')) return std::nullopt;
  if (w < 1 || h < 1 || w > 16384 || h > 16384) return std::nullopt;
  return cv::Size(w, h);
}

std::vector<cv::Point3d> board_points(const Board& b) {
  std::vector<cv::Point3d> pts;
  pts.reserve(static_cast<std::size_t>(b.cols * b.rows));
  for (int r = 0; r < b.rows; ++r)
    for (int c = 0; c < b.cols; ++c) pts.emplace_back(c * b.square_m, r * b.square_m, 0.0);
  return pts;
}

Expected<std::vector<std::string>, CalibError> expand_glob(const std::string& pattern) {
  glob_t g{};
  const int rc = ::glob(pattern.c_str(), 0, nullptr, &g);
  std::vector<std::string> out;
  if (rc == 0)
    for (std::size_t i = 0; i < g.gl_pathc; ++i) out.emplace_back(g.gl_pathv[i]);
  globfree(&g);
  if (out.empty()) return unexpected(fail(CalibErrc::kInput, "no files match " + pattern));
  std::sort(out.begin(), out.end());
  return out;
}

std::optional<std::vector<cv::Point2d>> find_chessboard(const cv::Mat& image, const Board& board,
                                                       CornerRefinement refine) {
  cv::Mat gray;
  if (image.channels() == 3) cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  else if (image.channels() == 4) cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  else gray = image;
  if (gray.depth() != CV_8U) gray.convertTo(gray, CV_8U);
  const cv::Size pattern(board.cols, board.rows);
  std::vector<cv::Point2f> corners;
  try {
    // kTwoScale: detection and the first refinement at about VGA size, then a final one at full resolution with
    // a window of ceil(scale) pixels (see CornerRefinement).
    const double scale = refine == CornerRefinement::kTwoScale
                             ? std::sqrt(static_cast<double>(gray.total()) / (640.0 * 480.0))
                             : 1.0;
    cv::Mat small = gray;
    if (scale > 1.0) {
      cv::resize(gray, small, cv::Size(static_cast<int>(gray.cols / scale), static_cast<int>(gray.rows / scale)));
    }
    const cv::TermCriteria crit(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 100, 1e-4);
    bool ok = cv::findChessboardCorners(small, pattern, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
    if (ok) {
      // Refinement window: half the smallest corner spacing (rows and columns), the largest window that does not
      // reach the neighbouring corners.
      double spacing = 1e9;
      const auto at = [&](int c, int r) { return corners[static_cast<std::size_t>(r * board.cols + c)]; };
      for (int r = 0; r < board.rows; ++r)
        for (int c = 0; c < board.cols; ++c) {
          if (c + 1 < board.cols) spacing = std::min(spacing, static_cast<double>(cv::norm(at(c + 1, r) - at(c, r))));
          if (r + 1 < board.rows) spacing = std::min(spacing, static_cast<double>(cv::norm(at(c, r + 1) - at(c, r))));
        }
      const int win = std::clamp(static_cast<int>(std::ceil(0.5 * spacing)), 2, 15);
      cv::cornerSubPix(small, corners, cv::Size(win, win), cv::Size(-1, -1), crit);
      if (scale > 1.0) {
        const float sx = static_cast<float>(gray.cols) / static_cast<float>(small.cols);
        const float sy = static_cast<float>(gray.rows) / static_cast<float>(small.rows);
        for (auto& p : corners) p = cv::Point2f(p.x * sx, p.y * sy);
        const int fine = static_cast<int>(std::ceil(scale));
        cv::cornerSubPix(gray, corners, cv::Size(fine, fine), cv::Size(-1, -1), crit);
      }
    } else {
      // The sector-based detector copes better with strong distortion; it refines on its own.
      ok = cv::findChessboardCornersSB(gray, pattern, corners, cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY);
    }
    if (!ok || corners.size() != static_cast<std::size_t>(board.cols * board.rows)) return std::nullopt;
  } catch (const cv::Exception&) {
    return std::nullopt;
  }
  if (is_part_of_larger_board(gray, corners, board)) return std::nullopt;
  // Canonical order: the square between corners 0, 1, cols, cols+1 is the dark one. The detectors may return
  // a board's corners from either end; when cols + rows is odd, the 180-degree turn swaps square colours, so
  // this makes the order the same in every image (stereo pairs need that). Symmetric boards stay as detected.
  if ((board.cols + board.rows) % 2 == 1) {
    const auto square_mean = [&](int c, int r) {
      const auto at = [&](int cc, int rr) { return corners[static_cast<std::size_t>(rr * board.cols + cc)]; };
      const cv::Point2f m = 0.25f * (at(c, r) + at(c + 1, r) + at(c, r + 1) + at(c + 1, r + 1));
      const int x = std::clamp(static_cast<int>(std::lround(m.x)), 1, gray.cols - 2);
      const int y = std::clamp(static_cast<int>(std::lround(m.y)), 1, gray.rows - 2);
      return cv::mean(gray(cv::Rect(x - 1, y - 1, 3, 3)))[0];
    };
    if (square_mean(0, 0) > square_mean(1, 0)) std::reverse(corners.begin(), corners.end());
  }
  std::vector<cv::Point2d> out(corners.begin(), corners.end());
  return out;
}

Expected<Detections, CalibError> detect_views(const std::vector<std::string>& files, const Board& board,
                                              const Log& log, CornerRefinement refine) {
  Detections d;
  const auto object = board_points(board);
  for (const std::string& f : files) {
    cv::Mat img;
    try {
      img = cv::imread(f, cv::IMREAD_GRAYSCALE);
    } catch (const cv::Exception& e) {
      return unexpected(fail(CalibErrc::kImage, f + ": " + e.what()));
    }
    if (img.empty()) return unexpected(fail(CalibErrc::kImage, f + ": cannot read image"));
    if (d.image_size.area() == 0) d.image_size = img.size();
    if (img.size() != d.image_size)
      return unexpected(fail(CalibErrc::kImage, f + ": image size differs from the first image's"));
    auto corners = find_chessboard(img, board, refine);
    if (!corners) {
      say(log, f + ": board not found");
      d.missed.push_back(f);
      continue;
    }
    d.views.push_back(View{f, object, std::move(*corners)});
  }
  say(log, "board found in " + std::to_string(d.views.size()) + " of " + std::to_string(files.size()) + " images");
  return d;
}

Expected<std::vector<View>, CalibError> views_from_points(const std::vector<std::vector<cv::Point3d>>& object,
                                                          const std::vector<std::vector<cv::Point2d>>& image,
                                                          const std::string& name_prefix) {
  if (object.size() != image.size() && object.size() != 1)
    return unexpected(fail(CalibErrc::kInput, "object points have " + std::to_string(object.size()) +
                                                  " views, image points " + std::to_string(image.size())));
  std::vector<View> views;
  for (std::size_t i = 0; i < image.size(); ++i) {
    const auto& obj = object.size() == 1 ? object[0] : object[i];
    if (obj.size() != image[i].size())
      return unexpected(fail(CalibErrc::kInput, name_prefix + std::to_string(i) + ": " + std::to_string(obj.size()) +
                                                    " board points but " + std::to_string(image[i].size()) +
                                                    " image points"));
    if (obj.size() < 4) return unexpected(fail(CalibErrc::kInput, name_prefix + std::to_string(i) + ": fewer than 4 points"));
    views.push_back(View{name_prefix + std::to_string(i), obj, image[i]});
  }
  return views;
}

std::vector<cv::Point2d> reproject(const vision::Kb4CameraD& model, const std::vector<cv::Point3d>& object,
                                   const cv::Vec3d& rvec, const cv::Vec3d& tvec) {
  cv::Matx33d R;
  cv::Rodrigues(rvec, R);
  std::vector<cv::Point2d> out;
  out.reserve(object.size());
  for (const auto& X : object) {
    const cv::Vec3d p = R * cv::Vec3d(X.x, X.y, X.z) + tvec;
    const auto px = model.project(Eigen::Vector3d(p[0], p[1], p[2]));
    // Outside the declared field: report a point at infinity so the error shows, never a silent zero.
    out.emplace_back(px ? cv::Point2d(px->x(), px->y()) : cv::Point2d(1e9, 1e9));
  }
  return out;
}

Expected<IntrinsicResult, CalibError> calibrate_intrinsic(const std::vector<View>& views, cv::Size image_size,
                                                          const IntrinsicOptions& opt, const Log& log) {
  if (image_size.area() <= 0) return unexpected(fail(CalibErrc::kInput, "image size unknown"));
  std::vector<std::size_t> active;
  for (std::size_t i = 0; i < views.size(); ++i) {
    if (views[i].object.size() != views[i].image.size() || views[i].object.size() < 4)
      return unexpected(fail(CalibErrc::kInput, views[i].name + ": needs >= 4 matching board/image points"));
    active.push_back(i);
  }
  IntrinsicResult res;
  cv::Matx33d K;
  cv::Vec4d D;
  std::vector<cv::Vec3d> rvecs, tvecs;
  double rms = 0.0;
  const int flags = cv::fisheye::CALIB_RECOMPUTE_EXTRINSIC | cv::fisheye::CALIB_CHECK_COND | cv::fisheye::CALIB_FIX_SKEW;
  const cv::TermCriteria crit(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, opt.max_iterations, opt.epsilon);
  for (;;) {
    if (static_cast<int>(active.size()) < opt.min_views)
      return unexpected(fail(CalibErrc::kTooFewViews, "only " + std::to_string(active.size()) +
                                                          " usable views left (need " + std::to_string(opt.min_views) +
                                                          ")"));
    std::vector<std::vector<cv::Point3d>> obj;
    std::vector<std::vector<cv::Point2d>> img;
    for (std::size_t i : active) {
      obj.push_back(views[i].object);
      img.push_back(views[i].image);
    }
    K = cv::Matx33d::zeros();
    D = cv::Vec4d::all(0.0);
    rvecs.clear();
    tvecs.clear();
    try {
      rms = cv::fisheye::calibrate(obj, img, image_size, K, D, rvecs, tvecs, flags, crit);
      break;
    } catch (const cv::Exception& e) {
      // CHECK_COND names the offending view by its index in the arrays passed; drop it and solve again.
      const std::string what = e.what();
      if (const auto idx = ill_conditioned_index(what)) {
        const std::size_t bad = *idx;
        if (bad < active.size()) {
          say(log, "dropping " + views[active[bad]].name + ": ill-conditioned view (CALIB_CHECK_COND)");
          res.dropped.push_back(views[active[bad]].name + ": ill-conditioned (CALIB_CHECK_COND)");
          active.erase(active.begin() + static_cast<std::ptrdiff_t>(bad));
          continue;
        }
      }
      return unexpected(fail(CalibErrc::kSolver, "cv::fisheye::calibrate: " + what));
    }
  }
  if (!std::isfinite(rms) || !std::isfinite(K(0, 0)) || !std::isfinite(D[0]) || !std::isfinite(D[3]) ||
      !(K(0, 0) > 0.0) || !(K(1, 1) > 0.0))
    return unexpected(fail(CalibErrc::kSolver, "solver returned non-finite or non-positive parameters"));

  res.rms_px = rms;
  res.used = active;
  res.rvecs = rvecs;
  res.tvecs = tvecs;
  // The data's field of view: beyond it the polynomial is extrapolated.
  double max_theta = 0.0;
  for (std::size_t k = 0; k < active.size(); ++k) {
    cv::Matx33d R;
    cv::Rodrigues(rvecs[k], R);
    for (const auto& X : views[active[k]].object) {
      const cv::Vec3d p = R * cv::Vec3d(X.x, X.y, X.z) + tvecs[k];
      max_theta = std::max(max_theta, std::atan2(std::hypot(p[0], p[1]), p[2]));
    }
  }
  res.max_observed_incidence_deg = max_theta / kDeg;
  double max_inc = opt.max_incidence_deg;
  vision::Kb4CameraD model = to_model(K, D, image_size, max_inc);
  if (model.validate()) {
    const double lim = monotonic_limit_deg(model, max_inc);
    if (lim < res.max_observed_incidence_deg)
      return unexpected(fail(CalibErrc::kSolver, "distortion polynomial is not increasing over the observed field (" +
                                                     fmt(1, lim) + " deg < " +
                                                     fmt(1, res.max_observed_incidence_deg) + " deg)"));
    say(log, "max incidence lowered to " + fmt(1, lim) + " deg: d(theta) stops increasing there");
    max_inc = lim;
    model = to_model(K, D, image_size, max_inc);
    if (model.validate()) return unexpected(fail(CalibErrc::kSolver, "calibrated model is not valid"));
  }
  if (max_inc > res.max_observed_incidence_deg + 5.0)
    say(log, "note: boards reach " + fmt(1, res.max_observed_incidence_deg) + " deg incidence; the model is "
             "extrapolated up to " + fmt(1, max_inc) + " deg");
  res.model = model;
  for (std::size_t k = 0; k < active.size(); ++k) {
    std::vector<cv::Point2d> pred;
    cv::fisheye::projectPoints(views[active[k]].object, pred, rvecs[k], tvecs[k], K, D);
    res.views.push_back(view_error(views[active[k]].name, views[active[k]].image, pred));
  }
  return res;
}

Expected<StereoResult, CalibError> calibrate_stereo(const std::vector<StereoView>& pairs,
                                                    const std::array<vision::Kb4CameraD, 2>& models,
                                                    const StereoOptions& opt, const Log& log) {
  if (pairs.size() < 1) return unexpected(fail(CalibErrc::kTooFewViews, "no stereo pairs"));
  if (models[0].width() != models[1].width() || models[0].height() != models[1].height())
    say(log, "note: the two cameras have different image sizes");
  std::vector<std::vector<cv::Point3d>> obj;
  std::array<std::vector<std::vector<cv::Point2d>>, 2> img;
  for (const StereoView& p : pairs) {
    if (p.object.size() < 4 || p.image[0].size() != p.object.size() || p.image[1].size() != p.object.size())
      return unexpected(fail(CalibErrc::kInput, p.name + ": needs >= 4 board points seen in both images"));
    obj.push_back(p.object);
    img[0].push_back(p.image[0]);
    img[1].push_back(p.image[1]);
  }
  cv::Matx33d K0 = K_of(models[0]), K1 = K_of(models[1]);
  cv::Vec4d D0 = D_of(models[0]), D1 = D_of(models[1]);
  cv::Matx33d R;
  cv::Vec3d T;
  const int flags = opt.refine_intrinsics ? (cv::fisheye::CALIB_USE_INTRINSIC_GUESS | cv::fisheye::CALIB_FIX_SKEW |
                                             cv::fisheye::CALIB_RECOMPUTE_EXTRINSIC | cv::fisheye::CALIB_CHECK_COND)
                                          : cv::fisheye::CALIB_FIX_INTRINSIC;
  const cv::TermCriteria crit(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, opt.max_iterations, opt.epsilon);
  double rms = 0.0;
  try {
    rms = cv::fisheye::stereoCalibrate(obj, img[0], img[1], K0, D0, K1, D1, cv::Size(models[0].width(), models[0].height()),
                                       R, T, flags, crit);
  } catch (const cv::Exception& e) {
    return unexpected(fail(CalibErrc::kSolver, std::string("cv::fisheye::stereoCalibrate: ") + e.what()));
  }
  if (!std::isfinite(rms) || !std::isfinite(T[0]) || !std::isfinite(R(0, 0)))
    return unexpected(fail(CalibErrc::kSolver, "stereo solver returned non-finite values"));
  StereoResult out;
  out.rms_px = rms;
  auto& c = out.calibration;
  const cv::Size size0(models[0].width(), models[0].height());
  const cv::Size size1(models[1].width(), models[1].height());
  c.models[0] = to_model(K0, D0, size0, models[0].params().max_incidence / kDeg);
  c.models[1] = to_model(K1, D1, size1, models[1].params().max_incidence / kDeg);
  for (int i = 0; i < 2; ++i)
    if (c.models[static_cast<std::size_t>(i)].validate())
      return unexpected(fail(CalibErrc::kSolver, "refined intrinsics of camera " + std::to_string(i) + " are not valid"));
  for (int r = 0; r < 3; ++r) {
    c.T(r) = T[r];
    for (int k = 0; k < 3; ++k) c.R(r, k) = R(r, k);
  }
  c.rms_px = rms;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    cv::Vec3d rv, tv;
    if (!board_pose(c.models[0], pairs[k].object, pairs[k].image[0], rv, tv)) continue;
    cv::Matx33d R0;
    cv::Rodrigues(rv, R0);
    cv::Vec3d rv1;
    cv::Rodrigues(R * R0, rv1);
    const cv::Vec3d tv1 = R * tv + T;
    auto p0 = reproject(c.models[0], pairs[k].object, rv, tv);
    auto p1 = reproject(c.models[1], pairs[k].object, rv1, tv1);
    std::vector<cv::Point2d> meas = pairs[k].image[0];
    meas.insert(meas.end(), pairs[k].image[1].begin(), pairs[k].image[1].end());
    p0.insert(p0.end(), p1.begin(), p1.end());
    out.views.push_back(view_error(pairs[k].name, meas, p0));
  }
  say(log, "stereo rms " + fmt(3, rms) + " px, baseline " + fmt(4, c.baseline_m()) + " m");
  return out;
}

cv::Mat render_intrinsic_report(const IntrinsicResult& res, const std::vector<View>& views, const std::string& title) {
  const auto& p = res.model.params();
  const double scale = std::min(1.0, 760.0 / std::max(p.width, p.height));
  const int w = static_cast<int>(p.width * scale), h = static_cast<int>(p.height * scale);
  const int header = 110, chart_w = 520;
  const int H = std::max(h, 360) + header + 20;
  cv::Mat3b img(H, w + chart_w + 30, cv::Vec3b(255, 255, 255));
  const cv::Point2d off(10, header);
  const auto to_px = [&](double u, double v) { return cv::Point(static_cast<int>(off.x + u * scale), static_cast<int>(off.y + v * scale)); };

  // Coverage panel: the sensor, the image circle of the declared field, 90 degrees, and the data's reach.
  cv::rectangle(img, to_px(0, 0), to_px(p.width, p.height), cv::Scalar(60, 60, 60), 1);
  const auto ring = [&](double theta_rad, cv::Scalar colour, int thick) {
    const double d = res.model.distort(theta_rad);
    cv::ellipse(img, to_px(p.cx, p.cy), cv::Size(static_cast<int>(p.fx * d * scale), static_cast<int>(p.fy * d * scale)),
                0, 0, 360, colour, thick, cv::LINE_AA);
  };
  ring(p.max_incidence, cv::Scalar(0, 0, 0), 2);
  ring(std::min(90.0 * kDeg, p.max_incidence), cv::Scalar(150, 150, 150), 1);
  ring(res.max_observed_incidence_deg * kDeg, cv::Scalar(0, 160, 0), 1);
  for (std::size_t k = 0; k < res.used.size(); ++k) {
    const View& v = views[res.used[k]];
    cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(static_cast<double>((k * 37) % 180), 220, 200)), bgr;
    cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
    const cv::Vec3b c = bgr.at<cv::Vec3b>(0, 0);
    for (const auto& q : v.image) cv::circle(img, to_px(q.x, q.y), 2, cv::Scalar(c[0], c[1], c[2]), cv::FILLED, cv::LINE_AA);
  }

  // Per-view error bars.
  const int cx0 = w + 30, cy0 = header + 20, ch = std::max(h, 360) - 60;
  double emax = res.rms_px * 1.5;
  for (const auto& e : res.views) emax = std::max(emax, e.rms_px);
  emax = std::max(emax, 1e-3);
  const int n = static_cast<int>(res.views.size());
  const int bw = n > 0 ? std::max(2, (chart_w - 40) / n) : 10;
  cv::line(img, {cx0, cy0 + ch}, {cx0 + chart_w - 20, cy0 + ch}, cv::Scalar(0, 0, 0), 1);
  for (int i = 0; i < n; ++i) {
    const int bh = static_cast<int>(res.views[static_cast<std::size_t>(i)].rms_px / emax * ch);
    cv::rectangle(img, {cx0 + i * bw + 1, cy0 + ch - bh}, {cx0 + (i + 1) * bw - 1, cy0 + ch}, cv::Scalar(200, 120, 40),
                  cv::FILLED);
  }
  const int yr = cy0 + ch - static_cast<int>(res.rms_px / emax * ch);
  cv::line(img, {cx0, yr}, {cx0 + chart_w - 20, yr}, cv::Scalar(0, 0, 200), 1, cv::LINE_AA);
  cv::putText(img, "per-view RMS [px], red: overall " + fmt(3, res.rms_px), {cx0, cy0 - 6}, cv::FONT_HERSHEY_SIMPLEX,
              0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, "max " + fmt(3, emax), {cx0 + chart_w - 110, cy0 + 12}, cv::FONT_HERSHEY_SIMPLEX, 0.4,
              cv::Scalar(0, 0, 0), 1, cv::LINE_AA);

  const auto text = [&](const std::string& s, int line) {
    cv::putText(img, s, {10, 22 + 20 * line}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  };
  text(title, 0);
  text("fx " + fmt(3, p.fx) + "  fy " + fmt(3, p.fy) + "  cx " + fmt(3, p.cx) + "  cy " + fmt(3, p.cy) +
           "   k " + fmt(5, p.k[0]) + " " + fmt(5, p.k[1]) + " " + fmt(5, p.k[2]) + " " + fmt(5, p.k[3]),
       1);
  text("RMS " + fmt(3, res.rms_px) + " px over " + std::to_string(res.used.size()) + " views (" +
           std::to_string(res.dropped.size()) + " dropped)", 2);
  text("rings: black = declared field " + fmt(1, p.max_incidence / kDeg) + " deg, grey = 90 deg, green = data reach " +
           fmt(1, res.max_observed_incidence_deg) + " deg", 3);
  return img;
}

}  // namespace safetyd::calib

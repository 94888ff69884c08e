#include "safety/person_chain.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/core.hpp>

#include "vision/image_circle.hpp"

namespace safetyd::safety {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Body extent around the body point the chain locates. The representative pixel (see representative_pixel())
// is the top of the head's silhouette; the body hangs below it down to the floor. A standing 1.75 m person's toes
// reach 0.192 m in front of the body axis and the torso 0.195 m to the side (sim/person_model.hpp, from
// anthropometric tables); the arms' reach is the intrusion term C of ISO 13855 (separation.hpp), not ours.
constexpr double kColumnStep = 0.20;  // horizontal spacing of the columns that cover a one-camera ray stretch
constexpr std::size_t kMaxColumns = 16;
// A stereo region is one per person and tapers (a far end metres out is wide, the near end narrow): more, shorter
// columns keep the near column's half-length term small. Fits kMaxRegions with room to spare.
constexpr std::size_t kMaxStereoColumns = 48;
constexpr double kExtremeBandPx = 1.5;

// Whether some point of region r (axis near-far, radius_at along it) lies at heights [z_min, z_max]: its lowest
// point is not above z_max and its highest not below z_min (both are linear along the axis: ends suffice).
bool reaches_heights(const vision::PositionInterval& r, double z_min, double z_max) noexcept {
  const double rn = vision::radius_at(r, 0.0), rf = vision::radius_at(r, 1.0);
  return std::min(r.near.z() - rn, r.far.z() - rf) <= z_max && std::max(r.near.z() + rn, r.far.z() + rf) >= z_min;
}

bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }

}  // namespace

bool ChainConfig::valid() const noexcept {
  if (!perception.valid()) return false;
  if (!(max_person_speed_mps >= 0.0) || !std::isfinite(max_person_speed_mps)) return false;
  if (!(pixel_noise.bound_px > 0.0) || !(pixel_noise.sigma_px > 0.0) || !std::isfinite(pixel_noise.bound_px) ||
      !std::isfinite(pixel_noise.sigma_px))
    return false;
  if (!(workspace.z_max_m > workspace.z_min_m) || !(workspace.max_range_m > 0.0) || !std::isfinite(workspace.z_max_m) ||
      !std::isfinite(workspace.z_min_m) || !std::isfinite(workspace.max_range_m))
    return false;
  if (!(body_radius_m >= 0.0) || !(body_nominal_radius_m >= 0.0) || body_nominal_radius_m > body_radius_m ||
      !std::isfinite(body_radius_m))
    return false;
  if (!(stride_reach_m >= body_radius_m) || !std::isfinite(stride_reach_m)) return false;
  if (!(nominal_radius_per_stature >= 0.0) || !(nominal_radius_per_stature <= 0.5)) return false;
  if (!std::isfinite(min_top_height_m)) return false;
  if (!std::isfinite(prior_top_height_m) || !(prior_top_height_m > workspace.z_min_m) ||
      !(prior_top_height_m <= workspace.z_max_m))
    return false;
  if (!(coast_bound_factor >= 1.0) || !std::isfinite(coast_bound_factor)) return false;
  if (!(robot_mask.margin_px >= 0.0) || !(robot_mask.margin_m >= 0.0)) return false;
  if (health.sample_step < 1) return false;
  return true;
}

const char* to_string(NominalSource s) noexcept {
  switch (s) {
    case NominalSource::kStereo:
      return "stereo";
    case NominalSource::kFixedHeight:
      return "fixed_height";
    case NominalSource::kLastFix:
      return "last_fix";
    case NominalSource::kPrior:
      return "prior";
    case NominalSource::kNearEnd:
      return "near_end";
  }
  return "unknown";
}

const char* to_string(ChainErrc e) noexcept {
  switch (e) {
    case ChainErrc::kBadConfig:
      return "bad chain configuration";
    case ChainErrc::kBadCalibration:
      return "bad camera calibration (or the robot inside a camera)";
    case ChainErrc::kBadFrame:
      return "bad frame (size or type)";
    case ChainErrc::kBadJoints:
      return "joint angles not finite or implausible";
    case ChainErrc::kTimeNotIncreasing:
      return "frame times not increasing";
    case ChainErrc::kPerception:
      return "perception error";
    case ChainErrc::kTooManyPersons:
      return "too many persons";
  }
  return "unknown chain error";
}

PersonChain::PersonChain(const vision::StereoRig& rig, const ChainConfig& cfg, RobotModel robot,
                         std::array<RobotMaskRenderer, 2> masks, std::array<vision::PerceptionPipeline, 2> perception)
    : rig_(rig),
      cfg_(cfg),
      robot_(std::move(robot)),
      mask_renderers_(std::move(masks)),
      perception_(std::move(perception)) {}

Expected<PersonChain, ChainErrc> PersonChain::create(const vision::StereoRig& rig, const ChainConfig& cfg) {
  if (!cfg.valid()) return unexpected(ChainErrc::kBadConfig);
  for (const auto& cam : rig.cameras) {
    if (cam.model.validate().has_value()) return unexpected(ChainErrc::kBadCalibration);
    const Eigen::Matrix3d R = cam.T_robot_camera.linear();
    if (!R.allFinite() || !cam.T_robot_camera.translation().allFinite() ||
        !(R.transpose() * R).isApprox(Eigen::Matrix3d::Identity(), 1e-6) || !(R.determinant() > 0.0))
      return unexpected(ChainErrc::kBadCalibration);
  }
  auto robot = RobotModel::create(cfg.robot);
  if (!robot) return unexpected(ChainErrc::kBadConfig);
  auto m0 = RobotMaskRenderer::create(rig.cameras[0]);
  auto m1 = RobotMaskRenderer::create(rig.cameras[1]);
  if (!m0 || !m1) return unexpected(ChainErrc::kBadCalibration);
  // PerceptionPipeline::create(camera, params) derives the image-circle valid mask (vision/image_circle.hpp).
  auto p0 = vision::PerceptionPipeline::create(rig.cameras[0].model, cfg.perception);
  auto p1 = vision::PerceptionPipeline::create(rig.cameras[1].model, cfg.perception);
  if (!p0 || !p1) {
    const vision::PerceptionError e = !p0 ? p0.error() : p1.error();
    return unexpected(e == vision::PerceptionError::kBadCamera ? ChainErrc::kBadCalibration : ChainErrc::kBadConfig);
  }
  PersonChain chain(rig, cfg, std::move(robot).value(),
                    std::array<RobotMaskRenderer, 2>{std::move(m0).value(), std::move(m1).value()},
                    std::array<vision::PerceptionPipeline, 2>{std::move(p0).value(), std::move(p1).value()});
  for (std::size_t c = 0; c < 2; ++c) {
    const auto& model = rig.cameras[c].model;
    chain.masks_[c] = cv::Mat1b(model.height(), model.width(), static_cast<std::uint8_t>(0));
    chain.mask_scratch_[c] = cv::Mat1b(model.height(), model.width(), static_cast<std::uint8_t>(0));
    chain.explained_[c] = cv::Mat1b(model.height(), model.width(), static_cast<std::uint8_t>(0));
    chain.explained_integral_[c] = cv::Mat1i(model.height() + 1, model.width() + 1, 0);
    cv::compare(chain.perception_[c].valid_mask(), 0, chain.invalid_[c], cv::CMP_EQ);
  }
  // The robot must not contain a camera: check at the zero pose (the column stands between the cameras).
  auto zero = chain.robot_.pose(std::array<double, kArmJoints>{});
  if (zero.has_value()) {
    for (std::size_t c = 0; c < 2; ++c) {
      auto st = chain.mask_renderers_[c].render(*zero, cfg.robot_mask, chain.masks_[c]);
      if (!st) return unexpected(ChainErrc::kBadCalibration);
      if (st->camera_inside) return unexpected(ChainErrc::kBadCalibration);
    }
  }
  for (auto& m : chain.masks_) m.setTo(0);
  return chain;
}

const vision::PerceptionPipeline& PersonChain::perception(std::size_t camera) const noexcept {
  return perception_[camera < 2 ? camera : 1];
}

const cv::Mat1b& PersonChain::robot_mask(std::size_t camera) const noexcept { return masks_[camera < 2 ? camera : 1]; }

void PersonChain::reset() noexcept {
  for (auto& p : perception_) p.reset();
  for (auto& cam : memory_)
    for (auto& m : cam) m = TrackMemory{};
  rebuild_active_ = {false, false};
  have_prev_pose_ = false;
  clear_result();
}

// Commissioning reference (perception part; kept apart from the stereo/distance code of this file).
Expected<void, ChainErrc> PersonChain::set_reference(std::size_t camera, const cv::Mat& mean_bgr,
                                                     const cv::Mat& sigma_bgr, const cv::Mat1b& known) {
  if (camera > 1) return unexpected(ChainErrc::kBadConfig);
  auto r = perception_[camera].set_reference(mean_bgr, sigma_bgr, known);
  if (!r) {
    last_perception_error_ = r.error();
    return unexpected(ChainErrc::kPerception);
  }
  return {};
}

void PersonChain::clear_result() noexcept {
  const MonoTime t = result_.t;
  result_ = ChainResult{};
  result_.t = t;
}

// ---------------------------------------------------------------------------------------------------------------
// The representative pixel of a person in one camera: the body point nearest the robot.
//
// The cameras look straight up from the base, on either side of the arm's column, so the robot stands at (or very
// near) each optical axis and every robot part lies within a small horizontal radius of it. In an upward fisheye
// image the image radius grows monotonically with the incidence angle, i.e. falls with the elevation of the point
// above the camera's horizon, and the azimuth is the direction. A person standing at horizontal distance d spans
// incidences from atan2(d, z_head - z_cam) (head) to ~90 degrees (the body at camera height; below the horizon the
// 185-degree lens sees only 2.5 degrees more, so legs and feet are cut at the image circle). For the near side of
// the body the incidence is lower than for the far side at the same height. The blob's pixel nearest the image
// centre is therefore the near side of the head top: the extreme of the silhouette toward the robot. Both cameras'
// extremes belong to (nearly) the same body point, so it triangulates; the centroid would lie at a height that
// depends on how much of the body the image circle cuts, and farther from the robot than the near face.
// The rest of the body hangs below that point down to the floor, within the body radius of its vertical: the
// chain covers that with a vertical column (see column_regions()), which is how the feet near the base count.
//
// Sub-pixel: the pixels within kExtremeBandPx (radially) of the innermost one are averaged. A single innermost
// pixel jumps by a pixel between frames (at 2.5 m one pixel of disparity is about 0.1 m of depth); the band's
// radial bias is nearly the same in both cameras and moves the point mostly in height, not in depth.
bool PersonChain::scan_extreme(std::size_t c, const cv::Rect& box, Eigen::Vector2d& out) const noexcept {
  const auto& kp = rig_.cameras[c].model.params();
  const cv::Mat1b& fg = perception_[c].foreground();
  const cv::Rect b = box & cv::Rect(0, 0, fg.cols, fg.rows);
  if (b.empty()) return false;
  const double ifx = 1.0 / kp.fx, ify = 1.0 / kp.fy;
  double best = kInf;
  for (int y = b.y; y < b.y + b.height; ++y) {
    const std::uint8_t* row = fg.ptr<std::uint8_t>(y);
    const double dy = (y - kp.cy) * ify;
    for (int x = b.x; x < b.x + b.width; ++x) {
      if (row[x] != 255) continue;
      const double dx = (x - kp.cx) * ifx;
      best = std::min(best, dx * dx + dy * dy);
    }
  }
  if (!std::isfinite(best)) return false;
  const double rmax = std::sqrt(best) + kExtremeBandPx * std::min(ifx, ify);
  const double r2max = rmax * rmax;
  double sx = 0.0, sy = 0.0;
  int n = 0;
  for (int y = b.y; y < b.y + b.height; ++y) {
    const std::uint8_t* row = fg.ptr<std::uint8_t>(y);
    const double dy = (y - kp.cy) * ify;
    for (int x = b.x; x < b.x + b.width; ++x) {
      if (row[x] != 255) continue;
      const double dx = (x - kp.cx) * ifx;
      if (dx * dx + dy * dy <= r2max) {
        sx += x;
        sy += y;
        ++n;
      }
    }
  }
  if (n == 0) return false;
  out = Eigen::Vector2d(sx / n, sy / n);
  return true;
}

// The box of candidate k's blob in this frame, clipped to the image; none for a track without a blob (held,
// merged or coasting).
std::optional<cv::Rect> PersonChain::detected_blob_box(std::size_t c, std::size_t k) const noexcept {
  const auto& tracks = perception_[c].tracks();
  const auto& blobs = perception_[c].blobs();
  const std::size_t ti = candidate_track_[c][k];
  if (ti >= tracks.size()) return std::nullopt;
  const vision::Track& tr = tracks[ti];
  if (tr.support != vision::TrackSupport::kDetected || tr.blob < 0 || static_cast<std::size_t>(tr.blob) >= blobs.size())
    return std::nullopt;
  const cv::Mat1b& fg = perception_[c].foreground();
  return blobs[static_cast<std::size_t>(tr.blob)].box & cv::Rect(0, 0, fg.cols, fg.rows);
}

template <typename F>
bool PersonChain::for_each_blob_ray(std::size_t c, std::size_t k, F&& f) const noexcept {
  const auto box = detected_blob_box(c, k);
  if (!box) return false;
  const cv::Mat1b& fg = perception_[c].foreground();
  const cv::Rect b = *box;
  const auto& cam = rig_.cameras[c];
  const Eigen::Matrix3d R = cam.T_robot_camera.linear();
  for (int y = b.y; y < b.y + b.height; y += 2) {
    const std::uint8_t* row = fg.ptr<std::uint8_t>(y);
    for (int x = b.x; x < b.x + b.width; x += 2) {
      if (row[x] != 255) continue;
      const auto dc = cam.model.unproject(Eigen::Vector2d(static_cast<double>(x), static_cast<double>(y)));
      if (dc) f(Eigen::Vector3d(R * *dc));
    }
  }
  return true;
}

std::optional<Eigen::Vector2d> PersonChain::blob_bearing(std::size_t c, std::size_t k) const noexcept {
  Eigen::Vector2d sum(0, 0);
  const bool have = for_each_blob_ray(c, k, [&](const Eigen::Vector3d& d) {
    const Eigen::Vector2d h = d.head<2>();
    const double n = h.norm();
    if (n > 1e-9) sum += h / n;  // unit votes: a pixel near the zenith has no bearing to speak of
  });
  if (!have) return std::nullopt;
  const double n = sum.norm();
  if (!(n > 1e-9)) return std::nullopt;
  return Eigen::Vector2d(sum / n);
}

std::optional<PersonChain::BodyAxis> PersonChain::bearing_axis(const vision::StereoMatch& m,
                                                               const vision::StereoPoint& sp) const noexcept {
  const auto u0 = blob_bearing(0, m.index0);
  const auto u1 = blob_bearing(1, m.index1);
  if (!u0 || !u1) return std::nullopt;
  const std::array<Eigen::Vector3d, 2> o{rig_.cameras[0].T_robot_camera.translation(),
                                         rig_.cameras[1].T_robot_camera.translation()};
  // 0.01: within 0.6 degrees of parallel a thousandth of a radian of bearing moves the point metres.
  const auto P = vision::intersect_bearings(o[0].head<2>(), *u0, o[1].head<2>(), *u1, 0.01);
  if (!P) return std::nullopt;
  // Inside the top points' stereo region (horizontally): else one blob's bearing is not the body's (the arm cuts
  // it, or it holds more than the person) and the top point stays.
  const Eigen::Vector2d n = sp.region.near.head<2>();
  const Eigen::Vector2d nf = sp.region.far.head<2>() - n;
  const double l2 = nf.squaredNorm();
  const double s = l2 > 0.0 ? std::clamp((*P - n).dot(nf) / l2, 0.0, 1.0) : 0.0;
  if ((n + s * nf - *P).norm() > vision::radius_at(sp.region, s)) return std::nullopt;
  // Stature: the two top pixels' rays at the axis's horizontal distance.
  double h = 0.0;
  int hn = 0;
  for (std::size_t c = 0; c < 2; ++c) {
    const auto& cand = candidates_[c][c == 0 ? m.index0 : m.index1];
    const auto ray = vision::pixel_ray(rig_.cameras[c], cand.px);
    if (!ray) continue;
    const double dh = ray->dir.head<2>().norm();
    if (!(dh > 1e-6)) continue;
    h += ray->origin.z() + ray->dir.z() * (*P - ray->origin.head<2>()).norm() / dh;
    ++hn;
  }
  if (hn == 0) return std::nullopt;
  BodyAxis ax;
  ax.point = Eigen::Vector3d(P->x(), P->y(), sp.point.z());
  ax.radius = stature_radius(h / hn);
  return ax;
}

// Nominal of a pair: the body axis through the stereo point (a held pair: the track's last measured point), minus
// a typical body radius; for a measured pair the axis from the blobs' bearings (with the stature radius) and the
// blobs' nearest body points. False when no nominal came out.
bool PersonChain::axis_nominal(const vision::StereoMatch& m, const vision::StereoPoint& sp, bool held,
                               DistanceInterval& nominal, NominalSource& source) noexcept {
  bool have = false;
  Eigen::Vector3d point = sp.point;
  if (held) {
    const TrackMemory* m0 = memory_for(0, static_cast<std::uint32_t>(candidates_[0][m.index0].id), false);
    const TrackMemory* m1 = memory_for(1, static_cast<std::uint32_t>(candidates_[1][m.index1].id), false);
    const TrackMemory* pm = nullptr;
    for (const TrackMemory* mm : {m0, m1})
      if (mm != nullptr && mm->has_prior && (pm == nullptr || mm->prior_t > pm->prior_t)) pm = mm;
    if (pm != nullptr) {
      point = pm->prior.nominal;
      source = NominalSource::kLastFix;
    }
  }
  double radius = cfg_.body_nominal_radius_m;
  if (!held && cfg_.nominal_from_bearings) {
    if (const auto ax = bearing_axis(m, sp)) {
      point = ax->point;
      radius = ax->radius;
    }
  }
  vision::PositionInterval axis = sp.region;
  axis.near = Eigen::Vector3d(point.x(), point.y(), std::min(cfg_.workspace.z_min_m, point.z()));
  axis.far = point;
  axis.nominal = point;
  axis.radius = radius;
  axis.near_radius = -1.0;
  if (auto dn = min_distance(axis, pose_)) {
    nominal = *dn;
    have = true;
  }
  if (!held && cfg_.nominal_from_blob) {
    const auto n0 = nearest_body_distance(0, m.index0, point, radius);
    const auto n1 = nearest_body_distance(1, m.index1, point, radius);
    if (n0 || n1) {
      nominal.lower_m = std::min(n0.value_or(kInf), n1.value_or(kInf));
      have = true;
    }
  }
  return have;
}

double PersonChain::stature_radius(double h) const noexcept {
  // valid() does not order min_top_height_m against z_max_m: clamp's bounds are ordered here.
  const double hi = cfg_.workspace.z_max_m;
  const double stature = std::clamp(h, std::min(cfg_.min_top_height_m, hi), hi);
  return std::min(cfg_.nominal_radius_per_stature * stature, cfg_.body_radius_m);
}

// Nominal distance of a body whose axis passes through the stereo point X: every foreground pixel of the
// candidate's blob (every 2nd row and column) is put on the body by its ray, where it enters a cylinder of the
// typical body radius around the vertical through X (or, for a ray that passes it, e.g. a limb, where it comes
// closest to the axis, if within the limb reach); the nearest such point to the robot is the body's nearest
// point. Catches arms and legs toward the robot that the head top's column misses. No value when the blob has no
// usable pixel (held tracks: no blob this frame).
std::optional<double> PersonChain::nearest_body_distance(std::size_t c, std::size_t k, const Eigen::Vector3d& X,
                                                         double body_radius) const noexcept {
  const Eigen::Vector3d o = rig_.cameras[c].T_robot_camera.translation();
  const Eigen::Vector2d axis(X.x(), X.y());
  const double rb = body_radius;
  constexpr double kLimbReach = 0.8;  // an arm's reach from the body axis: farther pixels are not this body
  double best = kInf;
  (void)for_each_blob_ray(c, k, [&](const Eigen::Vector3d& d) {
    const Eigen::Vector2d dxy = d.head<2>();
    const double a = dxy.squaredNorm();
    if (a < 1e-12) return;
    const Eigen::Vector2d w = o.head<2>() - axis;
    const double bq = w.dot(dxy);
    const double disc = bq * bq - a * (w.squaredNorm() - rb * rb);
    const double t = disc >= 0.0 ? (-bq - std::sqrt(disc)) / a : -bq / a;  // enters the cylinder, or passes closest
    if (!(t > 0.0)) return;
    const Eigen::Vector3d P = o + t * d;
    if ((P.head<2>() - axis).norm() > kLimbReach || P.z() < cfg_.workspace.z_min_m || P.z() > cfg_.workspace.z_max_m)
      return;
    best = std::min(best, point_robot_distance(P, pose_));
  });
  if (!std::isfinite(best)) return std::nullopt;
  return best;
}

PersonChain::TrackMemory* PersonChain::memory_for(std::size_t c, std::uint32_t id, bool create) noexcept {
  TrackMemory* free_slot = nullptr;
  for (auto& m : memory_[c]) {
    if (m.used && m.id == id) return &m;
    if (!m.used && free_slot == nullptr) free_slot = &m;
  }
  if (!create || free_slot == nullptr) return nullptr;
  *free_slot = TrackMemory{};
  free_slot->used = true;
  free_slot->id = id;
  return free_slot;
}

void PersonChain::build_candidates(std::size_t c) noexcept {
  auto& cands = candidates_[c];
  auto& tracks_of = candidate_track_[c];
  auto& at_blind_of = candidate_at_blind_[c];
  cands.clear();
  tracks_of.clear();
  at_blind_of.clear();
  for (auto& m : memory_[c]) m.alive = false;
  const auto& tracks = perception_[c].tracks();
  const auto& blobs = perception_[c].blobs();
  const auto& kp = rig_.cameras[c].model.params();
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    const vision::Track& tr = tracks[i];
    if (!tr.confirmed || tr.artefact) continue;
    TrackMemory* mem = memory_for(c, tr.id, true);
    if (mem != nullptr) mem->alive = true;
    vision::MatchCandidate cand;
    cand.id = static_cast<int>(tr.id);
    cand.noise = cfg_.pixel_noise;
    Eigen::Vector2d px;
    bool have = false;
    if (tr.support == vision::TrackSupport::kDetected && tr.blob >= 0 &&
        static_cast<std::size_t>(tr.blob) < blobs.size()) {
      have = scan_extreme(c, blobs[static_cast<std::size_t>(tr.blob)].box, px);
      if (have && mem != nullptr) {
        mem->px = px;
        mem->centroid = tr.centroid;
        mem->has_px = true;
      }
    }
    if (!have && mem != nullptr && mem->has_px) {
      // Held (standing still), merged or coasting: the last extreme, moved with the track's box. The track's
      // position comes from its prediction or its hold search, so the pixel bound is widened.
      px = mem->px + Eigen::Vector2d(tr.centroid.x - mem->centroid.x, tr.centroid.y - mem->centroid.y);
      cand.noise.bound_px *= cfg_.coast_bound_factor;
      cand.noise.sigma_px *= cfg_.coast_bound_factor;
      have = true;
    }
    if (!have) {
      // No pixel of it yet: the point of its box nearest the image centre (lower incidence than any of its pixels).
      px = Eigen::Vector2d(
          std::clamp(kp.cx, static_cast<double>(tr.box.x), static_cast<double>(tr.box.x + tr.box.width - 1)),
          std::clamp(kp.cy, static_cast<double>(tr.box.y), static_cast<double>(tr.box.y + tr.box.height - 1)));
      cand.noise.bound_px *= cfg_.coast_bound_factor;
      cand.noise.sigma_px *= cfg_.coast_bound_factor;
    }
    // A moved (held/coasting) pixel or a box point can leave the image circle: pull it toward the image centre
    // (lower incidence: toward the robot, the conservative side) until the point itself has a ray. Testing its
    // rounded pixel instead left points just past the rim, which no camera ray could locate: an unlocated person
    // and invalid evidence (two_crossing, 6.83 s); so did a 64-step limit for a track coasting out through the rim
    // (6.93 s). One that cannot be pulled in stays unlocated (fail closed).
    (void)vision::pull_into_image_circle(rig_.cameras[c].model, px);
    cand.px = px;
    // Feature array, each entry divided by the width the tracker uses for the same feature, so that one unit is
    // "one tracker sigma" in both cameras. Direction (azimuth, incidence) is left out: it differs between the
    // cameras by the parallax, which the epipolar term measures. Angular size depends on the range, which is
    // nearly the same from both cameras (baseline 0.4 m); brightness and chromaticity are the clothes'.
    const vision::PatternFeatures& f = tr.pattern.features;
    const auto& tp = cfg_.perception.tracker;
    std::uint8_t k = 0;
    if (tr.has_pattern) {
      cand.features[k++] = static_cast<float>(static_cast<double>(f.brightness) / tp.sigma_brightness);
      cand.features[k++] = static_cast<float>(static_cast<double>(f.chroma_r) / tp.sigma_chroma);
      cand.features[k++] = static_cast<float>(static_cast<double>(f.chroma_g) / tp.sigma_chroma);
      cand.features[k++] =
          static_cast<float>(std::log(static_cast<double>(std::max(f.width, 1e-4f))) / tp.sigma_log_size);
      cand.features[k++] =
          static_cast<float>(std::log(static_cast<double>(std::max(f.height, 1e-4f))) / tp.sigma_log_size);
    }
    cand.feature_count = k;
    if (!cands.push_back(cand) || !tracks_of.push_back(static_cast<std::uint8_t>(i)) ||
        !at_blind_of.push_back(at_blind(c, cand.px) ? 1 : 0)) {
      overflow_ = true;
      break;
    }
  }
  for (auto& m : memory_[c])
    if (m.used && !m.alive) m = TrackMemory{};
}

// Whether, within the pixel bound (plus the extreme's averaging band) of px, lies a pixel where the detector is
// blind: the robot mask, or a pixel in the image circle the background model has never seen (it cannot show a
// person standing still there). The blob's top may then end there, not at the person's head.
bool PersonChain::at_blind(std::size_t c, const Eigen::Vector2d& px) const noexcept {
  const cv::Mat1b& m = masks_[c];
  const bool use_mask = cfg_.use_robot_mask && !m.empty();
  const cv::Mat1b& st = perception_[c].background().state_image();
  const cv::Mat1b& valid = perception_[c].valid_mask();
  const int r = static_cast<int>(std::ceil(cfg_.pixel_noise.bound_px + kExtremeBandPx)) + 1;
  const int cx = static_cast<int>(std::lround(px.x())), cy = static_cast<int>(std::lround(px.y()));
  for (int y = std::max(0, cy - r); y <= std::min(st.rows - 1, cy + r); ++y) {
    const std::uint8_t* mr = use_mask ? m.ptr<std::uint8_t>(y) : nullptr;
    const std::uint8_t* sr = st.ptr<std::uint8_t>(y);
    const std::uint8_t* vr = valid.ptr<std::uint8_t>(y);
    for (int x = std::max(0, cx - r); x <= std::min(st.cols - 1, cx + r); ++x)
      if ((mr != nullptr && mr[x] != 0) || (vr[x] != 0 && sr[x] == 0)) return true;
  }
  return false;
}

// Regions covering a body whose located point lies in `r` (a capsule near-far, radius): vertical columns from the
// floor up to the stretch, radius grown by the body radius. A long stretch (one-camera ray) is cut into pieces of
// at most kColumnStep horizontally, each covered by one column whose radius also covers half its piece, so every
// point below any point of the stretch lies inside a column (conservative; capsule regions cannot hold a plane).
void PersonChain::column_regions(const vision::PositionInterval& r, double body_radius,
                                 std::size_t max_columns) noexcept {
  const Eigen::Vector3d d = r.far - r.near;
  const double lh = d.head<2>().norm();
  const std::size_t n = std::clamp<std::size_t>(static_cast<std::size_t>(std::ceil(lh / kColumnStep)), 1, max_columns);
  const double half = 0.5 * d.norm() / static_cast<double>(n);
  const double z0 = cfg_.workspace.z_min_m;
  for (std::size_t k = 0; k < n; ++k) {
    const double s0 = static_cast<double>(k) / static_cast<double>(n);
    const double s1 = static_cast<double>(k + 1) / static_cast<double>(n);
    const Eigen::Vector3d a = r.near + s0 * d;
    const Eigen::Vector3d b = r.near + s1 * d;
    const Eigen::Vector3d m = 0.5 * (a + b);
    vision::PositionInterval col = r;
    const double top = std::max({a.z(), b.z(), z0});
    col.near = Eigen::Vector3d(m.x(), m.y(), std::min(z0, top));
    col.far = Eigen::Vector3d(m.x(), m.y(), top);
    col.nominal = col.far;
    // A tapered region is widest at the piece's far end (radius_at grows along the stretch).
    col.radius = vision::radius_at(r, s1) + half + body_radius;
    col.near_radius = -1.0;
    if (!regions_.push_back(col)) {
      overflow_ = true;  // a dropped column would leave part of the body out of the bound: fail closed
      return;
    }
  }
}

vision::PositionInterval PersonChain::stride_sphere(const vision::PositionInterval& column) const noexcept {
  vision::PositionInterval s = column;
  s.far = column.near;  // the column's floor end
  s.nominal = column.near;
  s.radius = column.radius - cfg_.body_radius_m + cfg_.stride_reach_m;
  s.near_radius = -1.0;
  return s;
}

void PersonChain::add_region_bounds(Box3& box, bool& first) const noexcept {
  // Each column and its stride sphere (at the column's floor end, at least as wide: it only ever grows the box).
  for (std::size_t i = 0; i < 2 * regions_.size(); ++i) {
    const auto r = i % 2 == 0 ? regions_[i / 2] : stride_sphere(regions_[i / 2]);
    for (const Eigen::Vector3d* p : {&r.near, &r.far}) {
      const Box3 b{p->x() - r.radius, p->y() - r.radius, p->z() - r.radius,
                   p->x() + r.radius, p->y() + r.radius, p->z() + r.radius};
      if (first) {
        box = b;
        first = false;
      } else {
        box.min_x = std::min(box.min_x, b.min_x);
        box.min_y = std::min(box.min_y, b.min_y);
        box.min_z = std::min(box.min_z, b.min_z);
        box.max_x = std::max(box.max_x, b.max_x);
        box.max_y = std::max(box.max_y, b.max_y);
        box.max_z = std::max(box.max_z, b.max_z);
      }
    }
  }
}

void PersonChain::build_explained(std::size_t c) noexcept {
  if (explained_ready_[c]) return;
  // Every track's box, held and unconfirmed ones too: a person the tracker holds may not be foreground any more.
  FixedVector<cv::Rect, vision::Tracker::kMaxTracks> boxes;
  const auto& tracks = perception_[c].tracks();
  for (std::size_t i = 0; i < tracks.size(); ++i)
    if (!boxes.push_back(tracks[i].box)) break;
  const cv::Mat1b no_robot;
  vision::build_view_evidence(perception_[c].foreground(), cfg_.use_robot_mask ? masks_[c] : no_robot, invalid_[c],
                              std::span<const cv::Rect>(boxes.begin(), boxes.size()), explained_[c],
                              explained_integral_[c]);
  explained_ready_[c] = true;
}

// One-camera region of candidate `k` of camera `c`, narrowed by the track's last stereo region if it has one.
bool PersonChain::single_regions(std::size_t c, std::size_t k, MonoTime t, bool& far_clamped) noexcept {
  const vision::MatchCandidate& cand = candidates_[c][k];
  have_single_nominal_ = false;
  const TrackMemory* mem = memory_for(c, static_cast<std::uint32_t>(cand.id), false);
  vision::WorkspaceLimits top = cfg_.workspace;
  // Clamped into the workspace's height range (a configuration with a low ceiling keeps a non-empty stretch).
  top.z_min_m = std::clamp(cfg_.min_top_height_m, top.z_min_m, top.z_min_m + 0.5 * (top.z_max_m - top.z_min_m));
  // The top pixel is a head (>= min_top_height) only for a track that was once a whole person in stereo; a track
  // without a stereo fix may be a fragment (a hand, a leg, half a body behind the arm) whose top is lower, so its
  // stretch goes down to the floor: nearer, never farther than the truth could be.
  if (mem == nullptr || !mem->has_prior) top = cfg_.workspace;
  // Nor is it a head where the arm may hide what is above it (a person reaching past or standing behind the arm),
  // or where the model cannot see a still person above it (pixels it never saw).
  if (candidate_at_blind_[c][k] != 0) top = cfg_.workspace;
  auto ray = vision::single_camera_interval(rig_.cameras[c], static_cast<int>(c), cand.px, cand.noise, top);
  // A ray that never rises to min_top_height (an object's top below the cameras' horizon: not a standing person,
  // or one lying down) gets the whole workspace down to the floor: still bounded, never dropped.
  if (!ray)
    ray = vision::single_camera_interval(rig_.cameras[c], static_cast<int>(c), cand.px, cand.noise, cfg_.workspace);
  if (!ray) return false;
  vision::PositionInterval region = *ray;
  have_single_nominal_ = false;
  if (mem != nullptr && mem->has_prior) {
    const double dt = std::max(0.0, static_cast<double>((t - mem->prior_t).count()) * 1e-9);
    if (auto nr = vision::narrow_by_prior(region, mem->prior, cfg_.max_person_speed_mps * dt)) region = *nr;
  }
  far_clamped = far_clamped || region.far_clamped;
  // Negative evidence: the other camera, detecting validly, saw nobody where it could see. What it could not see
  // (hidden by the robot, outside its view, or where it does see something) stays in the region.
  const std::size_t o = 1 - c;
  std::array<vision::PositionInterval, 2> pieces;
  std::size_t n = 0;
  if (cfg_.carve_single_camera && view_usable_[o]) {
    build_explained(o);
    vision::CarveParams cp;
    cp.body_radius_m = cfg_.body_radius_m;
    cp.bound_px = cfg_.pixel_noise.bound_px;
    n = vision::carve_by_other_view(region, rig_.cameras[o], explained_integral_[o], cp, pieces);
  }
  if (n == 0) {
    // Not carved, or the other view rules out the whole stretch (a contradiction: keep all of it).
    pieces[0] = region;
    n = 1;
  }
  for (std::size_t i = 0; i < n; ++i) column_regions(pieces[i], cfg_.body_radius_m, kMaxColumns);
  // Nominal (never the bound: the regions above are): a point on the kept stretch of the ray.
  //  - fixed height: the track's own stereo fixes measured its top pixel's height; the person keeps it while
  //    walking (the head top's height changes by a few cm between 3 m and 0.8 m), so the ray at that height gives
  //    the range wherever the person walks, unlike the last stereo point, which goes stale as the person moves.
  //  - last fix: fixes without a usable height: the ray point nearest the last stereo point.
  //  - prior (only with ChainConfig::nominal_prior): never fixed: the ray at prior_top_height_m.
  // The point is the kept stretch's point nearest to the target, so it always lies inside the bound's region.
  // Its body radius is the stereo nominal's: nominal_radius_per_stature times the height (where there is one).
  single_nominal_source_ = NominalSource::kNearEnd;
  single_nominal_height_ = 0.0;
  bool have_target = false;
  Eigen::Vector3d target(0, 0, 0);
  double h = 0.0;
  NominalSource src = NominalSource::kNearEnd;
  if (mem != nullptr && mem->height_n > 0) {
    std::array<float, 8> hs = mem->heights;
    const auto n_h = static_cast<std::ptrdiff_t>(mem->height_n);
    std::nth_element(hs.begin(), hs.begin() + n_h / 2, hs.begin() + n_h);
    h = static_cast<double>(hs[static_cast<std::size_t>(n_h / 2)]);
    src = NominalSource::kFixedHeight;
  } else if (cfg_.nominal_prior && (mem == nullptr || !mem->has_prior)) {
    h = cfg_.prior_top_height_m;
    src = NominalSource::kPrior;
  }
  if (src != NominalSource::kNearEnd) {
    // The ray rises through the height only where it points up; a ray at or below the horizon has no such point.
    if (const auto pr = vision::pixel_ray(rig_.cameras[c], cand.px); pr && pr->dir.z() > 1e-6) {
      const double tr = (h - pr->origin.z()) / pr->dir.z();
      if (tr > 0.0) {
        target = pr->origin + tr * pr->dir;
        have_target = true;
      }
    }
  }
  if (!have_target && mem != nullptr && mem->has_prior) {
    target = mem->prior.nominal;
    src = NominalSource::kLastFix;
    have_target = true;
  }
  if (have_target) {
    Eigen::Vector3d best = pieces[0].near;
    double best_d = kInf;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d ab = pieces[i].far - pieces[i].near;
      const double l2 = ab.squaredNorm();
      const double s = l2 > 0.0 ? std::clamp((target - pieces[i].near).dot(ab) / l2, 0.0, 1.0) : 0.0;
      const Eigen::Vector3d p = pieces[i].near + s * ab;
      const double dd = (p - target).norm();
      if (dd < best_d) {
        best_d = dd;
        best = p;
      }
    }
    vision::PositionInterval axis = region;
    axis.source = vision::PositionSource::kStereo;  // a point estimate: min_distance keeps its nominal
    axis.near = Eigen::Vector3d(best.x(), best.y(), std::min(cfg_.workspace.z_min_m, best.z()));
    axis.far = best;
    axis.nominal = best;
    axis.radius = src == NominalSource::kLastFix ? cfg_.body_nominal_radius_m : stature_radius(h);
    axis.near_radius = -1.0;
    if (auto dn = min_distance(axis, pose_)) {
      single_nominal_ = *dn;
      have_single_nominal_ = true;
      single_nominal_source_ = src;
      single_nominal_height_ = src == NominalSource::kLastFix ? 0.0 : h;
    }
  }
  return true;
}

void PersonChain::remember_height(std::size_t c, int id, double z) noexcept {
  TrackMemory* mem = memory_for(c, static_cast<std::uint32_t>(id), true);
  if (mem == nullptr) return;
  mem->heights[mem->height_next] = static_cast<float>(z);
  mem->height_next = static_cast<std::uint8_t>((mem->height_next + 1) % mem->heights.size());
  mem->height_n = static_cast<std::uint8_t>(std::min<std::size_t>(mem->height_n + 1u, mem->heights.size()));
}

void PersonChain::remember_prior(std::size_t c, int id, const vision::PositionInterval& region, MonoTime t) noexcept {
  TrackMemory* mem = memory_for(c, static_cast<std::uint32_t>(id), true);
  if (mem == nullptr) return;
  mem->has_prior = true;
  mem->prior = region;
  mem->prior_t = t;
}

bool PersonChain::emit_person(const std::array<std::int32_t, 2>& track, const std::array<int, 2>& px_index,
                              std::uint8_t cameras, bool ambiguous, const DistanceInterval* nominal_override,
                              const Eigen::Vector3d* point, NominalSource source, double nominal_height) noexcept {
  PersonEstimate est;
  est.track = track;
  est.ambiguous = ambiguous;
  est.input.track_id = track[0] >= 0 ? track[0] : 1000 + track[1];
  est.input.cameras = cameras;
  for (std::size_t c = 0; c < 2; ++c)
    if (px_index[c] >= 0) {
      const vision::MatchCandidate& cand = candidates_[c][static_cast<std::size_t>(px_index[c])];
      est.px[c] = cand.px;
      // build_candidates widens the bound only for pixels it did not measure in this frame.
      est.held[c] = cand.noise.bound_px > cfg_.pixel_noise.bound_px;
    }
  if (point != nullptr) {
    est.triangulated = true;
    est.point = *point;
  }
  auto d = min_distance(std::span<const vision::PositionInterval>(regions_.begin(), regions_.size()), pose_);
  if (!d) {
    // No usable region: the person is somewhere, position unknown: counts as touching the robot.
    est.input.distance_lo_m = 0.0;
    est.input.distance_hi_m = kInf;
    est.input.has_position = false;
    est.distance = DistanceInterval{};
    est.distance.upper_m = kInf;
    unlocated_ = true;
  } else {
    est.distance = *d;
    // A stride's foot at the floor (ChainConfig::stride_reach_m): a sphere on the floor under each column, as wide
    // as the column's uncertainty plus the reach. Only the lower side: the upper end (and the nominal, already
    // above the columns' lower end) stays the columns'.
    for (std::size_t i = 0; i < regions_.size(); ++i) {
      if (auto ds = min_distance(stride_sphere(regions_[i]), pose_); ds && ds->lower_m < est.distance.lower_m) {
        est.distance.lower_m = ds->lower_m;
        est.distance.nearest_part = ds->nearest_part;
        est.distance.robot_point = ds->robot_point;
        est.distance.person_point = ds->person_point;
      }
    }
    // The columns are alternatives (the located point lies in one of them: a ray's or a stereo region's stretch),
    // so the person is no farther than the farthest column's upper end, not the nearest one's, which
    // min_distance(span) gives (it treats regions as body parts that are all occupied). Only the upper (and the
    // nominal clamped below it) changes; lower_m, the bound the monitor uses, is the minimum over the columns.
    double upper = d->upper_m;
    for (std::size_t i = 0; i < regions_.size(); ++i)
      if (auto di = min_distance(regions_[i], pose_)) upper = std::max(upper, di->upper_m);
    est.distance.upper_m = upper;
    // The override moves the nominal only, inside [lower, upper]: lower_m (the monitor's distance_lo_m) is the
    // regions' bound whatever the nominal's source.
    if (nominal_override != nullptr) {
      est.distance.nominal_m = std::clamp(nominal_override->lower_m, est.distance.lower_m, est.distance.upper_m);
      est.nominal_source = source;
      est.nominal_height_m = nominal_height;
    }
    est.input.distance_lo_m = est.distance.lower_m;
    est.input.distance_hi_m = est.distance.upper_m;
    bool first = true;
    add_region_bounds(est.input.position, first);
    est.input.has_position = !first;
  }
  if (!result_.persons.push_back(est)) {
    result_.persons_overflow = true;
    return false;
  }
  return true;
}

Expected<void, ChainErrc> PersonChain::process(const cv::Mat& bgr0, MonoTime t0, const cv::Mat& bgr1, MonoTime t1,
                                               const std::array<double, kArmJoints>& joints_rad) {
  clear_result();
  const std::array<const cv::Mat*, 2> frames{&bgr0, &bgr1};
  const std::array<MonoTime, 2> times{t0, t1};
  for (std::size_t c = 0; c < 2; ++c) {
    const auto& m = rig_.cameras[c].model;
    if (frames[c]->type() != CV_8UC3 || frames[c]->cols != m.width() || frames[c]->rows != m.height())
      return unexpected(ChainErrc::kBadFrame);
    if (have_time_[c] && !(times[c] > last_t_[c])) return unexpected(ChainErrc::kTimeNotIncreasing);
  }
  auto pose = robot_.pose(joints_rad);
  if (!pose) return unexpected(ChainErrc::kBadJoints);
  pose_ = *pose;
  result_.t = std::min(t0, t1);

  overflow_ = false;
  unlocated_ = false;
  bool detection_valid = true;
  for (std::size_t c = 0; c < 2; ++c) {
    if (cfg_.use_robot_mask) {
      // The arm at this pair's pose and at the previous pair's: the background model compares with the previous
      // frame (frame differencing in phase 1), so the background the arm uncovered since then changes too.
      auto st = mask_renderers_[c].render(pose_, cfg_.robot_mask, masks_[c]);
      if (!st || st->camera_inside) {
        clear_result();
        return unexpected(ChainErrc::kBadCalibration);
      }
      if (cfg_.mask_previous_pose && have_prev_pose_) {
        auto sp = mask_renderers_[c].render(prev_pose_, cfg_.robot_mask, mask_scratch_[c]);
        if (sp) cv::bitwise_or(masks_[c], mask_scratch_[c], masks_[c]);
      }
    }
    auto h = vision::compute_image_health(*frames[c], perception_[c].valid_mask(), cfg_.health);
    if (h) {
      result_.health[c] = *h;
      result_.health_ok[c] = true;
    }
    have_time_[c] = true;
    last_t_[c] = times[c];
    const cv::Mat1b empty;
    auto step = perception_[c].process(*frames[c], times[c], cfg_.use_robot_mask ? masks_[c] : empty);
    if (!step) {
      last_perception_error_ = step.error();
      clear_result();
      return unexpected(ChainErrc::kPerception);
    }
    result_.perception[c] = *step;
    result_.processed_ok[c] = true;
    detection_valid = detection_valid && step->detection_valid;
    if (step->track_overflow > 0) overflow_ = true;
    // Rebuild after a global change: phase 1 again (phase 1 at start is the start-up, not a rebuild; a return to
    // the model from before the change is phase 2 at once). The step's phase is the one that classified the
    // frame, i.e. the phase before the change on a change frame (session 10: testing it first cleared every
    // rebuild on its first frame, and no rebuild was ever reported).
    if (step->background.global_change && !step->background.returned_to_previous) {
      rebuild_active_[c] = true;
      rebuild_since_[c] = times[c];
    } else if (step->background.phase == vision::BackgroundPhase::kDetecting || step->background.returned_to_previous) {
      rebuild_active_[c] = false;
    }
    if (rebuild_active_[c]) {
      result_.background_rebuild = true;
      result_.rebuild_duration = std::max(result_.rebuild_duration, times[c] - rebuild_since_[c]);
    }
    build_candidates(c);
    explained_ready_[c] = false;
    view_usable_[c] = step->detection_valid && result_.health_ok[c] && !rebuild_active_[c];
  }
  prev_pose_ = pose_;
  have_prev_pose_ = true;

  const RobotRange range(pose_);
  auto mr =
      vision::match_stereo(rig_, std::span<const vision::MatchCandidate>(candidates_[0].begin(), candidates_[0].size()),
                           std::span<const vision::MatchCandidate>(candidates_[1].begin(), candidates_[1].size()),
                           cfg_.match, range, match_);
  if (!mr) {
    clear_result();
    return unexpected(ChainErrc::kTooManyPersons);
  }

  const MonoTime t = result_.t;
  for (std::size_t i = 0; i < match_.matches.size(); ++i) {
    const vision::StereoMatch& m = match_.matches[i];
    const vision::MatchCandidate& a = candidates_[0][m.index0];
    const vision::MatchCandidate& b = candidates_[1][m.index1];
    regions_.clear();
    bool stereo_ok = false;
    DistanceInterval nominal{};
    bool have_nominal = false;
    NominalSource source = NominalSource::kStereo;
    double nominal_height = 0.0;
    Eigen::Vector3d stereo_point(0, 0, 0);
    if (!m.parallel) {
      auto sp = vision::triangulate(rig_, {a.px, b.px}, {a.noise, b.noise}, cfg_.match.triangulation);
      if (sp && finite(sp->point)) {
        stereo_ok = true;
        stereo_point = sp->point;
        // The located point is a body point: never above the workspace's top (the far end of a long-range region
        // otherwise runs metres up into the air, with the width it has there).
        vision::PositionInterval located = sp->region;
        // A region with no point at a person's heights is not one body point seen twice: a wrong pair.
        const bool implausible = !reaches_heights(located, cfg_.workspace.z_min_m, cfg_.workspace.z_max_m);
        (void)vision::clip_to_heights(located, cfg_.workspace.z_min_m, cfg_.workspace.z_max_m);
        column_regions(located, cfg_.body_radius_m, kMaxStereoColumns);
        // Where the arm may hide the top in either camera (or the model is blind above it), the two top pixels can be
        // different body points (the arm cuts the person at different heights in the two views): their rays meet
        // somewhere, often far behind the person, and the pair's region is no bound (session 15: a person 0.3 m
        // from the arm, the pair's lower bound 1.7 m). Both cameras' one-camera bounds join it; such a pair
        // teaches no prior and no height.
        const bool unsure =
            implausible || candidate_at_blind_[0][m.index0] != 0 || candidate_at_blind_[1][m.index1] != 0;
        // A pixel carried from an earlier frame (held, merged or coasting track) is the old extreme moved by that
        // camera's box shift; the two cameras' shifts disagree, so the pair's point is poor (its region, with the
        // widened pixel bound, stays the bound). The nominal then comes from the track's last stereo point of
        // measured pixels, and only measured pairs become a prior.
        const bool held0 = a.noise.bound_px > cfg_.pixel_noise.bound_px;
        const bool held1 = b.noise.bound_px > cfg_.pixel_noise.bound_px;
        const bool held = held0 || held1;
        // One pixel measured, the other carried (that camera lost the person, e.g. behind the arm): the pair's
        // region rests on a prediction, which is no bound once the person has moved (present_at_start 27.4 s: a
        // held pixel on the arm paired with the live track gave a lower bound 0.43 m above the truth). The measured
        // camera's one-camera bound is added, so the lower bound never rests on the carried pixel alone. (Both
        // carried: a person standing still in both views keeps the pair's estimate.)
        if (unsure) {
          bool clamped = false;
          (void)single_regions(0, m.index0, t, clamped);
          (void)single_regions(1, m.index1, t, clamped);
        } else if (held0 != held1) {
          bool clamped = false;
          (void)single_regions(held0 ? 1 : 0, held0 ? m.index1 : m.index0, t, clamped);
          // The measured camera's ray at its track's learnt height follows the person; the last stereo point
          // does not (covered_camera: a person walking on while camera 0 is covered, last fix +0.12 m).
          if (have_single_nominal_ && single_nominal_source_ == NominalSource::kFixedHeight) {
            nominal = single_nominal_;
            have_nominal = true;
            source = single_nominal_source_;
            nominal_height = single_nominal_height_;
          }
        }
        if (!have_nominal) have_nominal = axis_nominal(m, *sp, held, nominal, source);
        if (!held && !unsure) {
          remember_prior(0, a.id, located, t);
          remember_prior(1, b.id, located, t);
          // The top pixel's height, for the one-camera nominal: only from an unambiguous pair whose point is at a
          // head's height (a ghost pair or a fragment's fix would teach the track a wrong height).
          const double z = sp->point.z();
          const double z_lo = std::clamp(cfg_.min_top_height_m, cfg_.workspace.z_min_m, cfg_.workspace.z_max_m);
          if (!m.ambiguous && z >= z_lo && z <= cfg_.workspace.z_max_m) {
            remember_height(0, a.id, z);
            remember_height(1, b.id, z);
          }
        }
      }
    }
    if (!stereo_ok) {
      // Parallel rays or a failed triangulation: both one-camera bounds; the person's distance is the minimum.
      // Nominal: the nearer of the two cameras' one-camera nominals.
      bool clamped = false;
      const bool ok0 = single_regions(0, m.index0, t, clamped);
      if (ok0 && have_single_nominal_) {
        nominal = single_nominal_;
        have_nominal = true;
        source = single_nominal_source_;
        nominal_height = single_nominal_height_;
      }
      const bool ok1 = single_regions(1, m.index1, t, clamped);
      if (ok1 && have_single_nominal_ && (!have_nominal || single_nominal_.lower_m < nominal.lower_m)) {
        nominal = single_nominal_;
        have_nominal = true;
        source = single_nominal_source_;
        nominal_height = single_nominal_height_;
      }
      if (!ok0 && !ok1) regions_.clear();
    }
    if (!emit_person({a.id, b.id}, {m.index0, m.index1}, 2, m.ambiguous, have_nominal ? &nominal : nullptr,
                     stereo_ok ? &stereo_point : nullptr, source, nominal_height))
      break;
    if (stereo_ok)
      ++result_.stereo_matched;
    else
      ++result_.single_camera;
  }
  for (std::size_t c = 0; c < 2; ++c) {
    const auto& unmatched = c == 0 ? match_.unmatched0 : match_.unmatched1;
    for (std::size_t i = 0; i < unmatched.size(); ++i) {
      const std::size_t k = unmatched[i];
      regions_.clear();
      bool clamped = false;
      if (!single_regions(c, k, t, clamped)) regions_.clear();
      const int id = candidates_[c][k].id;
      const std::array<std::int32_t, 2> track =
          c == 0 ? std::array<std::int32_t, 2>{id, -1} : std::array<std::int32_t, 2>{-1, id};
      const std::array<int, 2> pxi =
          c == 0 ? std::array<int, 2>{static_cast<int>(k), -1} : std::array<int, 2>{-1, static_cast<int>(k)};
      if (!emit_person(track, pxi, 1, false, have_single_nominal_ ? &single_nominal_ : nullptr, nullptr,
                       single_nominal_source_, single_nominal_height_))
        break;
      ++result_.single_camera;
    }
  }
  result_.persons_overflow = result_.persons_overflow || overflow_;
  result_.evidence_valid =
      result_.processed_ok[0] && result_.processed_ok[1] && detection_valid && !unlocated_ && !result_.persons_overflow;
  return {};
}

void fill_monitor_inputs(const ChainResult& r, const std::array<MonoTime, 2>& captured_at, MonitorInputs& in) noexcept {
  for (std::size_t c = 0; c < kCameraCount; ++c) {
    in.cameras[c].processed_ok = r.processed_ok[c];
    in.cameras[c].health_ok = r.health_ok[c];
    in.cameras[c].health = r.health[c];
  }
  in.evidence_valid = r.evidence_valid;
  in.pair_captured_at = captured_at;
  in.persons.clear();
  for (std::size_t i = 0; i < r.persons.size(); ++i)
    if (!in.persons.push_back(r.persons[i].input)) {
      in.persons_overflow = true;
      break;
    }
  in.persons_overflow = r.persons_overflow || in.persons.size() < r.persons.size();
  in.background_rebuild = r.background_rebuild;
  in.rebuild_duration = r.rebuild_duration;
}

}  // namespace safetyd::safety

#include "vision/perception.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <opencv2/core/hal/intrin.hpp>

#include "vision/image_circle.hpp"

namespace safetyd::vision {

const char* to_string(PerceptionError e) noexcept {
  switch (e) {
    case PerceptionError::kBadParams:
      return "perception: parameter out of range";
    case PerceptionError::kBadCamera:
      return "perception: invalid camera model";
    case PerceptionError::kBadFrame:
      return "perception: frame is not 8-bit BGR of the camera's size";
    case PerceptionError::kBadRobotMask:
      return "perception: robot mask is not CV_8UC1 of the camera's size";
    case PerceptionError::kTimeNotIncreasing:
      return "perception: frame timestamps do not increase";
    case PerceptionError::kTooManyRuns:
      return "perception: foreground is noise (too many runs)";
    case PerceptionError::kTooManyComponents:
      return "perception: too many connected components";
    case PerceptionError::kTooManyBlobs:
      return "perception: too many blobs";
  }
  return "perception: unknown error";
}

bool PerceptionParams::valid() const noexcept {
  return background.valid() && blobs.valid() && pattern.valid() && tracker.valid() &&
         std::isfinite(appearance_settle_s) && appearance_settle_s >= 0.0 && std::isfinite(ghost_edge_ratio) &&
         ghost_edge_ratio >= 0.0 && std::isfinite(relit_min_ncc) && relit_min_ncc >= 0.0 && relit_min_ncc <= 1.0 &&
         std::isfinite(relit_min_gradient) && relit_min_gradient > 0.0;
}

Expected<PerceptionPipeline, PerceptionError> PerceptionPipeline::create(const Kb4CameraD& camera,
                                                                         const PerceptionParams& params) {
  if (camera.validate().has_value()) return unexpected(PerceptionError::kBadCamera);
  return create(camera, params, valid_pixel_mask(camera));
}

Expected<PerceptionPipeline, PerceptionError> PerceptionPipeline::create(const Kb4CameraD& camera,
                                                                         const PerceptionParams& params,
                                                                         const cv::Mat1b& valid_mask) {
  if (camera.validate().has_value()) return unexpected(PerceptionError::kBadCamera);
  if (!params.valid()) return unexpected(PerceptionError::kBadParams);
  const cv::Size size(camera.width(), camera.height());
  if (valid_mask.size() != size || valid_mask.type() != CV_8UC1) return unexpected(PerceptionError::kBadParams);
  auto bg = BackgroundModel::create(params.background, valid_mask);
  auto cleaner = MaskCleaner::create(size);
  auto blobs = BlobExtractor::create(size, params.blobs);
  auto patterns = PatternExtractor::create(camera, params.pattern);
  auto tracker = Tracker::create(params.tracker);
  if (!bg || !cleaner || !blobs || !tracker) return unexpected(PerceptionError::kBadParams);
  if (!patterns) return unexpected(PerceptionError::kBadCamera);
  PerceptionPipeline p(std::move(bg).value(), std::move(cleaner).value(), std::move(blobs).value(),
                       std::move(patterns).value(), std::move(tracker).value());
  p.p_ = params;
  p.valid_ = valid_mask.clone();
  p.raw_ = cv::Mat1b(size, static_cast<std::uint8_t>(0));
  p.final_ = cv::Mat1b(size, static_cast<std::uint8_t>(0));
  p.no_update_ = cv::Mat1b(size, static_cast<std::uint8_t>(0));
  p.scratch_ = cv::Mat1b(size, static_cast<std::uint8_t>(0));
  p.robot_fg_ = cv::Mat1b(size, static_cast<std::uint8_t>(0));
  p.prev_final_ = cv::Mat1b(size, static_cast<std::uint8_t>(0));
  return p;
}

void PerceptionPipeline::reset() noexcept {
  bg_.reset();
  tracker_.clear();
  have_previous_ = false;
  had_global_change_ = false;
}

Expected<void, PerceptionError> PerceptionPipeline::set_reference(const cv::Mat& mean_bgr, const cv::Mat& sigma_bgr,
                                                                  const cv::Mat1b& known) {
  const auto r = bg_.set_reference(mean_bgr, sigma_bgr, known);
  if (!r)
    return unexpected(r.error() == BackgroundError::kBadMask ? PerceptionError::kBadParams
                                                             : PerceptionError::kBadFrame);
  tracker_.clear();
  have_previous_ = false;
  had_global_change_ = false;
  return {};
}

namespace {
inline double seconds(Duration d) noexcept { return static_cast<double>(d.count()) * 1e-9; }

// Sum of the three channels of pixel x of a BGR row (3x its grey level).
inline int grey3(const std::uint8_t* row, int x) noexcept {
  const std::uint8_t* p = row + 3 * x;
  return p[0] + p[1] + p[2];
}
inline int grey_at(const cv::Mat& bgr, int y, int x) noexcept { return grey3(bgr.ptr<std::uint8_t>(y), x); }
}  // namespace

// A ghost: the outline of the blob is an edge of the model (where an object used to be) but not of the image.
bool PerceptionPipeline::is_ghost(std::size_t i, const cv::Mat& bgr) const noexcept {
  const cv::Rect box = blobs_.full_box(i);
  const cv::Mat& model = bg_.mean_image();
  const int w = bgr.cols, h = bgr.rows;
  double edge_image = 0, edge_model = 0;
  int outline = 0;
  // Outline pixels in the image's interior only (the central differences need both neighbours).
  for (int y = std::max(box.y, 1); y < std::min(box.y + box.height, h - 1); ++y) {
    const std::uint8_t* m = scratch_.ptr<std::uint8_t>(y);
    const std::uint8_t* mu = scratch_.ptr<std::uint8_t>(y - 1);
    const std::uint8_t* md = scratch_.ptr<std::uint8_t>(y + 1);
    for (int x = std::max(box.x, 1); x < std::min(box.x + box.width, w - 1); ++x) {
      if (m[x] == 0 || (m[x - 1] != 0 && m[x + 1] != 0 && mu[x] != 0 && md[x] != 0)) continue;
      // Central differences over two pixels tolerate the outline sitting one pixel off the true edge.
      edge_image += std::abs(grey_at(bgr, y, x + 1) - grey_at(bgr, y, x - 1)) +
                    std::abs(grey_at(bgr, y + 1, x) - grey_at(bgr, y - 1, x));
      edge_model += std::abs(grey_at(model, y, x + 1) - grey_at(model, y, x - 1)) +
                    std::abs(grey_at(model, y + 1, x) - grey_at(model, y - 1, x));
      ++outline;
    }
  }
  if (outline < 8) return false;
  return edge_model > p_.ghost_edge_ratio * edge_image && edge_model > 12.0 * outline;
}

// Is blob i the background under another gain? Over its pixels with valid model statistics, correlate the
// central-difference gradients of the frame with those of the model mean (a gain g scales them by g; an offset
// drops out). No mean is removed: a uniform patch has no gradient and so no evidence.
float PerceptionPipeline::structure_ncc(std::size_t i, const cv::Mat& bgr, bool& relit) const noexcept {
  relit = false;
  const Blob& b = blobs_.blobs()[i];
  if (b.robot_area > 0) return 0.f;  // fail closed at the arm
  const cv::Rect box = blobs_.full_box(i);
  const cv::Mat& model = bg_.mean_image();
  const cv::Mat1b& state = bg_.state_image();
  const bool detecting = bg_.phase() == BackgroundPhase::kDetecting;
  const int w = bgr.cols, h = bgr.rows;
  // Integer sums: exact (the double sums they replace were exact too, far below 2^53) and cheaper per pixel.
  std::int64_t sff = 0, smm = 0, sfm = 0;
  int n = 0, total = 0;
  for (int y = std::max(box.y, 1); y < std::min(box.y + box.height, h - 1); ++y) {
    const std::uint8_t* m = scratch_.ptr<std::uint8_t>(y);
    const std::uint8_t* st = state.ptr<std::uint8_t>(y);
    const std::uint8_t* fu = bgr.ptr<std::uint8_t>(y - 1);
    const std::uint8_t* fc = bgr.ptr<std::uint8_t>(y);
    const std::uint8_t* fd = bgr.ptr<std::uint8_t>(y + 1);
    const std::uint8_t* mu = model.ptr<std::uint8_t>(y - 1);
    const std::uint8_t* mc = model.ptr<std::uint8_t>(y);
    const std::uint8_t* md = model.ptr<std::uint8_t>(y + 1);
    for (int x = std::max(box.x, 1); x < std::min(box.x + box.width, w - 1); ++x) {
      if (m[x] == 0) continue;
      ++total;
      // Only where the model has statistics of its own (not still forming, not unseen).
      if (!(st[x] == 2 || (st[x] == 1 && detecting))) continue;
      const int fx = grey3(fc, x + 1) - grey3(fc, x - 1);
      const int fy = grey3(fd, x) - grey3(fu, x);
      const int mx = grey3(mc, x + 1) - grey3(mc, x - 1);
      const int my = grey3(md, x) - grey3(mu, x);
      sff += fx * fx + fy * fy;
      smm += mx * mx + my * my;
      sfm += fx * mx + fy * my;
      ++n;
    }
  }
  // Most of the blob must be judged; grey3 sums three channels (3x the grey level).
  if (n < 16 || 5 * n < 4 * total || sff <= 0 || smm <= 0) return 0.f;
  const double dff = static_cast<double>(sff), dmm = static_cast<double>(smm);
  const auto ncc = static_cast<float>(static_cast<double>(sfm) / std::sqrt(dff * dmm));
  const double g2 = 9.0 * p_.relit_min_gradient * p_.relit_min_gradient * n;
  relit = p_.relit_min_ncc > 0.0 && static_cast<double>(ncc) >= p_.relit_min_ncc && dff >= g2 && dmm >= g2;
  return ncc;
}

void PerceptionPipeline::build_no_update(const cv::Mat1b& robot_mask) noexcept {
  // Where the model must not learn. Soft (128): last frame's final foreground; it yields to pixels that keep
  // toggling (a blinking screen). Hard (255): people's track boxes, which also cover a stopped person's
  // camouflaged parts, and the robot.
  // One pass over the frame (final and robot mask together, 16 pixels at a time), then the track boxes.
  const auto n = static_cast<std::size_t>(final_.cols);
  for (int y = 0; y < final_.rows; ++y) {
    std::uint8_t* d = no_update_.ptr<std::uint8_t>(y);
    const std::uint8_t* fr = final_.ptr<std::uint8_t>(y);
    const std::uint8_t* rr = robot_mask.empty() ? nullptr : robot_mask.ptr<std::uint8_t>(y);
    std::size_t k = 0;
#if CV_SIMD128
    const cv::v_uint8x16 zero = cv::v_setzero_u8(), soft = cv::v_setall_u8(128);
    for (; k + 16 <= n; k += 16) {
      cv::v_uint8x16 v = (cv::v_load(fr + k) != zero) & soft;
      if (rr != nullptr) v = v | (cv::v_load(rr + k) != zero);  // 0xFF where the robot is
      cv::v_store(d + k, v);
    }
#endif
    for (; k < n; ++k) d[k] = (rr != nullptr && rr[k] != 0) ? 255 : (fr[k] != 0 ? 128 : 0);
  }
  const cv::Rect all(0, 0, final_.cols, final_.rows);
  // Around each person's box, pixels the model has never seen (behind the arm when it was made, unknown in the
  // reference) take no first sight: the part of the person the blob misses there (a head beside the arm) would
  // be learnt at once as background. They stay unseen until nobody is tracked beside them.
  for (const Track& tr : tracker_.tracks()) {
    if (tr.artefact) continue;
    const int m = std::clamp(std::max(tr.box.width, tr.box.height) / 2, 8, 64);
    const cv::Rect g = cv::Rect(tr.box.x - m, tr.box.y - m, tr.box.width + 2 * m, tr.box.height + 2 * m) & all;
    for (int y = g.y; y < g.y + g.height; ++y) {
      std::uint8_t* d = no_update_.ptr<std::uint8_t>(y);
      for (int x = g.x; x < g.x + g.width; ++x)
        if (d[x] == 0) d[x] = BackgroundModel::kFirstSightProtect;
    }
  }
  for (const Track& tr : tracker_.tracks()) {
    if (tr.artefact) continue;
    const cv::Rect r = tr.box & all;
    if (!r.empty()) no_update_(r).setTo(255);
  }
}

void PerceptionPipeline::split_robot(const cv::Mat1b& robot_mask, const cv::Rect& box) noexcept {
  // Robot pixels never join a person: a person touching the arm stays a person, the arm stays the robot.
  if (!robot_fg_box_.empty()) robot_fg_(robot_fg_box_).setTo(0);
  robot_fg_box_ = cv::Rect();
  if (robot_mask.empty() || box.empty()) return;
  robot_fg_box_ = box;
  for (int y = box.y; y < box.y + box.height; ++y) {
    std::uint8_t* raw = raw_.ptr<std::uint8_t>(y);
    std::uint8_t* rob = robot_fg_.ptr<std::uint8_t>(y);
    const std::uint8_t* m = robot_mask.ptr<std::uint8_t>(y);
    int x = box.x;
#if CV_SIMD128
    // robot_fg_ is zero inside the box (cleared above), so it can be written whole.
    const cv::v_uint8x16 zero = cv::v_setzero_u8(), half = cv::v_setall_u8(128);
    for (; x + 16 <= box.x + box.width; x += 16) {
      const cv::v_uint8x16 r = cv::v_load(raw + x);
      const cv::v_uint8x16 both = (r != zero) & (cv::v_load(m + x) != zero);
      cv::v_store(raw + x, r & ~both);
      cv::v_store(rob + x, both & half);
    }
#endif
    for (; x < box.x + box.width; ++x) {
      if (raw[x] != 0 && m[x] != 0) {
        raw[x] = 0;
        rob[x] = 128;
      }
    }
  }
}

Expected<PerceptionStep, PerceptionError> PerceptionPipeline::process(const cv::Mat& bgr, MonoTime t,
                                                                      const cv::Mat1b& robot_mask) {
  if (bgr.type() != CV_8UC3 || bgr.size() != valid_.size()) return unexpected(PerceptionError::kBadFrame);
  if (!robot_mask.empty() && (robot_mask.type() != CV_8UC1 || robot_mask.size() != valid_.size()))
    return unexpected(PerceptionError::kBadRobotMask);

  build_no_update(robot_mask);
  // People still tracked keep their statistics through a global change (carried to the new light); pixels the
  // robot hides when the model is (re)built start unseen, so the arm's pose leaves no ghost.
  std::size_t nkeep = 0;
  for (const Track& tr : tracker_.tracks())
    if (tr.confirmed && !tr.artefact && nkeep < keep_.size()) keep_[nkeep++] = tr.box;
  // final_ still holds the previous frame's people: at a global change only they (not their whole boxes) are
  // carried.
  const auto bs = bg_.process(bgr, t, have_previous_ ? no_update_ : cv::Mat1b(), raw_, robot_mask,
                              std::span<const cv::Rect>(keep_.data(), nkeep), have_previous_ ? final_ : cv::Mat1b());
  if (!bs) {
    switch (bs.error()) {
      case BackgroundError::kTimeNotIncreasing:
        return unexpected(PerceptionError::kTimeNotIncreasing);
      case BackgroundError::kBadImageSize:
      case BackgroundError::kBadImageType:
        return unexpected(PerceptionError::kBadFrame);
      default:
        return unexpected(PerceptionError::kBadParams);
    }
  }
  PerceptionStep step;
  step.t = t;
  step.background = *bs;
  step.detection_valid = !bs->first_frame;
  have_previous_ = true;
  if (bs->global_change) {
    had_global_change_ = true;
    last_global_change_ = t;
  }
  const bool appearance_unreliable = had_global_change_ && seconds(t - last_global_change_) <= p_.appearance_settle_s;

  // Morphology and blobs where there is foreground (nothing on a first or rebuild frame).
  split_robot(robot_mask, bs->foreground_box);
  cv::Rect box;
  if (!bs->first_frame && !bs->global_change && bs->foreground_pixels > 0) {
    const auto cleaned = cleaner_.open_close(raw_, bs->foreground_box);
    if (!cleaned) return unexpected(PerceptionError::kBadFrame);
    box = *cleaned;
  } else {
    const auto cleaned = cleaner_.open_close(raw_, cv::Rect());
    if (!cleaned) return unexpected(PerceptionError::kBadFrame);
  }
  const auto ex = blobs_.extract(cleaner_.result(), box, bgr, robot_mask);
  if (!ex) {
    switch (ex.error()) {
      case BlobError::kTooManyRuns:
        return unexpected(PerceptionError::kTooManyRuns);
      case BlobError::kTooManyComponents:
        return unexpected(PerceptionError::kTooManyComponents);
      case BlobError::kTooManyBlobs:
        return unexpected(PerceptionError::kTooManyBlobs);
      default:
        return unexpected(PerceptionError::kBadFrame);
    }
  }
  const auto& blobs = blobs_.blobs();

  // Ghosts (phase 2 only: in phase 1 the model is still forming), then the relit test on the blobs left.
  const bool ghosts = p_.ghost_edge_ratio > 0.0 && bs->phase == BackgroundPhase::kDetecting;
  for (std::size_t i = 0; i < blobs.size(); ++i) {
    if (blobs[i].cls != BlobClass::kPerson || (!ghosts && p_.relit_min_ncc <= 0.0)) continue;
    const cv::Rect fb = blobs_.full_box(i);
    blobs_.render_blob(i, scratch_);
    if (ghosts && is_ghost(i, bgr)) {
      bg_.relearn(bgr, scratch_, fb);
      blobs_.suppress(i);
      ++step.ghosts_relearnt;
    } else if (p_.relit_min_ncc > 0.0) {
      bool relit = false;
      const float ncc = structure_ncc(i, bgr, relit);
      blobs_.set_structure(i, ncc, relit);
    }
    scratch_(fb).setTo(0);
  }

  // Flickering share of each person blob (blinking screens are tracked, but as artefacts).
  const cv::Mat1b& flicker = bg_.flicker_image();
  const auto dyn = static_cast<std::uint8_t>(p_.background.flicker_dynamic);
  const cv::Mat1b& cleaned = cleaner_.result();
  for (std::size_t i = 0; i < blobs.size(); ++i) {
    if (blobs[i].cls != BlobClass::kPerson || blobs[i].suppressed) continue;
    const cv::Rect r = blobs[i].box;
    int n = 0, d = 0;
    for (int y = r.y; y < r.y + r.height; ++y) {
      const std::uint8_t* m = cleaned.ptr<std::uint8_t>(y);
      const std::uint8_t* fl = flicker.ptr<std::uint8_t>(y);
      for (int x = r.x; x < r.x + r.width; ++x) {
        if (m[x] == 0) continue;
        ++n;
        d += fl[x] >= dyn ? 1 : 0;
      }
    }
    blobs_.set_dynamic_share(i, n > 0 ? static_cast<float>(d) / static_cast<float>(n) : 0.f);
  }

  // Keep last frame's person pixels for the flicker counters.
  const cv::Rect prev_box = person_box_;
  if (!prev_final_box_.empty()) prev_final_(prev_final_box_).setTo(0);
  if (!prev_box.empty()) final_(prev_box).copyTo(prev_final_(prev_box));
  prev_final_box_ = prev_box;
  if (!overlay_box_.empty()) final_(overlay_box_).setTo(0);  // last frame's robot overlay
  blobs_.render(final_, robot_mask);
  person_box_ = blobs_.rendered_box();
  bg_.add_toggles(prev_final_, final_, prev_box | person_box_);
  // Robot foreground (128) beside the person blobs.
  overlay_box_ = robot_fg_box_;
  if (!robot_fg_box_.empty()) {
    for (int y = robot_fg_box_.y; y < robot_fg_box_.y + robot_fg_box_.height; ++y) {
      std::uint8_t* o = final_.ptr<std::uint8_t>(y);
      const std::uint8_t* r = robot_fg_.ptr<std::uint8_t>(y);
      int x = robot_fg_box_.x;
      const int x1 = robot_fg_box_.x + robot_fg_box_.width;
#if CV_SIMD128
      for (; x + 16 <= x1; x += 16) {
        const cv::v_uint8x16 rv = cv::v_load(r + x);
        cv::v_store(o + x, cv::v_select(rv != cv::v_setzero_u8(), rv, cv::v_load(o + x)));
      }
#endif
      for (; x < x1; ++x) o[x] = r[x] != 0 ? r[x] : o[x];
    }
  }

  // Patterns for person blobs, only over each blob's region.
  blob_patterns_.clear();
  for (std::size_t i = 0; i < blobs.size(); ++i) {
    BlobPattern* bp = blob_patterns_.emplace_slot();  // capacity equals the blob capacity
    SAFETYD_ENFORCE(bp != nullptr, "blob pattern capacity below blob capacity");
    bp->valid = false;
    const Blob& b = blobs[i];
    if (b.cls != BlobClass::kPerson || b.suppressed) continue;
    const auto view = patterns_.view_for(b.centroid, b.extremes.data(), b.extremes.size());
    if (!view) continue;
    patterns_.sample(bgr, final_, *view, bp->pattern);
    PatternExtractor::set_features(*view, b.mean_bgr, static_cast<float>(b.area), bp->pattern.features);
    bp->valid = true;
    if (b.cls == BlobClass::kPerson) ++step.person_blobs;
  }
  for (const Blob& b : blobs)
    if (b.cls == BlobClass::kRobot) ++step.robot_blobs;

  if (step.detection_valid) {
    const auto ts = tracker_.update(blobs, blob_patterns_, bgr, patterns_, t, appearance_unreliable, bg_.mean_image(),
                                    bg_.threshold_image(), robot_mask);
    if (!ts) return unexpected(PerceptionError::kTimeNotIncreasing);
    step.track_overflow = ts->overflow;
  }
  step.tracks = static_cast<std::uint32_t>(tracker_.tracks().size());
  return step;
}

}  // namespace safetyd::vision

#include "vision/tracker.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace safetyd::vision {

const char* to_string(TrackerError e) noexcept {
  switch (e) {
    case TrackerError::kBadParams: return "tracker: parameter out of range";
    case TrackerError::kBadInput: return "tracker: patterns do not match the blobs";
    case TrackerError::kTimeNotIncreasing: return "tracker: frame timestamps do not increase";
  }
  return "tracker: unknown error";
}

const char* to_string(TrackSupport s) noexcept {
  switch (s) {
    case TrackSupport::kDetected: return "detected";
    case TrackSupport::kMerged: return "merged";
    case TrackSupport::kHeld: return "held";
    case TrackSupport::kCoasting: return "coasting";
  }
  return "unknown";
}

bool TrackerParams::valid() const noexcept {
  const auto pos = [](double v) { return std::isfinite(v) && v > 0.0; };
  return pos(occlusion_timeout_s) && hold_ncc > -1.0 && hold_ncc <= 1.0 && hold_search >= 0 &&
         hold_search <= PatternExtractor::kMaxShift && confirm_hits >= 1 &&
         pos(sigma_position) && pos(sigma_log_size) && pos(sigma_brightness) && pos(sigma_chroma) &&
         pos(ncc_scale) && min_likelihood >= 0.0 && min_likelihood < 1.0 && velocity_gain > 0.0 &&
         velocity_gain <= 1.0 && pos(velocity_decay_s) && group_area_ratio >= 1.0 && merge_cover > 0.0 &&
         artefact_dynamic_share > 0.0 && artefact_dynamic_share <= 1.0 && artefact_max_travel >= 0.0 &&
         merge_cover <= 1.0 && artefact_inherit_cover > 0.0 && artefact_inherit_cover <= 1.0 &&
         absent_share > 0.0 && absent_share <= 1.0;
}

Expected<Tracker, TrackerError> Tracker::create(const TrackerParams& params) {
  if (!params.valid()) return unexpected(TrackerError::kBadParams);
  Tracker t;
  t.p_ = params;
  return t;
}

namespace {

inline double seconds(Duration d) noexcept { return static_cast<double>(d.count()) * 1e-9; }

inline cv::Rect shifted(const cv::Rect& r, const cv::Point2f& by) {
  return {r.x + static_cast<int>(std::lround(by.x)), r.y + static_cast<int>(std::lround(by.y)), r.width, r.height};
}

}  // namespace

// Travelled: moved more than artefact_max_travel of the largest extent it ever had. A blinking object's blobs
// shrink and wander inside its outline while the model learns it; a person who walks leaves their footprint.
// Or ranged over more than that and over twice its current size: a person who walked away and back, or whose
// largest extent came from a merged blob; a flickering fragment jitters within its own size.
bool Tracker::travelled(const Track& tr) const noexcept {
  const double reach = p_.artefact_max_travel * static_cast<double>(tr.extent_px);
  const double size = static_cast<double>(std::max(tr.box.width, tr.box.height));
  return static_cast<double>(tr.travel_px) >= reach ||
         (static_cast<double>(tr.range_px()) >= reach && static_cast<double>(tr.range_px()) >= 2.0 * size);
}

namespace {

inline float diag(const cv::Rect& r) {
  return std::sqrt(static_cast<float>(r.width * r.width + r.height * r.height));
}

}  // namespace

double Tracker::likelihood(const Track& tr, const cv::Point2f& pred, const Blob& b, const BlobPattern& bp,
                           bool appearance_unreliable, float& ncc_out) const noexcept {
  ncc_out = 0.f;
  const PatternFeatures& ft = tr.pattern.features;
  const double scale = std::max(8.0, static_cast<double>(diag(tr.box)));
  const double dx = b.centroid.x - pred.x, dy = b.centroid.y - pred.y;
  double e = (dx * dx + dy * dy) / (p_.sigma_position * p_.sigma_position * scale * scale);
  if (tr.has_pattern && bp.valid) {
    const PatternFeatures& fb = bp.pattern.features;
    const auto lr = [](float a, float c) {
      return std::log(std::max(a, 1e-6f) / std::max(c, 1e-6f));
    };
    const double dw = lr(fb.width, ft.width), dh = lr(fb.height, ft.height);
    e += (dw * dw + dh * dh) / (p_.sigma_log_size * p_.sigma_log_size);
    if (!appearance_unreliable) {
      const double db = fb.brightness - ft.brightness;
      const double dr = fb.chroma_r - ft.chroma_r, dg = fb.chroma_g - ft.chroma_g;
      e += db * db / (p_.sigma_brightness * p_.sigma_brightness);
      e += (dr * dr + dg * dg) / (p_.sigma_chroma * p_.sigma_chroma);
    }
  }
  double l = std::exp(-0.5 * e);
  if (tr.has_pattern && bp.valid) {
    ncc_out = PatternExtractor::ncc(tr.pattern, bp.pattern);
    l *= std::exp(-(1.0 - static_cast<double>(ncc_out)) / p_.ncc_scale);
  } else {
    l *= std::exp(-1.0 / p_.ncc_scale);  // no pixel evidence: as if uncorrelated
  }
  return l;
}

Expected<TrackerStep, TrackerError> Tracker::update(const BlobExtractor::Blobs& blobs, const BlobPatterns& patterns,
                                                    const cv::Mat& bgr, const PatternExtractor& extractor,
                                                    MonoTime t, bool appearance_unreliable,
                                                    const cv::Mat& model_mean, const cv::Mat& model_threshold,
                                                    const cv::Mat1b& robot_mask) {
  if (patterns.size() != blobs.size()) return unexpected(TrackerError::kBadInput);
  if (!robot_mask.empty() && robot_mask.size() != bgr.size()) return unexpected(TrackerError::kBadInput);
  if (started_ && !(t > last_t_)) return unexpected(TrackerError::kTimeNotIncreasing);
  const double dt = started_ ? seconds(t - last_t_) : 0.0;
  started_ = true;
  last_t_ = t;
  TrackerStep step;

  // 1. Predictions.
  std::array<cv::Point2f, kMaxTracks> pred{};
  std::array<cv::Rect, kMaxTracks> pred_box{};
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    Track& tr = tracks_[i];
    const cv::Point2f move = tr.velocity * static_cast<float>(dt);
    pred[i] = tr.centroid + move;
    pred_box[i] = shifted(tr.box, move);
    tr.blob = -1;
  }

  // 2. Candidate pairs (person blobs only; robot blobs are labelled, not tracked), greedy by likelihood.
  struct Pair {
    double l;
    std::uint16_t track, blob;
    float ncc;
  };
  std::array<Pair, kMaxTracks * BlobExtractor::kMaxBlobs> pairs;
  std::size_t npairs = 0;
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    for (std::size_t j = 0; j < blobs.size(); ++j) {
      if (blobs[j].cls != BlobClass::kPerson || blobs[j].suppressed) continue;
      float ncc = 0.f;
      const double l = likelihood(tracks_[i], pred[i], blobs[j], patterns[j], appearance_unreliable, ncc);
      if (l < p_.min_likelihood) continue;
      pairs[npairs++] = Pair{l, static_cast<std::uint16_t>(i), static_cast<std::uint16_t>(j), ncc};
    }
  }
  std::sort(pairs.begin(), pairs.begin() + static_cast<std::ptrdiff_t>(npairs),
            [](const Pair& a, const Pair& b) { return a.l > b.l; });
  std::array<int, BlobExtractor::kMaxBlobs> blob_track{};
  blob_track.fill(-1);
  std::array<float, kMaxTracks> pair_ncc{};
  for (std::size_t k = 0; k < npairs; ++k) {
    const Pair& pr = pairs[k];
    if (tracks_[pr.track].blob >= 0 || blob_track[pr.blob] >= 0) continue;
    tracks_[pr.track].blob = pr.blob;
    blob_track[pr.blob] = pr.track;
    pair_ncc[pr.track] = pr.ncc;
  }

  const float decay = static_cast<float>(std::exp(-dt / p_.velocity_decay_s));
  // Does person blob j cover enough of track i's predicted box to carry it (crossing, partial occlusion)?
  const auto covers = [&](std::size_t j, std::size_t i) {
    const double area = static_cast<double>(pred_box[i].area());
    return area > 0 && blobs[j].cls == BlobClass::kPerson && !blobs[j].suppressed &&
           static_cast<double>((pred_box[i] & blobs[j].box).area()) >= p_.merge_cover * area;
  };
  constexpr std::uint8_t kClaimNone = 0, kClaimPerson = 1, kClaimArtefact = 2;
  std::array<std::uint8_t, BlobExtractor::kMaxBlobs> blob_claim{};
  std::array<std::uint8_t, BlobExtractor::kMaxBlobs> blob_covers{};  // unmatched confirmed tracks it covers
  // Only a group carries an unmatched track: a blob another (non-artefact) track claimed, or a blob nobody claimed
  // that covers the predictions of two or more confirmed tracks (people crossing). A blob nobody claimed that lies
  // on one track's prediction is that object with a changed look (a blinking screen, a light): it starts a track of its
  // own while the old one coasts and expires. Otherwise the unclaimed blob would keep the old track "merged" with a
  // frozen box, area and flicker share for ever, and (as a group) never start the track that could learn it is an
  // artefact: a false track that never expires (empty_room, issue 5).
  const auto covered_by_blob = [&](std::size_t i) {
    for (std::size_t j = 0; j < blobs.size(); ++j)
      if ((blob_claim[j] == kClaimPerson || (blob_claim[j] == kClaimNone && blob_covers[j] >= 2)) && covers(j, i))
        return true;
    return false;
  };
  // An unmatched track that never travelled and whose predicted box lies (almost) inside a blob claimed by an
  // artefact track is the same blinking object seen before its flicker was known (the old track was born on the
  // screen's first toggle): it becomes an artefact too, so it is neither held by its pattern nor protected, and
  // expires. A person is not inside a flicker-dominated blob: their own pixels do not toggle.
  const auto inside_artefact = [&](std::size_t i) {
    const Track& tr = tracks_[i];
    if (travelled(tr)) return false;
    const double area = static_cast<double>(pred_box[i].area());
    if (!(area > 0)) return false;
    for (std::size_t j = 0; j < blobs.size(); ++j) {
      if (blob_claim[j] != kClaimArtefact) continue;
      if (static_cast<double>((pred_box[i] & blobs[j].box).area()) >= p_.artefact_inherit_cover * area) return true;
    }
    return false;
  };

  // 3. Update matched tracks; a blob that swallowed another confirmed track's prediction is a group: its
  //    members follow their predictions and keep their patterns until they separate again.
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    Track& tr = tracks_[i];
    if (tr.blob < 0) continue;
    const Blob& b = blobs[static_cast<std::size_t>(tr.blob)];
    bool group = false;
    if (static_cast<double>(b.area) > p_.group_area_ratio * static_cast<double>(tr.area)) {
      for (std::size_t o = 0; o < tracks_.size(); ++o) {
        // An artefact (a screen the person walks past) does not make the person's blob a group.
        if (o == i || !tracks_[o].confirmed || tracks_[o].artefact || tracks_[o].blob >= 0) continue;
        if (static_cast<double>((pred_box[o] & b.box).area()) >= p_.merge_cover * pred_box[o].area()) group = true;
      }
    }
    tr.last_supported = t;
    tr.last_detected = t;
    tr.match_ncc = pair_ncc[i];
    if (group && tr.confirmed) {
      tr.support = TrackSupport::kMerged;
      tr.centroid = pred[i];
      tr.box = pred_box[i];
      tr.velocity *= decay;
      continue;
    }
    tr.support = TrackSupport::kDetected;
    if (dt > 0) {
      const cv::Point2f v = (b.centroid - tr.centroid) * static_cast<float>(1.0 / dt);
      const auto g = static_cast<float>(p_.velocity_gain);
      tr.velocity = g * v + (1.f - g) * tr.velocity;
    }
    tr.centroid = b.centroid;
    tr.box = b.box;
    tr.area = static_cast<float>(b.area);
    tr.dynamic_share = b.dynamic_share;
    tr.relit = b.relit;
    const cv::Point2f d = tr.centroid - tr.origin;
    tr.travel_px = std::max(tr.travel_px, std::sqrt(d.dot(d)));
    tr.range_lo = cv::Point2f(std::min(tr.range_lo.x, tr.centroid.x), std::min(tr.range_lo.y, tr.centroid.y));
    tr.range_hi = cv::Point2f(std::max(tr.range_hi.x, tr.centroid.x), std::max(tr.range_hi.y, tr.centroid.y));
    // A blinking screen flickers (or is relit) in place; a person who paced over the same pixels has travelled.
    tr.extent_px = std::max(tr.extent_px, static_cast<float>(std::max(b.box.width, b.box.height)));
    tr.artefact = (static_cast<double>(b.dynamic_share) >= p_.artefact_dynamic_share || b.relit) && !travelled(tr);
    const BlobPattern& bp = patterns[static_cast<std::size_t>(tr.blob)];
    if (bp.valid) {
      tr.pattern = bp.pattern;
      tr.has_pattern = true;
    }
    ++tr.hits;
    if (static_cast<int>(tr.hits) >= p_.confirm_hits) tr.confirmed = true;
  }

  // Who claimed each blob (taken before step 4 reorders the tracks; unmatched tracks claim none).
  for (std::size_t j = 0; j < blobs.size(); ++j)
    blob_claim[j] = blob_track[j] < 0 ? kClaimNone
                    : tracks_[static_cast<std::size_t>(blob_track[j])].artefact ? kClaimArtefact
                                                                                : kClaimPerson;
  for (std::size_t j = 0; j < blobs.size(); ++j)
    for (std::size_t i = 0; i < tracks_.size(); ++i)
      if (tracks_[i].blob < 0 && tracks_[i].confirmed && covers(j, i)) ++blob_covers[j];

  // 4. Unmatched tracks: merged, held or coasting; tentative ones that miss are dropped.
  for (std::size_t i = 0; i < tracks_.size();) {
    Track& tr = tracks_[i];
    if (tr.blob >= 0) {
      ++i;
      continue;
    }
    bool keep = false;
    if (!tr.artefact && inside_artefact(i)) tr.artefact = true;
    if (tr.confirmed) {
      if (covered_by_blob(i)) {
        tr.support = TrackSupport::kMerged;
        tr.centroid = pred[i];
        tr.box = pred_box[i];
        tr.velocity *= decay;
        tr.last_supported = t;
        keep = true;
      } else {
        bool held = false;
        if (tr.has_pattern && !tr.artefact) {
          // Still there? Compare its remembered image with the image at the same place now.
          PatternView at;
          tr.match_ncc = extractor.match_nearby(bgr, tr.pattern, p_.hold_search, at, robot_mask);
          held = static_cast<double>(tr.match_ncc) >= p_.hold_ncc;
          if (held && !model_mean.empty()) {
            // The correlation ignores gain and offset: is there an object at all, or only the background?
            tr.background_share =
                extractor.background_share(bgr, model_mean, model_threshold, tr.pattern, at, robot_mask);
            if (static_cast<double>(tr.background_share) >= p_.absent_share) {
              held = false;
              if (!travelled(tr)) tr.artefact = true;
            }
          }
          if (held) tr.pattern.view = at;  // follow the small drift of a person standing
        }
        if (held) {
          tr.support = TrackSupport::kHeld;
          tr.velocity = cv::Point2f(0.f, 0.f);
          tr.last_supported = t;
          keep = true;
        } else {
          tr.support = TrackSupport::kCoasting;
          tr.centroid = pred[i];
          tr.box = pred_box[i];
          tr.velocity *= decay;
          keep = seconds(t - tr.last_supported) <= p_.occlusion_timeout_s;
        }
      }
    }
    if (keep) {
      ++i;
    } else {
      // Keep the per-track arrays aligned with swap_remove's reordering.
      const std::size_t last = tracks_.size() - 1;
      pred[i] = pred[last];
      pred_box[i] = pred_box[last];
      pair_ncc[i] = pair_ncc[last];
      tracks_.swap_remove(i);
      ++step.removed;
    }
  }

  // 5. New tracks for unmatched person blobs, unless the blob is a group carrying existing tracks.
  for (std::size_t j = 0; j < blobs.size(); ++j) {
    if (blobs[j].cls != BlobClass::kPerson || blobs[j].suppressed || blob_track[j] >= 0) continue;
    bool group = false;
    for (std::size_t i = 0; i < tracks_.size() && !group; ++i)
      group = tracks_[i].support == TrackSupport::kMerged && tracks_[i].last_supported == t && covers(j, i);
    if (group) continue;
    Track* slot = tracks_.emplace_slot();
    if (slot == nullptr) {
      ++step.overflow;
      continue;
    }
    const Blob& b = blobs[j];
    slot->id = next_id_++;
    slot->confirmed = p_.confirm_hits <= 1;
    slot->support = TrackSupport::kDetected;
    slot->box = b.box;
    slot->centroid = b.centroid;
    slot->origin = b.centroid;
    slot->range_lo = b.centroid;
    slot->range_hi = b.centroid;
    slot->extent_px = static_cast<float>(std::max(b.box.width, b.box.height));
    slot->area = static_cast<float>(b.area);
    slot->born = slot->last_detected = slot->last_supported = t;
    slot->hits = 1;
    slot->blob = static_cast<int>(j);
    slot->dynamic_share = b.dynamic_share;
    slot->relit = b.relit;
    slot->background_share = 0.f;
    slot->artefact = static_cast<double>(b.dynamic_share) >= p_.artefact_dynamic_share || b.relit;  // no travel yet
    if (patterns[j].valid) {
      slot->pattern = patterns[j].pattern;
      slot->has_pattern = true;
    }
    ++step.created;
  }
  return step;
}

}  // namespace safetyd::vision

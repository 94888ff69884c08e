#include "safety/diagnostics.hpp"

#include <algorithm>
#include <cmath>

namespace safetyd::safety {
namespace {

double ms(Duration d) { return static_cast<double>(d.count()) * 1e-6; }

bool finite(double v) { return std::isfinite(v); }

bool person_valid(const PersonInput& p) {
  if (!finite(p.distance_lo_m) || p.distance_lo_m < 0.0) return false;
  if (std::isnan(p.distance_hi_m) || p.distance_hi_m < p.distance_lo_m) return false;  // +inf allowed
  if (p.cameras < 1 || p.cameras > 2) return false;
  if (p.has_position) {
    const Box3& b = p.position;
    if (!finite(b.min_x) || !finite(b.min_y) || !finite(b.min_z) || !finite(b.max_x) || !finite(b.max_y) ||
        !finite(b.max_z))
      return false;
    if (b.min_x > b.max_x || b.min_y > b.max_y || b.min_z > b.max_z) return false;
  }
  return true;
}

bool image_out_of_range(const ImageLimits& lim, const vision::ImageHealth& h) {
  return h.mean_luma < lim.min_mean_luma || h.mean_luma > lim.max_mean_luma || h.contrast < lim.min_contrast ||
         h.bright_fraction > lim.max_bright_fraction || h.dark_fraction > lim.max_dark_fraction;
}

}  // namespace

const char* cause_message(Cause c) noexcept {
  switch (c) {
    case Cause::kNone: return "all clear with fresh evidence from both cameras";
    case Cause::kWarningField: return "a person is in the warning field";
    case Cause::kProtectiveField: return "a person is in the protective field";
    case Cause::kStartup: return "waiting for complete, fresh evidence from both cameras, the chain and the arm";
    case Cause::kShutdown: return "safetyd is stopping";
    case Cause::kRestartInterlock: return "the field is clear; a reset is needed to restart";
    case Cause::kMinimumStopTime: return "held in STOP for the minimum stop time";
    case Cause::kBackgroundRebuild: return "a background model is rebuilding; speed reduced";
    case Cause::kCameraTimeout: return "a camera delivered no frame within the frame timeout";
    case Cause::kFrozenImage: return "a camera repeats its image or sequence number (frozen)";
    case Cause::kCoveredLens: return "a camera image is too dark, too bright or too flat (covered or blinded lens)";
    case Cause::kStereoSkew: return "the two cameras' frames of a pair are too far apart in time";
    case Cause::kRebuildTooLong: return "a background rebuild has lasted longer than its limit";
    case Cause::kDeadlineMissed: return "frame processing missed its deadline";
    case Cause::kChecksumMismatch: return "the configuration or calibration checksum does not match";
    case Cause::kArmStatusTimeout: return "no fresh status from the arm controller";
    case Cause::kArmNotConfirming: return "the arm did not confirm STOP/SLOW within its declared time";
    case Cause::kInternalPanic: return "internal error (a failed invariant or a stage reported a bug)";
    case Cause::kOutputFault: return "an output channel reported a read-back or send failure";
    case Cause::kBadInput: return "an input failed validation (bad value, timestamp or unknown speed level)";
    case Cause::kStaleDecision: return "the output cycle found no fresh decision";
    case Cause::kTrackOverflow: return "more objects than the fixed capacity";
    case Cause::kArmReportedFault: return "the arm controller reports a fault";
    case Cause::kStaleEvidence: return "the perception/stereo result is missing or too old";
    case Cause::kPreviousRunAbnormal: return "previous run ended abnormally";
  }
  return "unknown cause";
}

Expected<void, ValidationError> validate_diagnostics_config(const DiagnosticsConfig& cfg, const ResponseTimes& t) {
  // A person entering just after the last good frame must be acted on within T_r; a silently dead camera or chain
  // is only noticed at its timeout, so the timeouts must fit in the detection part of T_r.
  const Duration detect = t.frame_period + t.processing_deadline + t.max_stereo_skew;
  if (cfg.frame_timeout <= t.frame_period || cfg.frame_timeout > detect)
    return unexpected(ValidationError{format_message(
        "diagnostics: frame_timeout = %.1f ms must be > frame period %.1f ms and <= frame period + processing "
        "deadline + stereo skew limit = %.1f ms (else a dead camera outlasts the response time T_r)",
        ms(cfg.frame_timeout), ms(t.frame_period), ms(detect))});
  if (cfg.max_evidence_age <= Duration::zero() || cfg.max_evidence_age > detect)
    return unexpected(ValidationError{format_message(
        "diagnostics: max_evidence_age = %.1f ms must be > 0 and <= frame period + processing deadline + stereo "
        "skew limit = %.1f ms",
        ms(cfg.max_evidence_age), ms(detect))});
  if (cfg.rebuild_limit <= Duration::zero())
    return unexpected(ValidationError{"diagnostics: rebuild_limit must be > 0"});
  if (cfg.frozen_identical_frames < 1)
    return unexpected(ValidationError{"diagnostics: frozen_identical_frames must be >= 1"});
  if (cfg.arm_status_timeout <= Duration::zero() || cfg.arm_stop_confirm_time <= Duration::zero() ||
      cfg.arm_slow_confirm_time <= Duration::zero())
    return unexpected(ValidationError{"diagnostics: arm status timeout and confirm times must be > 0"});
  if (cfg.startup_grace < Duration::zero()) return unexpected(ValidationError{"diagnostics: startup_grace must be >= 0"});
  const ImageLimits& im = cfg.image;
  if (!(im.min_mean_luma >= 0.0 && im.min_mean_luma < im.max_mean_luma && im.max_mean_luma <= 255.0) ||
      !(im.min_contrast >= 0.0 && im.min_contrast < 128.0) ||
      !(im.max_bright_fraction > 0.0 && im.max_bright_fraction <= 1.0) ||
      !(im.max_dark_fraction > 0.0 && im.max_dark_fraction <= 1.0))
    return unexpected(ValidationError{format_message(
        "diagnostics: image limits mean [%.1f, %.1f], contrast >= %.1f, bright <= %.2f, dark <= %.2f are inconsistent",
        im.min_mean_luma, im.max_mean_luma, im.min_contrast, im.max_bright_fraction, im.max_dark_fraction)});
  return {};
}

DiagnosticsResult evaluate_diagnostics(const DiagnosticsConfig& cfg, const ResponseTimes& times,
                                       const DiagnosticsState& prev, const MonitorInputs& in,
                                       const DiagnosticsContext& ctx, MonoTime now) noexcept {
  DiagnosticsResult r;
  r.next = prev;
  // Missing or stale: a start-up condition until the first complete evidence (within the grace time), then a fault.
  const bool starting = !ctx.armed && (now - ctx.started_at) <= cfg.startup_grace;
  auto missing = [&](Cause c) {
    if (starting)
      r.incomplete = true;
    else
      r.active.set(c);
  };

  // Cameras: presence, freshness, positive evidence, image health, frozen content or sequence.
  for (std::size_t i = 0; i < kCameraCount; ++i) {
    const CameraInput& cam = in.cameras[i];
    CameraTrack& track = r.next.cameras[i];
    if (!cam.present) {
      missing(Cause::kCameraTimeout);
      continue;
    }
    if (cam.captured_at > now) {
      r.active.set(Cause::kBadInput);  // a frame from the future: clock domains mixed up
      continue;
    }
    if (now - cam.captured_at > cfg.frame_timeout) missing(Cause::kCameraTimeout);
    if (!cam.processed_ok) missing(Cause::kStaleEvidence);
    if (!cam.health_ok) {
      r.active.set(Cause::kBadInput);
    } else if (image_out_of_range(cfg.image, cam.health)) {
      r.active.set(Cause::kCoveredLens);
    }

    bool frozen = false;
    if (!track.seen) {
      track.seen = true;
      track.identical_count = 0;
    } else if (cam.sequence == track.last_sequence) {
      // Same number, different capture time: the driver repeats its counter.
      frozen = cam.captured_at != track.last_captured_at;
    } else if (cam.sequence < track.last_sequence) {
      frozen = true;  // the counter went back: a replayed or restarted stream
    } else {
      if (cam.captured_at <= track.last_captured_at) r.active.set(Cause::kBadInput);
      if (cam.health_ok && track.last_signature_valid && cam.health.signature == track.last_signature)
        ++track.identical_count;
      else
        track.identical_count = 0;
    }
    track.last_sequence = cam.sequence;
    track.last_captured_at = cam.captured_at;
    track.last_signature = cam.health.signature;
    track.last_signature_valid = cam.health_ok;
    if (frozen || track.identical_count >= cfg.frozen_identical_frames) r.active.set(Cause::kFrozenImage);
  }

  // The chain's result for the newest pair: present, fresh (judged by its older frame), frames close in time.
  if (in.stereo_skew < Duration::zero()) r.active.set(Cause::kBadInput);
  if (!in.evidence_valid) {
    missing(Cause::kStaleEvidence);
  } else {
    const MonoTime t0 = in.pair_captured_at[0];
    const MonoTime t1 = in.pair_captured_at[1];
    const MonoTime older = std::min(t0, t1);
    const MonoTime newer = std::max(t0, t1);
    if (newer > now) {
      r.active.set(Cause::kBadInput);
    } else {
      if (now - older > cfg.max_evidence_age) missing(Cause::kStaleEvidence);
      // The pairing stage's value and the capture times, whichever is worse.
      if (std::max(newer - older, in.stereo_skew) > times.max_stereo_skew) r.active.set(Cause::kStereoSkew);
    }
  }
  for (const PersonInput& p : in.persons)
    if (!person_valid(p)) r.active.set(Cause::kBadInput);
  if (in.persons_overflow) r.active.set(Cause::kTrackOverflow);

  // Background rebuild: tolerated (at reduced speed) up to its limit.
  if (in.background_rebuild) {
    if (in.rebuild_duration < Duration::zero())
      r.active.set(Cause::kBadInput);
    else if (in.rebuild_duration > cfg.rebuild_limit)
      r.active.set(Cause::kRebuildTooLong);
    else
      r.rebuild_slow = true;
  }

  if (!in.deadline_met) missing(Cause::kDeadlineMissed);
  if (in.config_checksum != cfg.expected_config_checksum ||
      in.calibration_checksum != cfg.expected_calibration_checksum)
    r.active.set(Cause::kChecksumMismatch);
  if (in.internal_fault) r.active.set(Cause::kInternalPanic);
  if (in.output_fault) r.active.set(Cause::kOutputFault);

  // Arm status and external device monitoring.
  if (!in.arm_status_present) {
    missing(Cause::kArmStatusTimeout);
  } else if (in.arm.received_at > now) {
    r.active.set(Cause::kBadInput);
  } else {
    const bool fresh = now - in.arm.received_at <= cfg.arm_status_timeout;
    if (!fresh) missing(Cause::kArmStatusTimeout);
    if (in.arm.state == ArmState::kFault) r.active.set(Cause::kArmReportedFault);
    const bool stop_cmd = ctx.commanded == SafetyState::kStop || ctx.commanded == SafetyState::kFault;
    if (stop_cmd && now - ctx.stop_since > cfg.arm_stop_confirm_time) {
      const bool confirmed = fresh && in.arm.stop_acknowledged && in.arm.received_at >= ctx.stop_since;
      if (!confirmed) {
        r.active.set(Cause::kArmNotConfirming);
        r.second_channel = true;
      }
    }
    if (ctx.commanded == SafetyState::kSlow && now - ctx.slow_since > cfg.arm_slow_confirm_time) {
      const bool confirmed = fresh && (in.arm.slow_acknowledged || in.arm.stop_acknowledged) &&
                             in.arm.received_at >= ctx.slow_since;
      if (!confirmed) r.active.set(Cause::kArmNotConfirming);
    }
  }
  return r;
}

}  // namespace safetyd::safety

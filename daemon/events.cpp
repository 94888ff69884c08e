#include "daemon/events.hpp"

#include <cstdio>

namespace safetyd::daemon {

const char* to_string(EventKind k) {
  switch (k) {
    case EventKind::kTransition: return "transition";
    case EventKind::kOutputError: return "output-error";
    case EventKind::kResetAccepted: return "reset-accepted";
    case EventKind::kResetRefused: return "reset-refused";
    case EventKind::kStageStalled: return "stage-stalled";
    case EventKind::kConfigReloaded: return "config-reloaded";
    case EventKind::kConfigRejected: return "config-rejected";
    case EventKind::kInfo: return "info";
    case EventKind::kFaultRaised: return "fault-raised";
    case EventKind::kFieldSetSwitch: return "field-set-switch";
    case EventKind::kSecondChannel: return "second-channel-stop";
  }
  return "invalid";
}

const char* cause_text(safety::Cause c) {
  using safety::Cause;
  switch (c) {
    case Cause::kNone: return "clear";
    case Cause::kWarningField: return "warning-field";
    case Cause::kProtectiveField: return "protective-field";
    case Cause::kStartup: return "startup";
    case Cause::kShutdown: return "shutdown";
    case Cause::kRestartInterlock: return "restart-interlock";
    case Cause::kMinimumStopTime: return "minimum-stop-time";
    case Cause::kCameraTimeout: return "camera-timeout";
    case Cause::kFrozenImage: return "frozen-image";
    case Cause::kCoveredLens: return "covered-lens";
    case Cause::kStereoSkew: return "stereo-skew";
    case Cause::kRebuildTooLong: return "rebuild-too-long";
    case Cause::kDeadlineMissed: return "deadline-missed";
    case Cause::kChecksumMismatch: return "checksum-mismatch";
    case Cause::kArmStatusTimeout: return "arm-status-timeout";
    case Cause::kArmNotConfirming: return "arm-not-confirming";
    case Cause::kInternalPanic: return "internal-panic";
    case Cause::kOutputFault: return "output-fault";
    case Cause::kBadInput: return "bad-input";
    case Cause::kStaleDecision: return "stale-decision";
    case Cause::kTrackOverflow: return "track-overflow";
    case Cause::kBackgroundRebuild: return "background-rebuild";
    case Cause::kArmReportedFault: return "arm-reported-fault";
    case Cause::kStaleEvidence: return "stale-evidence";
    case Cause::kPreviousRunAbnormal: return "previous-run-abnormal";
  }
  return "invalid-cause";  // a value outside the enumeration (format_event adds the hex value)
}

Event transition_event(const safety::Decision& d, MonoTime at) noexcept {
  Event e;
  e.at = at;
  e.kind = EventKind::kTransition;
  e.state = d.state;
  e.cause = d.cause;
  e.distance_mm = d.min_distance_mm;
  e.track_id = d.track_id;
  e.field_set = d.field_set;
  return e;
}

std::string format_event(const Event& e) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "t=%.3f %s state=%s cause=%s(0x%04x) distance_mm=%d track=%d field_set=%u%s%s",
                e.at.seconds(), to_string(e.kind), safety::to_string(e.state), cause_text(e.cause),
                static_cast<unsigned>(e.cause), e.distance_mm, e.track_id, static_cast<unsigned>(e.field_set),
                e.text[0] != '\0' ? " " : "", e.text.data());
  return buf;
}

}  // namespace safetyd::daemon

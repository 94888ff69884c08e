// The monitor's output: what every output channel (CAN, GPIO, journal) carries. Shared by safety/ and drivers/.
#pragma once

#include <cstdint>

#include "core/clock.hpp"

namespace safetyd::safety {

// Ordered by severity: a more severe request always wins. The numeric values are part of the CAN protocol.
enum class SafetyState : std::uint8_t { kRun = 0, kSlow = 1, kStop = 2, kFault = 3 };

[[nodiscard]] constexpr bool more_severe(SafetyState a, SafetyState b) {
  return static_cast<std::uint8_t>(a) > static_cast<std::uint8_t>(b);
}
[[nodiscard]] constexpr SafetyState most_severe(SafetyState a, SafetyState b) { return more_severe(a, b) ? a : b; }

[[nodiscard]] constexpr const char* to_string(SafetyState s) {
  switch (s) {
    case SafetyState::kRun: return "RUN";
    case SafetyState::kSlow: return "SLOW";
    case SafetyState::kStop: return "STOP";
    case SafetyState::kFault: return "FAULT";
  }
  return "INVALID";  // unreachable for valid enumerators; a corrupted value reads as invalid, never as RUN
}

// Why the state is what it is. Values are stable: they go on the bus and into the journal.
// 0x00xx: normal field decisions, 0x01xx: interlock, 0x1xxx: faults (diagnostics).
enum class Cause : std::uint16_t {
  kNone = 0x0000,             // RUN: all clear with fresh evidence
  kWarningField = 0x0001,     // SLOW: a person in the warning field
  kProtectiveField = 0x0002,  // STOP: a person in the protective field
  kStartup = 0x0003,          // STOP: no complete evidence yet since start
  kShutdown = 0x0004,         // STOP: the daemon is stopping
  kRestartInterlock = 0x0100, // STOP: field clear, waiting for a reset
  kMinimumStopTime = 0x0101,  // STOP: held for the minimum OFF time
  kCameraTimeout = 0x1001,
  kFrozenImage = 0x1002,
  kCoveredLens = 0x1003,
  kStereoSkew = 0x1004,
  kRebuildTooLong = 0x1005,
  kDeadlineMissed = 0x1006,
  kChecksumMismatch = 0x1007,
  kArmStatusTimeout = 0x1008,
  kArmNotConfirming = 0x1009,
  kInternalPanic = 0x100A,
  kOutputFault = 0x100B,      // GPIO read-back / channel discrepancy, CAN send failure
  kBadInput = 0x100C,         // a frame or message that fails validation
  kStaleDecision = 0x100D,    // the output cycle found no fresh decision
  kTrackOverflow = 0x100E,    // more objects than the fixed capacity
  // Appended by the safety function (issue 5).
  kBackgroundRebuild = 0x0005,  // SLOW: a camera's background model is rebuilding (within its time limit)
  kArmReportedFault = 0x100F,   // the arm controller reports its own fault state
  kStaleEvidence = 0x1010,      // the perception/stereo result is older than allowed or missing
  // Crash-latched restart (issue 8): the daemon found its run marker at start (killed, crashed, aborted by the
  // watchdog). Raised in the first step only; latched until a reset, which automatic restart never replaces.
  kPreviousRunAbnormal = 0x1011,
};

struct Decision {
  SafetyState state = SafetyState::kStop;  // default-constructed decisions stop the arm
  std::uint8_t speed_percent = 0;          // speed override for SLOW (100 in RUN, 0 in STOP/FAULT)
  std::int32_t min_distance_mm = 0;        // conservative minimum person–robot distance; 0 when unknown
  Cause cause = Cause::kStartup;
  std::uint8_t field_set = 0;              // active field set index
  std::int32_t track_id = -1;              // the track that caused it, -1 when none
  MonoTime made_at{};
};

}  // namespace safetyd::safety

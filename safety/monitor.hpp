// The safety monitor: a pure function of (state, inputs, now) → (state, decision).
//
//   RUN < SLOW < STOP < FAULT (SafetyState, ordered by severity). Every rule below raises a request; the most
//   severe request wins, ties go to the first listed:
//     FAULT  a latched fault (diagnostics.hpp); latched until its cause is gone AND a reset is accepted.
//            initial_state(StartCondition::kAfterAbnormalEnd) raises kPreviousRunAbnormal in the first step: the
//            daemon's previous run did not end cleanly, so its restart is latched like any fault (issue 8)
//     STOP   no complete evidence since start (kStartup)
//     STOP   a person's distance lower bound inside the protective field (kProtectiveField)
//     STOP   restart interlock: after a protective stop or a fault, leaving the field does not restart; a reset
//            does (or, if configured, the field being clear for the automatic-restart time) (kRestartInterlock)
//     STOP   minimum stop time since entering STOP/FAULT not yet over (kMinimumStopTime)
//     SLOW   a person inside the warning field (kWarningField)
//     SLOW   a background rebuild within its limit (kBackgroundRebuild; STOP if so configured)
//     RUN    otherwise, and only with complete, fresh evidence from both cameras, the chain and the arm.
//   Field boundaries have hysteresis (zones.hpp). Resets are refused with a reason while anyone is in the protective
//   field, while any fault is active, while the evidence is incomplete or during the minimum stop time.
//
// `step` allocates nothing, reads no clock and has no side effects; the daemon calls it for every stereo pair and
// at least once per output cycle (so timeouts are seen even when no frame comes).
#pragma once

#include <array>
#include <cstdint>
#include <limits>

#include "core/clock.hpp"
#include "core/expected.hpp"
#include "core/fixed_vector.hpp"
#include "safety/decision.hpp"
#include "safety/diagnostics.hpp"
#include "safety/events.hpp"
#include "safety/field_set.hpp"
#include "safety/monitor_inputs.hpp"
#include "safety/separation.hpp"
#include "safety/zones.hpp"

namespace safetyd::safety {

// Decision::min_distance_mm when the evidence is complete and nobody is seen.
inline constexpr std::int32_t kNobodySeenMm = std::numeric_limits<std::int32_t>::max();

struct RestartConfig {
  bool automatic_restart = false;  // true: the restart interlock releases itself once the field is clear
  Duration automatic_restart_clear_time = std::chrono::seconds(2);
  Duration minimum_stop_time = std::chrono::milliseconds(80);  // minimum OFF time, as safety scanners hold it
  Duration reset_press_min = std::chrono::milliseconds(200);   // shorter: bounce or brush
  Duration reset_press_max = std::chrono::seconds(5);          // longer: stuck or taped button
  bool software_reset_allowed = true;                           // `safetyctl reset`
};

struct MonitorConfig {
  ZoneConfig zones;
  SeparationConfig separation;
  DiagnosticsConfig diagnostics;
  RestartConfig restart;
  SafetyState rebuild_reaction = SafetyState::kSlow;  // kSlow or kStop while a rebuild is within its limit
};

// The worked example of docs/safety.md: two field sets (speed level 0: slow, 1: full speed) sized just above their
// minimum separation, manual restart, default diagnostics. A starting point for config files and the tests.
[[nodiscard]] MonitorConfig default_monitor_config();

// How the previous run of the daemon ended, as the daemon's start-up found it.
enum class StartCondition : std::uint8_t {
  kClean = 0,             // first start, or the previous run shut down cleanly (and had nothing latched from a crash)
  kAfterAbnormalEnd = 1,  // the previous run was killed, crashed or aborted: latch kPreviousRunAbnormal
};

enum class ResetRefusal : std::uint8_t {
  kNone = 0,            // accepted
  kNotNeeded = 1,       // nothing to reset
  kSourceNotAllowed = 2,
  kPressTooShort = 3,
  kPressTooLong = 4,
  kFaultActive = 5,     // a fault's cause is still present
  kPersonInField = 6,   // someone is in the protective field
  kEvidenceIncomplete = 7,  // cannot confirm the field is clear
  kMinimumStopTime = 8,
  kModelRebuilding = 9,  // a camera's background model is rebuilding: a person standing still may be unseen
};
[[nodiscard]] const char* to_string(ResetRefusal r) noexcept;

struct ResetOutcome {
  bool handled = false;   // a new request was seen in this step
  bool accepted = false;
  ResetRefusal refusal = ResetRefusal::kNone;
};

struct MonitorState {
  bool initialized = false;
  MonoTime started_at{};
  MonoTime last_step{};
  bool armed = false;  // complete evidence has been seen since start

  SafetyState output = SafetyState::kStop;
  Cause cause = Cause::kStartup;
  MonoTime stop_since{};  // output became STOP or FAULT
  MonoTime slow_since{};  // output became SLOW

  FaultMask latched{};
  Cause latched_cause = Cause::kNone;  // the first fault of the current latch
  bool second_channel = false;         // EDM escalation latched (cleared by an accepted reset)
  bool interlock = true;               // restart interlock engaged (start-up counts as a stop)
  bool clear_timing = false;           // field clear with complete evidence and no fault ...
  MonoTime clear_since{};              // ... since this time

  bool protective_occupied = false;  // hysteresis memory
  bool warning_occupied = false;
  FieldSetSelection fields{};
  DiagnosticsState diagnostics{};
  std::uint32_t last_reset_id = 0;
};

inline constexpr std::size_t kMaxEventsPerStep = 24;

struct StepResult {
  MonitorState state;
  Decision decision;
  bool second_channel_stop = false;  // drive the second (hard-wired) output channel to STOP as well
  FaultMask active_faults{};         // faults whose cause is present in this step
  FaultMask latched_faults{};
  ResetOutcome reset{};
  FixedVector<Event, kMaxEventsPerStep> events;
  std::uint32_t events_dropped = 0;
};

class Monitor {
 public:
  // Validates everything (zones, separation against the field sizes, diagnostics, restart) and refuses to build
  // a monitor from a configuration that fails any check; the error message prints the numbers.
  [[nodiscard]] static Expected<Monitor, ValidationError> create(const MonitorConfig& cfg);

  // `start`: how the daemon's previous run ended (the daemon reads its run marker; this stays a pure input). After
  // an abnormal end the first step raises and latches Cause::kPreviousRunAbnormal: an automatic restart by the
  // service manager must not resume the arm on its own, only an accepted reset does.
  [[nodiscard]] MonitorState initial_state(StartCondition start = StartCondition::kClean) const noexcept;
  // `prev` must be a state this monitor produced (initial_state or an earlier step): step() indexes the field
  // sets with it. A state from outside (a replayed log) goes through check_state first.
  [[nodiscard]] StepResult step(const MonitorState& prev, const MonitorInputs& in, MonoTime now) const noexcept;
  [[nodiscard]] Expected<void, ValidationError> check_state(const MonitorState& s) const;

  [[nodiscard]] const MonitorConfig& config() const noexcept { return cfg_; }
  // The minimum separation of each field set (same order as config().zones.sets).
  [[nodiscard]] const SeparationTerms& separation(std::size_t set_index) const noexcept {
    return separations_[set_index];
  }

 private:
  explicit Monitor(const MonitorConfig& cfg) : cfg_(cfg) {}
  MonitorConfig cfg_;
  std::array<SeparationTerms, kMaxFieldSets> separations_{};
};

}  // namespace safetyd::safety

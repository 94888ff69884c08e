#include "safety/monitor.hpp"

#include "core/panic.hpp"

#include <algorithm>
#include <cmath>

namespace safetyd::safety {
namespace {

struct Request {
  SafetyState state = SafetyState::kRun;
  Cause cause = Cause::kNone;
};

constexpr std::uint8_t severity(SafetyState s) noexcept {
  switch (s) {
    case SafetyState::kRun: return 0;
    case SafetyState::kSlow: return 1;
    case SafetyState::kStop: return 2;
    case SafetyState::kFault: return 3;
  }
  return 3;  // a corrupted value is treated as the most severe state, never as RUN
}

constexpr bool stopping(SafetyState s) noexcept { return severity(s) >= severity(SafetyState::kStop); }

std::int32_t to_mm_floor(double m) noexcept {
  if (!(m > 0.0)) return 0;
  const double mm = std::floor(m * 1000.0);
  if (mm >= static_cast<double>(kNobodySeenMm - 1)) return kNobodySeenMm - 1;
  return static_cast<std::int32_t>(mm);
}

class EventSink {
 public:
  EventSink(StepResult& r, MonoTime now) : r_(r), now_(now) {}
  void emit(EventKind kind, SafetyState from, SafetyState to, Cause cause, std::int32_t track, std::int32_t mm,
            std::uint8_t set, std::uint8_t detail = 0) noexcept {
    Event* e = r_.events.emplace_slot();
    if (e == nullptr) {
      ++r_.events_dropped;
      return;
    }
    *e = Event{now_, kind, from, to, cause, track, mm, set, detail};
  }

 private:
  StepResult& r_;
  MonoTime now_;
};

}  // namespace

const char* to_string(ResetRefusal r) noexcept {
  switch (r) {
    case ResetRefusal::kNone: return "accepted";
    case ResetRefusal::kNotNeeded: return "nothing to reset";
    case ResetRefusal::kSourceNotAllowed: return "reset from this source is not allowed by the configuration";
    case ResetRefusal::kPressTooShort: return "reset button press too short";
    case ResetRefusal::kPressTooLong: return "reset button held too long (stuck?)";
    case ResetRefusal::kFaultActive: return "a fault is still active";
    case ResetRefusal::kPersonInField: return "someone is in the protective field";
    case ResetRefusal::kEvidenceIncomplete: return "no complete, fresh evidence that the field is clear";
    case ResetRefusal::kMinimumStopTime: return "minimum stop time not over";
    case ResetRefusal::kModelRebuilding: return "a camera's background model is rebuilding (a person standing still may be unseen)";
  }
  return "invalid refusal";
}

MonitorConfig default_monitor_config() {
  MonitorConfig c;
  c.separation.speed_level_count = 2;
  // Conservative placeholders until the PA10's stops are measured (ISO 10218-1 Annex B): v_r is the highest speed
  // of any arm point, S_s the distance that point travels while stopping.
  c.separation.levels[0] = SpeedLevelLimits{0.25, 0.20, 0.03};
  c.separation.levels[1] = SpeedLevelLimits{1.00, 0.40, 0.20};
  FieldSet slow;
  slow.speed_level = 0;
  slow.protective_m = 1.60;  // required 1.598 m
  slow.warning_m = 2.40;
  slow.slow_speed_percent = 30;
  FieldSet full;
  full.speed_level = 1;
  full.protective_m = 2.20;  // required 2.181 m
  full.warning_m = 3.00;
  full.slow_speed_percent = 30;
  (void)c.zones.sets.push_back(slow);
  (void)c.zones.sets.push_back(full);
  return c;
}

Expected<Monitor, ValidationError> Monitor::create(const MonitorConfig& cfg) {
  if (auto ok = validate_zone_config(cfg.zones); !ok) return unexpected(ok.error());
  if (auto ok = validate_protective_fields(cfg.separation, cfg.zones); !ok) return unexpected(ok.error());
  if (auto ok = validate_diagnostics_config(cfg.diagnostics, cfg.separation.times); !ok)
    return unexpected(ok.error());
  const RestartConfig& rc = cfg.restart;
  if (rc.minimum_stop_time < Duration::zero() || rc.automatic_restart_clear_time < Duration::zero() ||
      rc.reset_press_min < Duration::zero() || !(rc.reset_press_min < rc.reset_press_max))
    return unexpected(ValidationError{
        "restart: minimum stop time and automatic restart clear time must be >= 0 and "
        "0 <= reset_press_min < reset_press_max"});
  if (cfg.rebuild_reaction != SafetyState::kSlow && cfg.rebuild_reaction != SafetyState::kStop)
    return unexpected(ValidationError{"rebuild_reaction must be SLOW or STOP"});
  Monitor m(cfg);
  for (std::size_t i = 0; i < cfg.zones.sets.size(); ++i) {
    auto terms = minimum_separation(cfg.separation, cfg.zones.sets[i].speed_level);
    // Cannot fail after validate_protective_fields; no error() call keeps GCC's -Wnull-dereference quiet at -O2.
    if (!terms.has_value()) return unexpected(ValidationError{"separation terms unavailable after validation"});
    m.separations_[i] = *terms;
  }
  return m;
}

MonitorState Monitor::initial_state(StartCondition start) const noexcept {
  MonitorState s;
  s.fields.active = static_cast<std::uint8_t>(largest_set(cfg_.zones));
  // Carried by a state that is not initialised yet: the first step raises it (with its event) and latches it.
  if (start != StartCondition::kClean) s.latched.set(Cause::kPreviousRunAbnormal);
  return s;
}

namespace {
// The only parts of a state that index the configuration: the active and the pending field set.
bool fields_exist(const ZoneConfig& zones, const FieldSetSelection& f) noexcept {
  const auto n = static_cast<std::int16_t>(zones.sets.size());
  return f.active < n && f.pending >= -1 && f.pending < n;
}
}  // namespace

Expected<void, ValidationError> Monitor::check_state(const MonitorState& s) const {
  if (fields_exist(cfg_.zones, s.fields)) return {};
  const auto n = cfg_.zones.sets.size();
  if (s.fields.active >= n)
    return unexpected(ValidationError{format_message("active field set %u does not exist (%zu sets)",
                                                     static_cast<unsigned>(s.fields.active), n)});
  return unexpected(ValidationError{format_message("pending field set %d does not exist (%zu sets)",
                                                   static_cast<int>(s.fields.pending), n)});
}

StepResult Monitor::step(const MonitorState& prev, const MonitorInputs& in, MonoTime now) const noexcept {
  // A state this monitor did not produce is a bug in the caller (replay checks with check_state first).
  SAFETYD_ENFORCE(fields_exist(cfg_.zones, prev.fields), "monitor state names a field set that does not exist");
  StepResult r;
  EventSink events(r, now);
  MonitorState s = prev;
  FaultMask faults;

  if (!s.initialized) {
    // Faults handed in at start (initial_state(kAfterAbnormalEnd)) are present in the first step only: raised,
    // latched and reported like any other fault, then released by a reset once the evidence allows one.
    faults |= prev.latched;
    s = initial_state();
    s.initialized = true;
    s.started_at = now;
    s.last_step = now;
    s.stop_since = now;
    s.last_reset_id = prev.last_reset_id;
  }
  if (now < s.last_step) {
    faults.set(Cause::kInternalPanic);  // time went backwards: the caller mixed clocks
  } else {
    s.last_step = now;
  }

  // Diagnostics on the inputs, against what we commanded last.
  const DiagnosticsContext ctx{s.armed, s.started_at, s.output, s.stop_since, s.slow_since};
  const DiagnosticsResult diag =
      evaluate_diagnostics(cfg_.diagnostics, cfg_.separation.times, s.diagnostics, in, ctx, now);
  s.diagnostics = diag.next;
  faults |= diag.active;

  // Field set for the arm's reported speed level.
  const bool arm_fresh = in.arm_status_present && in.arm.received_at <= now &&
                         now - in.arm.received_at <= cfg_.diagnostics.arm_status_timeout;
  const SelectionStep sel = select_field_set(
      cfg_.zones, s.fields, arm_fresh ? std::optional<std::uint8_t>(in.arm.speed_level) : std::nullopt, now);
  if (sel.unknown_level) faults.set(Cause::kBadInput);
  if (sel.switched)
    events.emit(EventKind::kFieldSetSwitch, s.output, s.output, s.cause, -1, 0, sel.next.active, s.fields.active);
  s.fields = sel.next;

  // Complete evidence: nothing missing, nothing faulty, in this very step.
  const bool complete = !diag.incomplete && !faults.any();
  if (complete) s.armed = true;

  // Zones: the active set, and during a pending switch also the new one (the more severe result wins).
  const std::span<const PersonInput> persons(in.persons.begin(), in.persons.size());
  FieldOccupancy occ = evaluate_field_set(cfg_.zones.sets[s.fields.active], persons, cfg_.zones.hysteresis_m,
                                          s.protective_occupied, s.warning_occupied);
  std::uint8_t slow_percent = cfg_.zones.sets[s.fields.active].slow_speed_percent;
  if (s.fields.pending >= 0) {
    const FieldSet& pending = cfg_.zones.sets[static_cast<std::size_t>(s.fields.pending)];
    occ = merge(occ, evaluate_field_set(pending, persons, cfg_.zones.hysteresis_m, s.protective_occupied,
                                        s.warning_occupied));
    slow_percent = std::min(slow_percent, pending.slow_speed_percent);
  }
  s.protective_occupied = occ.protective;
  s.warning_occupied = occ.warning;

  double nearest_m = std::numeric_limits<double>::infinity();
  std::int32_t nearest_track = -1;
  for (const PersonInput& p : in.persons) {
    if (p.distance_lo_m < nearest_m) {
      nearest_m = p.distance_lo_m;
      nearest_track = p.track_id;
    }
  }
  const std::int32_t nearest_mm = !complete ? 0 : (in.persons.empty() ? kNobodySeenMm : to_mm_floor(nearest_m));
  const auto set_index = s.fields.active;

  // Latch faults; one event per newly raised fault.
  const FaultMask raised = faults.without(s.latched);
  if (raised.any()) {
    if (!s.latched.any()) s.latched_cause = raised.first();
    for (std::uint16_t v = FaultMask::kFirst; v <= FaultMask::kLast; ++v) {
      const auto c = static_cast<Cause>(v);
      if (raised.test(c)) events.emit(EventKind::kFaultRaised, s.output, SafetyState::kFault, c, nearest_track,
                                      nearest_mm, set_index);
    }
  }
  s.latched |= faults;
  if (diag.second_channel && !s.second_channel) {
    s.second_channel = true;
    events.emit(EventKind::kSecondChannel, s.output, SafetyState::kFault, Cause::kArmNotConfirming, -1, nearest_mm,
                set_index);
  }

  // The restart interlock engages on every protective stop and every fault.
  if (occ.protective || s.latched.any()) s.interlock = true;

  const bool min_stop_running = stopping(s.output) && now - s.stop_since < cfg_.restart.minimum_stop_time;

  // Reset: handled once per request id.
  if (in.reset.id != s.last_reset_id) {
    s.last_reset_id = in.reset.id;
    r.reset.handled = true;
    ResetRefusal refusal = ResetRefusal::kNone;
    const bool button = in.reset.source == ResetSource::kButton;
    if (!button && !cfg_.restart.software_reset_allowed)
      refusal = ResetRefusal::kSourceNotAllowed;
    else if (button && in.reset.press_duration < cfg_.restart.reset_press_min)
      refusal = ResetRefusal::kPressTooShort;
    else if (button && in.reset.press_duration > cfg_.restart.reset_press_max)
      refusal = ResetRefusal::kPressTooLong;
    else if (!s.latched.any() && !s.interlock)
      refusal = ResetRefusal::kNotNeeded;
    else if (faults.any())
      refusal = ResetRefusal::kFaultActive;
    else if (!complete)
      refusal = ResetRefusal::kEvidenceIncomplete;
    else if (occ.protective)
      refusal = ResetRefusal::kPersonInField;
    else if (in.background_rebuild)
      // Phase 1 sees motion only: someone who stood still through the fault (a covered lens, a light switch) is
      // unseen until the model is rebuilt (docs/performance.md, session 9: misses in the second after a cover).
      refusal = ResetRefusal::kModelRebuilding;
    else if (min_stop_running)
      refusal = ResetRefusal::kMinimumStopTime;
    r.reset.refusal = refusal;
    r.reset.accepted = refusal == ResetRefusal::kNone;
    if (r.reset.accepted) {
      if (s.latched.any())
        events.emit(EventKind::kFaultCleared, s.output, s.output, s.latched_cause, -1, nearest_mm, set_index);
      s.latched.clear();
      s.latched_cause = Cause::kNone;
      s.second_channel = false;
      s.interlock = false;
      events.emit(EventKind::kResetAccepted, s.output, s.output, s.cause, -1, nearest_mm, set_index,
                  static_cast<std::uint8_t>(in.reset.source));
    } else {
      events.emit(EventKind::kResetRefused, s.output, s.output, s.cause, occ.protective ? occ.protective_track : -1,
                  nearest_mm, set_index, static_cast<std::uint8_t>(refusal));
    }
  }

  // Automatic restart: only the interlock, never a fault, and only after the field has been clear long enough.
  // The clear time does not run while a model rebuilds (phase 1 cannot confirm that nobody stands there).
  const bool clear_ok = complete && !occ.protective && !s.latched.any() && !in.background_rebuild;
  if (!clear_ok) {
    s.clear_timing = false;
  } else if (!s.clear_timing) {
    s.clear_timing = true;
    s.clear_since = now;
  }
  if (cfg_.restart.automatic_restart && s.interlock && s.clear_timing &&
      now - s.clear_since >= cfg_.restart.automatic_restart_clear_time)
    s.interlock = false;

  // Requests, most severe first within each state; the most severe one wins.
  const std::array<std::pair<bool, Request>, 8> requests{{
      {s.latched.any(), {SafetyState::kFault, s.latched_cause}},
      {!s.armed, {SafetyState::kStop, Cause::kStartup}},
      {!complete, {SafetyState::kStop, Cause::kStaleEvidence}},  // unreachable once armed; belt and braces
      {occ.protective, {SafetyState::kStop, Cause::kProtectiveField}},
      {s.interlock, {SafetyState::kStop, Cause::kRestartInterlock}},
      {min_stop_running, {SafetyState::kStop, Cause::kMinimumStopTime}},
      {occ.warning, {SafetyState::kSlow, Cause::kWarningField}},
      {diag.rebuild_slow, {cfg_.rebuild_reaction, Cause::kBackgroundRebuild}},
  }};
  Request win{SafetyState::kRun, Cause::kNone};
  for (const auto& [active, req] : requests)
    if (active && severity(req.state) > severity(win.state)) win = req;

  std::uint8_t speed = 100;
  switch (win.state) {
    case SafetyState::kRun: speed = 100; break;
    case SafetyState::kSlow: speed = slow_percent; break;
    case SafetyState::kStop: speed = 0; break;
    case SafetyState::kFault: speed = 0; break;
  }

  std::int32_t track = nearest_track;
  std::int32_t track_mm = nearest_mm;
  if (win.cause == Cause::kProtectiveField) {
    track = occ.protective_track;
    track_mm = to_mm_floor(occ.protective_distance_m);
  } else if (win.cause == Cause::kWarningField) {
    track = occ.warning_track;
    track_mm = to_mm_floor(occ.warning_distance_m);
  }

  if (stopping(win.state) && !stopping(s.output)) s.stop_since = now;
  if (win.state == SafetyState::kSlow && s.output != SafetyState::kSlow) s.slow_since = now;
  if (win.state != s.output)
    events.emit(EventKind::kTransition, s.output, win.state, win.cause, track, track_mm, set_index);
  s.output = win.state;
  s.cause = win.cause;

  r.decision.state = win.state;
  r.decision.speed_percent = speed;
  r.decision.min_distance_mm = nearest_mm;
  r.decision.cause = win.cause;
  r.decision.field_set = set_index;
  r.decision.track_id = track;
  r.decision.made_at = now;
  r.second_channel_stop = s.second_channel;
  r.active_faults = faults;
  r.latched_faults = s.latched;
  r.state = s;
  return r;
}

}  // namespace safetyd::safety

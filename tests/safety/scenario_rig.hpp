// A fake world for the monitor's scenario tests (PX4 failsafe-test style): two cameras at 30 fps with 20 ms
// processing latency, an arm that acknowledges the previous cycle's command, people at given distances, and a
// table of timed actions with the decision expected at each time. Everything runs on a fake clock in 10 ms steps.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "core/clock.hpp"
#include "safety/monitor.hpp"

namespace safetyd::safety::test {

using namespace std::chrono_literals;

inline constexpr std::int64_t kBaseNs = 1'000'000'000'000;  // fake epoch: 1000 s
inline constexpr Duration kStep = 10ms;                     // output cycle
inline constexpr Duration kFramePeriod = 33'333us;
inline constexpr Duration kLatency = 20ms;                  // capture → processed
inline constexpr std::uint32_t kConfigCrc = 0xC0FFEEU;
inline constexpr std::uint32_t kCalibCrc = 0xCA11B00FU;

inline MonoTime at_ms(std::int64_t ms) { return MonoTime{kBaseNs + ms * 1'000'000}; }

struct CameraSim {
  Duration offset{};                 // capture phase relative to camera 0
  std::optional<MonoTime> dead_from; // no frames captured at or after this time
  std::optional<std::int64_t> frozen_content_from_frame;  // frames from here on repeat this frame's content
  std::optional<std::int64_t> repeat_sequence_from_frame; // frames from here on carry this frame's number
  bool processed = true;
  bool health_ok = true;
  double mean = 110.0, contrast = 35.0, bright = 0.01, dark = 0.01;
};

struct ArmSim {
  bool alive = true;
  std::optional<MonoTime> last_status;
  std::uint8_t speed_level = 1;
  bool ignores_stop = false;
  bool ignores_slow = false;
  bool reports_fault = false;
  SafetyState last_command = SafetyState::kStop;
};

class Rig {
 public:
  explicit Rig(MonitorConfig cfg = make_config(), StartCondition start = StartCondition::kClean)
      : monitor_(make_monitor(cfg)) {
    state_ = monitor_.initial_state(start);
    cams[1].offset = 5ms;
  }

  static MonitorConfig make_config() {
    MonitorConfig c = default_monitor_config();
    c.diagnostics.expected_config_checksum = kConfigCrc;
    c.diagnostics.expected_calibration_checksum = kCalibCrc;
    return c;
  }

  // World knobs, changed by the scenario rows.
  std::array<CameraSim, 2> cams{};
  ArmSim arm{};
  FixedVector<PersonInput, kMaxPersons> persons;
  bool persons_overflow = false;
  bool evidence = true;
  std::optional<std::int64_t> chain_stalled_after_pair;  // the chain produces no result for later pairs
  bool deadline_met = true;
  std::optional<MonoTime> rebuild_since;
  std::uint32_t config_crc = kConfigCrc;
  std::uint32_t calib_crc = kCalibCrc;
  bool internal_fault = false;
  bool output_fault = false;
  Duration reported_skew{};
  Duration pair_extra_skew{};  // added to camera 1's capture time in the pair (a mis-paired stream)
  std::optional<ResetRequest> pending_reset;
  std::optional<MonoTime> time_override;  // step with this `now` instead of the clock (time going backwards)

  void person(std::int32_t id, double lo_m, std::uint8_t cameras = 2) {
    persons.clear();
    add_person(id, lo_m, cameras);
  }
  void add_person(std::int32_t id, double lo_m, std::uint8_t cameras = 2) {
    PersonInput p;
    p.track_id = id;
    p.distance_lo_m = lo_m;
    p.distance_hi_m = lo_m + 0.2;
    p.cameras = cameras;
    ASSERT_TRUE(persons.push_back(p));
  }
  void nobody() { persons.clear(); }
  void press_reset(Duration held = 500ms) { pending_reset = ResetRequest{++reset_id_, ResetSource::kButton, held}; }
  void software_reset() { pending_reset = ResetRequest{++reset_id_, ResetSource::kSoftware, {}}; }

  [[nodiscard]] MonoTime now() const { return clock_.now(); }
  [[nodiscard]] const StepResult& last() const { return last_; }
  [[nodiscard]] const MonitorState& state() const { return state_; }
  [[nodiscard]] const Monitor& monitor() const { return monitor_; }
  [[nodiscard]] std::int64_t rel_ms() const { return (clock_.now().ns - kBaseNs) / 1'000'000; }
  std::vector<Event> all_events;
  std::array<std::int64_t, 2> newest_frame{-1, -1};  // index of each camera's newest frame in the last inputs()

  // Capture time of camera c's frame k in this world.
  [[nodiscard]] MonoTime frame_time(std::size_t c, std::int64_t k) const {
    return at_ms(0) + cams[c].offset + kFramePeriod * k;
  }

  // Builds the inputs the daemon would pass at the current time.
  [[nodiscard]] MonitorInputs inputs() {
    const MonoTime t = clock_.now();
    MonitorInputs in;
    std::array<std::int64_t, 2> newest{-1, -1};
    for (std::size_t c = 0; c < 2; ++c) {
      const CameraSim& cam = cams[c];
      CameraInput& ci = in.cameras[c];
      // Newest frame processed by now: captured at k·period + offset, at least kLatency ago, before dead_from.
      const std::int64_t since = (t - kLatency - (at_ms(0) + cam.offset)).count();
      if (since < 0) continue;
      std::int64_t k = since / kFramePeriod.count();
      if (cam.dead_from) {
        const std::int64_t dead = (*cam.dead_from - (at_ms(0) + cam.offset)).count();
        const std::int64_t last_alive = dead <= 0 ? -1 : (dead - 1) / kFramePeriod.count();
        k = std::min(k, last_alive);
      }
      if (k < 0) continue;
      newest[c] = k;
      ci.present = true;
      ci.captured_at = frame_time(c, k);
      newest_frame[c] = k;
      ci.sequence = static_cast<std::uint64_t>(
          (cam.repeat_sequence_from_frame && k >= *cam.repeat_sequence_from_frame ? *cam.repeat_sequence_from_frame
                                                                                   : k) + 1);
      const std::int64_t content =
          cam.frozen_content_from_frame && k >= *cam.frozen_content_from_frame ? *cam.frozen_content_from_frame : k;
      ci.processed_ok = cam.processed;
      ci.health_ok = cam.health_ok;
      ci.health.mean_luma = cam.mean;
      ci.health.contrast = cam.contrast;
      ci.health.bright_fraction = cam.bright;
      ci.health.dark_fraction = cam.dark;
      ci.health.signature = 0x9E3779B97F4A7C15ULL * static_cast<std::uint64_t>(content + 1) + c;
      ci.health.samples = 76800;
    }
    // The newest pair both cameras have delivered and the chain has processed.
    std::int64_t pair = std::min(newest[0], newest[1]);
    if (chain_stalled_after_pair) pair = std::min(pair, *chain_stalled_after_pair);
    in.evidence_valid = evidence && pair >= 0;
    if (pair >= 0) in.pair_captured_at = {frame_time(0, pair), frame_time(1, pair) + pair_extra_skew};
    in.stereo_skew = reported_skew;
    in.persons = persons;
    in.persons_overflow = persons_overflow;
    in.background_rebuild = rebuild_since.has_value();
    if (rebuild_since) in.rebuild_duration = t - *rebuild_since;
    in.deadline_met = deadline_met;
    in.config_checksum = config_crc;
    in.calibration_checksum = calib_crc;
    // The arm answers the previous cycle's command in the status received now.
    if (arm.alive) arm.last_status = t;
    in.arm_status_present = arm.last_status.has_value();
    if (arm.last_status) {
      ArmStatus& a = in.arm;
      a.received_at = *arm.last_status;
      a.speed_level = arm.speed_level;
      const bool stop_cmd = arm.last_command == SafetyState::kStop || arm.last_command == SafetyState::kFault;
      a.stop_acknowledged = stop_cmd && !arm.ignores_stop;
      a.slow_acknowledged = arm.last_command == SafetyState::kSlow && !arm.ignores_slow;
      a.state = arm.reports_fault         ? ArmState::kFault
                : a.stop_acknowledged     ? ArmState::kStopped
                : a.slow_acknowledged     ? ArmState::kSlowed
                                          : ArmState::kRunning;
    }
    if (pending_reset) {
      in.reset = *pending_reset;
      pending_reset.reset();
    } else {
      in.reset = ResetRequest{reset_id_, ResetSource::kButton, {}};
    }
    in.internal_fault = internal_fault;
    in.output_fault = output_fault;
    return in;
  }

  const StepResult& step() {
    const MonitorInputs in = inputs();
    const MonoTime t = time_override.value_or(clock_.now());
    last_ = monitor_.step(state_, in, t);
    state_ = last_.state;
    if (arm.alive) arm.last_command = last_.decision.state;
    for (const Event& e : last_.events) all_events.push_back(e);
    return last_;
  }
  void advance() { clock_.advance(kStep); }

 private:
  static Monitor make_monitor(const MonitorConfig& cfg) {
    auto m = Monitor::create(cfg);
    if (!m) ADD_FAILURE() << "config rejected: " << m.error().message;
    return std::move(m).value();
  }

  Monitor monitor_;
  FakeClock clock_{at_ms(0)};
  MonitorState state_;
  StepResult last_;
  std::uint32_t reset_id_ = 0;
};

// One row of a scenario table. At `at` (ms since the table started, a multiple of 10) `act` runs, then the monitor steps; the
// expectations are checked at `at` and, when `until` is given, at every step up to and including `until`.
struct Row {
  Row(std::int64_t at_, std::function<void(Rig&)> act_, std::optional<SafetyState> state_ = {},
      std::optional<Cause> cause_ = {}, std::optional<std::int64_t> until_ = {}, std::function<void(Rig&)> check_ = {})
      : at(at_), act(std::move(act_)), state(state_), cause(cause_), until(until_), check(std::move(check_)) {}
  std::int64_t at;
  std::function<void(Rig&)> act;
  std::optional<SafetyState> state;
  std::optional<Cause> cause;
  std::optional<std::int64_t> until;
  std::function<void(Rig&)> check;  // extra expectations, run wherever state/cause are checked
};

inline void run_table(Rig& rig, const std::vector<Row>& rows) {
  std::int64_t end = 0;
  for (const Row& r : rows) {
    ASSERT_EQ(r.at % 10, 0) << "rows are on the 10 ms grid";
    end = std::max(end, r.until.value_or(r.at));
  }
  const std::int64_t t0 = rig.rel_ms();
  for (std::int64_t t = 0; t <= end; t += 10) {
    ASSERT_EQ(rig.rel_ms(), t0 + t);
    for (const Row& r : rows)
      if (r.at == t && r.act) r.act(rig);
    const StepResult& res = rig.step();
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const Row& r = rows[i];
      if (t < r.at || t > r.until.value_or(r.at)) continue;
      if (r.state) {
        EXPECT_EQ(res.decision.state, *r.state)
            << "row " << i << " at t=" << t << " ms: got " << to_string(res.decision.state) << " cause 0x"
            << std::hex << static_cast<unsigned>(res.decision.cause) << std::dec;
      }
      if (r.cause) {
        EXPECT_EQ(res.decision.cause, *r.cause)
            << "row " << i << " at t=" << t << " ms: got cause 0x" << std::hex
            << static_cast<unsigned>(res.decision.cause) << std::dec << " (" << cause_message(res.decision.cause)
            << ")";
      }
      if (r.check) r.check(rig);
    }
    rig.advance();
  }
}

// Brings a rig to RUN: complete evidence, then (unless automatic restart is configured) a reset for the start-up
// interlock once the start-up stop has lasted the minimum stop time. Returns the time in ms.
inline std::int64_t bring_to_run(Rig& rig) {
  const bool automatic = rig.monitor().config().restart.automatic_restart;
  for (int i = 0; i < 300; ++i) {
    rig.step();
    rig.advance();
    const Decision& d = rig.last().decision;
    if (d.state == SafetyState::kRun) break;
    if (!automatic && d.cause == Cause::kRestartInterlock && rig.rel_ms() >= 100) {
      rig.press_reset();
      rig.step();
      EXPECT_TRUE(rig.last().reset.accepted) << to_string(rig.last().reset.refusal);
      rig.advance();
      break;
    }
  }
  EXPECT_EQ(rig.last().decision.state, SafetyState::kRun);
  return rig.rel_ms();
}

}  // namespace safetyd::safety::test

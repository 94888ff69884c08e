// The daemon's pure rules on a fake clock: watchdog gating by per-stage heartbeats, READY=1 gating, the output
// cycle's freshness check and fault latch, and the panic hook that forces every output to STOP.
#include <gtest/gtest.h>

#include <cstdio>
#include <vector>

#include "core/panic.hpp"
#include "daemon/heartbeat.hpp"
#include "daemon/output_stage.hpp"
#include "drivers/gpio/fake_lines.hpp"
#include "drivers/gpio/gpio_stop_output.hpp"

namespace safetyd::daemon {
namespace {

using std::chrono::milliseconds;
using safety::Cause;
using safety::Decision;
using safety::SafetyState;

TEST(WatchdogGate, HealthyOnlyWhileEveryStageAdvances) {
  Heartbeats beats;
  const MonoTime t0 = MonoTime::from_seconds(100.0);
  WatchdogGate gate(beats, milliseconds(500), t0);
  auto beat_all = [&] {
    for (std::size_t i = 0; i < kStageCount; ++i) beats.beat(static_cast<Stage>(i));
  };
  // Every stage beats every 100 ms: healthy throughout.
  for (int k = 1; k <= 20; ++k) {
    beat_all();
    EXPECT_TRUE(gate.check(t0 + milliseconds(100 * k)).healthy) << k;
  }
  // From 2.0 s on, the perception stage is stuck; the others keep going.
  MonoTime t = t0 + milliseconds(2000);
  for (int k = 1; k <= 10; ++k) {
    for (Stage s : {Stage::kCapture, Stage::kDecision, Stage::kOutput, Stage::kService}) beats.beat(s);
    t = t0 + milliseconds(2000 + 100 * k);
    const auto v = gate.check(t);
    if (k <= 5) {
      EXPECT_TRUE(v.healthy) << "within the stall limit at k=" << k;
    } else {
      ASSERT_FALSE(v.healthy) << "stalled past the limit at k=" << k;
      EXPECT_EQ(v.stalled, Stage::kPerception);
      EXPECT_EQ(v.stalled_for, milliseconds(100 * k));
    }
  }
  // It recovers as soon as the stage beats again.
  beat_all();
  EXPECT_TRUE(gate.check(t + milliseconds(10)).healthy);
}

TEST(WatchdogGate, NothingBeatsMeansNoWatchdog) {
  Heartbeats beats;
  WatchdogGate gate(beats, milliseconds(200), MonoTime{});
  EXPECT_TRUE(gate.check(MonoTime{} + milliseconds(100)).healthy);
  EXPECT_FALSE(gate.check(MonoTime{} + milliseconds(300)).healthy);
}

TEST(ReadyGate, NeedsPairAndOutputsAndFiresOnce) {
  ReadyGate g;
  EXPECT_FALSE(g.take_ready());
  g.outputs_defined();
  EXPECT_FALSE(g.take_ready());  // outputs alone are not enough
  g.first_pair_processed();
  EXPECT_TRUE(g.take_ready());
  EXPECT_FALSE(g.take_ready());  // once
  ReadyGate h;
  h.first_pair_processed();
  EXPECT_FALSE(h.take_ready());  // a pair alone is not enough
}

Decision run_at(MonoTime t) {
  Decision d;
  d.state = SafetyState::kRun;
  d.cause = Cause::kNone;
  d.speed_percent = 100;
  d.min_distance_mm = 3000;
  d.made_at = t;
  return d;
}

TEST(SelectCommand, StopWithoutFreshDecision) {
  const MonoTime now = MonoTime::from_seconds(10.0);
  const Duration max_age = milliseconds(83);
  EXPECT_EQ(select_command(nullptr, now, max_age).state, SafetyState::kStop);
  EXPECT_EQ(select_command(nullptr, now, max_age).cause, Cause::kStartup);
  const Decision fresh = run_at(now - milliseconds(83));
  EXPECT_EQ(select_command(&fresh, now, max_age).state, SafetyState::kRun);  // exactly at the limit: still fresh
  const Decision stale = run_at(now - milliseconds(84));
  EXPECT_EQ(select_command(&stale, now, max_age).state, SafetyState::kStop);
  EXPECT_EQ(select_command(&stale, now, max_age).cause, Cause::kStaleDecision);
  const Decision future = run_at(now + milliseconds(1));  // a clock fault is not evidence
  EXPECT_EQ(select_command(&future, now, max_age).state, SafetyState::kStop);
}

class FakeOutput final : public drivers::StopOutput {
 public:
  Expected<void, drivers::OutputError> publish(const Decision& d) noexcept override {
    sent.push_back(d);
    if (fail) return unexpected(drivers::OutputError::kSendFailed);
    return {};
  }
  void force_stop() noexcept override { ++forced; }
  std::vector<Decision> sent;
  bool fail = false;
  int forced = 0;
};

TEST(OutputStage, PublishesToEveryChannelAndLatchesAFailure) {
  FakeOutput a, b;
  OutputStage stage({&a, &b, nullptr, nullptr}, 2, milliseconds(83));
  const MonoTime now = MonoTime::from_seconds(5.0);
  const Decision d = run_at(now);
  auto r = stage.cycle(&d, now);
  EXPECT_TRUE(r.all_ok);
  EXPECT_EQ(a.sent.back().state, SafetyState::kRun);
  EXPECT_EQ(b.sent.back().state, SafetyState::kRun);
  b.fail = true;
  r = stage.cycle(&d, now);
  EXPECT_FALSE(r.all_ok);
  // The healthy channel must not keep permitting motion on a decision the other channel missed.
  EXPECT_EQ(a.sent.back().state, SafetyState::kFault);
  EXPECT_EQ(a.sent.back().cause, Cause::kOutputFault);
  EXPECT_EQ(a.forced, 0);  // FAULT through publish(): a reset can release it (force_stop() could not)
  b.fail = false;
  r = stage.cycle(&d, now);  // latched until a reset clears it
  EXPECT_EQ(a.sent.back().state, SafetyState::kFault);
  stage.clear_output_fault();
  r = stage.cycle(&d, now);
  EXPECT_EQ(a.sent.back().state, SafetyState::kRun);
}

// Found in the VM (docs/hil.md, gpio_outputs_follow): after one channel failed, the stage used to force_stop() every
// channel, which holds a GPIO output de-energised for good: after the accepted reset the status said RUN while
// both permissions stayed 0. The real GPIO channel (fake lines with relay and contactor physics) must energise
// again once the reset cleared the stage's fault, and must stay off until then.
TEST(OutputStage, AChannelFailureIsReleasedByTheResetOnEveryChannel) {
  FakeClock clock(MonoTime::from_seconds(50.0));
  drivers::gpio::FakeGpioLines lines(clock);
  drivers::gpio::GpioStopOutput gpio(lines, drivers::gpio::DualChannelTiming{}, clock, milliseconds(83));
  FakeOutput can;
  OutputStage stage({&gpio, &can, nullptr, nullptr}, 2, milliseconds(83));
  auto run_cycles = [&](int n) {
    OutputStage::CycleResult r;
    for (int k = 0; k < n; ++k) {
      clock.advance(milliseconds(20));
      const Decision d = run_at(clock.now());
      r = stage.cycle(&d, clock.now());
    }
    return r;
  };
  auto r = run_cycles(50);  // 1 s: past the read-back settle and the contactor's response
  ASSERT_TRUE(r.all_ok);
  ASSERT_TRUE(lines.outputs().permission_a && lines.outputs().permission_b);

  can.fail = true;  // the CAN channel fails once
  r = run_cycles(1);
  EXPECT_FALSE(r.all_ok);
  EXPECT_EQ(r.sent.state, SafetyState::kFault);
  EXPECT_FALSE(lines.outputs().permission_a);
  EXPECT_FALSE(lines.outputs().permission_b);
  can.fail = false;
  r = run_cycles(50);  // healthy again, but latched until a reset
  EXPECT_EQ(r.sent.state, SafetyState::kFault);
  EXPECT_FALSE(lines.outputs().permission_a || lines.outputs().permission_b);

  stage.clear_output_fault();  // the accepted reset
  r = run_cycles(50);
  EXPECT_TRUE(r.all_ok);
  EXPECT_EQ(r.sent.state, SafetyState::kRun);
  EXPECT_TRUE(lines.outputs().permission_a);
  EXPECT_TRUE(lines.outputs().permission_b);
  EXPECT_EQ(gpio.fault(), drivers::gpio::GpioFault::kNone);
}

// force_stop() is for panic and shutdown: it holds the channel at STOP for good, and the channel says so on every
// later publish instead of reporting a healthy RUN.
TEST(OutputStage, AForcedChannelStaysStoppedAndReportsIt) {
  FakeClock clock(MonoTime::from_seconds(50.0));
  drivers::gpio::FakeGpioLines lines(clock);
  drivers::gpio::GpioStopOutput gpio(lines, drivers::gpio::DualChannelTiming{}, clock, milliseconds(83));
  OutputStage stage({&gpio, nullptr, nullptr, nullptr}, 1, milliseconds(83));
  for (int k = 0; k < 50; ++k) {
    clock.advance(milliseconds(20));
    const Decision d = run_at(clock.now());
    (void)stage.cycle(&d, clock.now());
  }
  ASSERT_TRUE(lines.outputs().permission_a);
  gpio.force_stop();
  EXPECT_FALSE(lines.outputs().permission_a || lines.outputs().permission_b);
  clock.advance(milliseconds(20));
  const Decision d = run_at(clock.now());
  // An error (here the read-back logic also sees the outputs dropped behind its back), never a healthy RUN.
  EXPECT_FALSE(gpio.publish(d).has_value());
  stage.clear_output_fault();
  for (int k = 0; k < 50; ++k) {
    clock.advance(milliseconds(20));
    const Decision e = run_at(clock.now());
    EXPECT_FALSE(stage.cycle(&e, clock.now()).all_ok);
  }
  EXPECT_FALSE(lines.outputs().permission_a || lines.outputs().permission_b);
}

TEST(OutputStage, StopAllOnShutdown) {
  FakeOutput a;
  OutputStage stage({&a, nullptr, nullptr, nullptr}, 1, milliseconds(83));
  stage.stop_all(MonoTime::from_seconds(1.0));
  ASSERT_FALSE(a.sent.empty());
  EXPECT_EQ(a.sent.back().state, SafetyState::kStop);
  EXPECT_EQ(a.sent.back().cause, Cause::kShutdown);
  EXPECT_EQ(a.forced, 1);
}

class PrintingOutput final : public drivers::StopOutput {
 public:
  Expected<void, drivers::OutputError> publish(const Decision&) noexcept override { return {}; }
  void force_stop() noexcept override { std::fputs("output forced to STOP\n", stderr); }
};

TEST(PanicHookDeathTest, PanicForcesEveryRegisteredOutputToStopFirst) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_DEATH(
      {
        static PrintingOutput out;
        if (!register_for_panic_stop(&out)) std::abort();
        safetyd::panic("test panic");
      },
      "output forced to STOP\n(.|\n)*PANIC.*test panic");
}

}  // namespace
}  // namespace safetyd::daemon

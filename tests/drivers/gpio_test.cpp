// Dual-channel GPIO logic and GpioStopOutput against a fake line set with relay/contactor delays and faults.
#include <gtest/gtest.h>

#include <chrono>

#include "drivers/gpio/dual_channel.hpp"
#include "drivers/gpio/fake_lines.hpp"
#include "drivers/gpio/gpio_stop_output.hpp"
#include "drivers/gpio/gpiod_lines.hpp"
#include "tests/support/alloc_counter.hpp"

namespace safetyd::drivers::gpio {
namespace {

using namespace std::chrono_literals;
using safety::SafetyState;

safety::Decision decision(SafetyState s, MonoTime at) {
  safety::Decision d;
  d.state = s;
  d.speed_percent = s == SafetyState::kRun ? 100 : (s == SafetyState::kSlow ? 30 : 0);
  d.made_at = at;
  return d;
}

class GpioOutput : public ::testing::Test {
 protected:
  // Publishes `s` every `period` for `duration`; returns the first error (if any).
  std::optional<OutputError> hold(SafetyState s, Duration duration, Duration period = 5ms) {
    std::optional<OutputError> first;
    for (Duration t{}; t < duration; t += period) {
      const auto r = output_.publish(decision(s, clock_.now()));
      if (!r && !first) first = r.error();
      clock_.advance(period);
    }
    return first;
  }

  FakeClock clock_{MonoTime::from_seconds(50.0)};
  FakeGpioLines lines_{clock_};
  DualChannelTiming timing_{};  // settle 20 ms, discrepancy 20 ms, EDM 300 ms, reset 0.12-4 s
  GpioStopOutput output_{lines_, timing_, clock_};
};

TEST_F(GpioOutput, StatesMapToBothChannelsAndTheSlowLine) {
  EXPECT_FALSE(hold(SafetyState::kStop, 50ms).has_value());
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
  EXPECT_FALSE(hold(SafetyState::kRun, 100ms).has_value());
  EXPECT_EQ(lines_.outputs(), (OutputLevels{true, true, true}));
  EXPECT_FALSE(hold(SafetyState::kSlow, 100ms).has_value());
  EXPECT_EQ(lines_.outputs(), (OutputLevels{true, true, false}));  // SLOW = full-speed line de-energised
  EXPECT_FALSE(hold(SafetyState::kStop, 100ms).has_value());
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
  EXPECT_FALSE(hold(SafetyState::kRun, 100ms).has_value());
  EXPECT_FALSE(hold(SafetyState::kFault, 100ms).has_value());
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
  EXPECT_EQ(output_.fault(), GpioFault::kNone);
}

TEST_F(GpioOutput, ReadBackStuckOnOneChannelIsAFault) {
  EXPECT_FALSE(hold(SafetyState::kRun, 100ms).has_value());
  lines_.stick_feedback_b(true);  // relay B welded
  const auto err = hold(SafetyState::kStop, 100ms);
  ASSERT_TRUE(err.has_value());
  EXPECT_EQ(*err, OutputError::kReadBackMismatch);
  EXPECT_EQ(output_.fault(), GpioFault::kReadBackB);
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
  // Latched: RUN is refused while the fault stands.
  EXPECT_TRUE(hold(SafetyState::kRun, 100ms).has_value());
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
}

TEST_F(GpioOutput, ReadBackThatNeverFollowsIsAFaultAfterTheSettleTime) {
  EXPECT_FALSE(hold(SafetyState::kStop, 50ms).has_value());
  lines_.stick_feedback_a(false);
  lines_.stick_feedback_b(false);  // feedback supply lost: both read de-energised
  (void)output_.publish(decision(SafetyState::kRun, clock_.now()));
  clock_.advance(timing_.readback_settle - 1ms);
  EXPECT_TRUE(output_.publish(decision(SafetyState::kRun, clock_.now())).has_value());  // within settle: fine
  clock_.advance(1ms);
  EXPECT_EQ(output_.publish(decision(SafetyState::kRun, clock_.now())).error(), OutputError::kReadBackMismatch);
  EXPECT_EQ(output_.fault(), GpioFault::kReadBackBoth);
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
}

TEST_F(GpioOutput, ChannelsDisagreeingLongerThanTheDiscrepancyTimeIsAFault) {
  DualChannelTiming t = timing_;
  t.readback_settle = 100ms;  // so that only the discrepancy check can fire first
  FakeGpioLines lines(clock_);
  GpioStopOutput out(lines, t, clock_);
  for (int i = 0; i < 10; ++i) {
    EXPECT_TRUE(out.publish(decision(SafetyState::kStop, clock_.now())).has_value());
    clock_.advance(5ms);
  }
  lines.stick_feedback_b(false);
  std::optional<OutputError> err;
  for (int i = 0; i < 10 && !err; ++i) {
    if (const auto r = out.publish(decision(SafetyState::kRun, clock_.now())); !r) err = r.error();
    clock_.advance(5ms);
  }
  ASSERT_TRUE(err.has_value());
  EXPECT_EQ(*err, OutputError::kChannelDiscrepancy);
  EXPECT_EQ(out.fault(), GpioFault::kChannelDiscrepancy);
}

TEST_F(GpioOutput, SlowLineReadBackIsChecked) {
  EXPECT_FALSE(hold(SafetyState::kRun, 100ms).has_value());
  lines_.stick_feedback_full_speed(true);
  const auto err = hold(SafetyState::kSlow, 100ms);
  ASSERT_TRUE(err.has_value());
  EXPECT_EQ(output_.fault(), GpioFault::kReadBackFullSpeed);
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
}

TEST_F(GpioOutput, EdmMustConfirmTheStopWithinTheDeclaredTime) {
  EXPECT_FALSE(hold(SafetyState::kRun, 100ms).has_value());
  lines_.stick_edm_released(false);  // contactor welded: never releases
  EXPECT_FALSE(hold(SafetyState::kStop, timing_.edm_confirm - 10ms).has_value());  // still within the time
  const auto err = hold(SafetyState::kStop, 50ms);
  ASSERT_TRUE(err.has_value());
  EXPECT_EQ(output_.fault(), GpioFault::kEdmStopTimeout);
}

TEST_F(GpioOutput, EdmConfirmingInTimeIsNoFault) {
  FakeGpioLines::Physics slow_contactor;
  slow_contactor.contactor_delay = timing_.edm_confirm - 20ms;
  FakeGpioLines lines(clock_, slow_contactor);
  GpioStopOutput out(lines, timing_, clock_);
  for (const SafetyState s : {SafetyState::kStop, SafetyState::kRun, SafetyState::kStop, SafetyState::kRun}) {
    for (int i = 0; i < 80; ++i) {
      EXPECT_TRUE(out.publish(decision(s, clock_.now())).has_value());
      clock_.advance(5ms);
    }
  }
  EXPECT_EQ(lines.outputs(), (OutputLevels{true, true, true}));
}

TEST_F(GpioOutput, EnergisingWaitsForTheArmToConfirmThePreviousStop) {
  EXPECT_FALSE(hold(SafetyState::kRun, 100ms).has_value());
  EXPECT_FALSE(hold(SafetyState::kStop, 10ms).has_value());  // contactor (40 ms) not yet released
  EXPECT_TRUE(output_.publish(decision(SafetyState::kRun, clock_.now())).has_value());
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);  // held off, not energised into an unconfirmed stop
  EXPECT_FALSE(hold(SafetyState::kRun, 100ms).has_value());
  EXPECT_EQ(lines_.outputs(), (OutputLevels{true, true, true}));
}

TEST_F(GpioOutput, ContactorNotPullingInIsAFault) {
  EXPECT_FALSE(hold(SafetyState::kStop, 50ms).has_value());
  lines_.stick_edm_released(true);  // contactor never closes
  const auto err = hold(SafetyState::kRun, timing_.edm_confirm + 50ms);
  ASSERT_TRUE(err.has_value());
  EXPECT_EQ(output_.fault(), GpioFault::kEdmEnergiseTimeout);
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
}

TEST_F(GpioOutput, ContactorClosingWhileStoppedIsAFault) {
  EXPECT_FALSE(hold(SafetyState::kStop, 100ms).has_value());
  lines_.stick_edm_released(false);
  const auto err = hold(SafetyState::kStop, 50ms);
  ASSERT_TRUE(err.has_value());
  EXPECT_EQ(output_.fault(), GpioFault::kEdmUnexpected);
}

TEST_F(GpioOutput, EnergisingWithAContactorThatDidNotReleaseIsRefused) {
  EXPECT_FALSE(hold(SafetyState::kStop, 100ms).has_value());
  lines_.stick_edm_released(false);  // closes now; the unexpected-closure filter needs 20 ms
  EXPECT_EQ(output_.publish(decision(SafetyState::kRun, clock_.now())).error(), OutputError::kReadBackMismatch);
  EXPECT_EQ(output_.fault(), GpioFault::kEdmNotReleased);
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
}

TEST_F(GpioOutput, DriverErrorsDeEnergiseBeforeReporting) {
  EXPECT_FALSE(hold(SafetyState::kRun, 100ms).has_value());
  const std::size_t before = lines_.de_energise_calls();
  lines_.fail_next_reads(1);
  EXPECT_EQ(output_.publish(decision(SafetyState::kRun, clock_.now())).error(), OutputError::kSendFailed);
  EXPECT_GT(lines_.de_energise_calls(), before);
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
  EXPECT_EQ(output_.fault(), GpioFault::kDriver);

  FakeGpioLines lines(clock_);
  GpioStopOutput out(lines, timing_, clock_);
  for (int i = 0; i < 20; ++i) {
    (void)out.publish(decision(SafetyState::kRun, clock_.now()));
    clock_.advance(5ms);
  }
  ASSERT_EQ(lines.outputs(), (OutputLevels{true, true, true}));
  lines.fail_next_sets(1);
  EXPECT_EQ(out.publish(decision(SafetyState::kRun, clock_.now())).error(), OutputError::kSendFailed);
  EXPECT_EQ(lines.outputs(), kAllDeEnergised);
  EXPECT_EQ(out.fault(), GpioFault::kDriver);
}

TEST_F(GpioOutput, ForceStopDeEnergisesAndLatches) {
  EXPECT_FALSE(hold(SafetyState::kRun, 100ms).has_value());
  output_.force_stop();
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
  EXPECT_TRUE(hold(SafetyState::kRun, 100ms).has_value());  // a forced channel never reports a healthy RUN
  EXPECT_EQ(lines_.outputs(), kAllDeEnergised);
  EXPECT_EQ(output_.publish(decision(SafetyState::kRun, clock_.now())).error(), OutputError::kForcedStop);
}

TEST_F(GpioOutput, StaleDecisionsAreExecutedAsStop) {
  FakeGpioLines lines(clock_);
  GpioStopOutput out(lines, timing_, clock_, 50ms);
  const safety::Decision run = decision(SafetyState::kRun, clock_.now());
  for (int i = 0; i < 8; ++i) {
    (void)out.publish(run);  // the same decision, republished while it ages
    clock_.advance(5ms);
  }
  EXPECT_EQ(lines.outputs(), (OutputLevels{true, true, true}));
  for (int i = 0; i < 4; ++i) {
    (void)out.publish(run);
    clock_.advance(5ms);
  }
  EXPECT_EQ(lines.outputs(), kAllDeEnergised);
}

// ---- Reset button ----------------------------------------------------------------------------------------------

class ResetPresses : public ::testing::Test {
 protected:
  // Presses for `held`, sampling every 5 ms; returns how many resets were accepted.
  int press(Duration held) {
    int accepted = 0;
    if (button_.update(t_, false)) ++accepted;
    t_ += 5ms;
    for (Duration d{}; d < held; d += 5ms) {
      if (button_.update(t_, true)) ++accepted;
      t_ += 5ms;
    }
    if (button_.update(t_, false)) ++accepted;
    t_ += 5ms;
    return accepted;
  }
  MonoTime t_ = MonoTime::from_seconds(1.0);
  ResetButton button_{120ms, 4s};
};

TEST_F(ResetPresses, OnlyPressesOfValidDurationCount) {
  EXPECT_EQ(press(50ms), 0);     // bounce / brush
  EXPECT_EQ(press(115ms), 0);    // just short
  EXPECT_EQ(press(120ms), 1);    // the minimum
  EXPECT_EQ(press(1s), 1);
  EXPECT_EQ(press(4s), 1);       // the maximum
  EXPECT_EQ(press(4100ms), 0);   // held too long: a stuck button or a deliberate bypass
  EXPECT_EQ(button_.rejected_short(), 2U);
  EXPECT_EQ(button_.rejected_long(), 1U);
}

TEST_F(ResetPresses, AButtonHeldAtStartNeverCounts) {
  for (int i = 0; i < 100; ++i) {
    EXPECT_FALSE(button_.update(t_, true));
    t_ += 5ms;
  }
  EXPECT_FALSE(button_.update(t_, false));  // its release is not a press
  t_ += 5ms;
  EXPECT_EQ(press(200ms), 1);
}

TEST_F(ResetPresses, StuckButtonIsReported) {
  (void)button_.update(t_, false);
  t_ += 5ms;
  for (int i = 0; i < 900; ++i) {
    (void)button_.update(t_, true);
    t_ += 5ms;
  }
  EXPECT_TRUE(button_.stuck(t_));
}

TEST_F(GpioOutput, ValidResetClearsALatchedFaultOnlyOnceEverythingReadsStopped) {
  EXPECT_FALSE(hold(SafetyState::kRun, 100ms).has_value());
  lines_.stick_feedback_a(true);
  EXPECT_TRUE(hold(SafetyState::kFault, 100ms).has_value());
  ASSERT_EQ(output_.fault(), GpioFault::kReadBackA);

  // A valid press while the relay is still welded: the monitor gets its reset, the channel fault stays.
  lines_.set_reset_pressed(true);
  (void)hold(SafetyState::kFault, 200ms);
  lines_.set_reset_pressed(false);
  (void)output_.publish(decision(SafetyState::kFault, clock_.now()));
  EXPECT_TRUE(output_.take_reset());
  EXPECT_FALSE(output_.take_reset());  // once per press
  EXPECT_EQ(output_.fault(), GpioFault::kReadBackA);

  // Repaired: the next valid press clears it, and RUN energises again.
  lines_.stick_feedback_a(std::nullopt);
  (void)hold(SafetyState::kFault, 50ms);
  lines_.set_reset_pressed(true);
  (void)hold(SafetyState::kFault, 200ms);
  lines_.set_reset_pressed(false);
  EXPECT_TRUE(output_.publish(decision(SafetyState::kFault, clock_.now())).has_value());
  EXPECT_TRUE(output_.take_reset());
  EXPECT_EQ(output_.fault(), GpioFault::kNone);
  EXPECT_FALSE(hold(SafetyState::kRun, 100ms).has_value());
  EXPECT_EQ(lines_.outputs(), (OutputLevels{true, true, true}));
}

TEST_F(GpioOutput, PublishDoesNotAllocate) {
  (void)hold(SafetyState::kRun, 50ms);
  test::AllocationScope scope;
  (void)hold(SafetyState::kSlow, 100ms);
  (void)hold(SafetyState::kStop, 100ms);
  EXPECT_EQ(scope.count(), 0U);
}

TEST(GpiodLinesOpen, AMissingChipIsAClearErrorNamingTheRole) {
  GpioLinesConfig c;
  c.permission_a.chip = "no-such-gpiochip-label";
  c.permission_a.offset = 0;
  const auto lines = GpiodLines::open(c);
  ASSERT_FALSE(lines.has_value());
  EXPECT_EQ(lines.error().code, GpioErrc::kChipOpen);
  EXPECT_NE(lines.error().message.find("no-such-gpiochip-label"), std::string::npos);

  GpioLinesConfig by_name;
  by_name.permission_a.name = "no-such-line-name";
  const auto l2 = GpiodLines::open(by_name);
  ASSERT_FALSE(l2.has_value());
  EXPECT_EQ(l2.error().code, GpioErrc::kLineLookup);
  EXPECT_NE(l2.error().message.find("permission_a"), std::string::npos);

  GpioLinesConfig empty;
  EXPECT_EQ(GpiodLines::open(empty).error().code, GpioErrc::kConfig);
}

}  // namespace
}  // namespace safetyd::drivers::gpio

// Monitor transitions as scenario tables on a fake clock: start-up, protective and warning fields, hysteresis,
// minimum stop time, restart interlock with manual and automatic restart, resets, field-set switching, events.
#include "safety/monitor.hpp"

#include <gtest/gtest.h>

#include "tests/safety/scenario_rig.hpp"

namespace safetyd::safety {
namespace {

using namespace std::chrono_literals;
using test::bring_to_run;
using test::Rig;
using test::Row;
using test::run_table;
using S = SafetyState;
using C = Cause;

auto refused(ResetRefusal why) {
  return [why](Rig& r) {
    EXPECT_TRUE(r.last().reset.handled);
    EXPECT_FALSE(r.last().reset.accepted);
    EXPECT_EQ(r.last().reset.refusal, why) << to_string(r.last().reset.refusal);
  };
}
auto accepted() {
  return [](Rig& r) {
    EXPECT_TRUE(r.last().reset.handled);
    EXPECT_TRUE(r.last().reset.accepted) << to_string(r.last().reset.refusal);
  };
}

MonitorConfig auto_restart(Duration clear) {
  MonitorConfig c = Rig::make_config();
  c.restart.automatic_restart = true;
  c.restart.automatic_restart_clear_time = clear;
  return c;
}

TEST(MonitorStartup, StopUntilCompleteEvidenceThenInterlockUntilReset) {
  Rig rig;
  run_table(rig, {
                     // Camera 0's first frame is processed at 20 ms, camera 1's at 25 ms: STOP before that.
                     {0, nullptr, S::kStop, C::kStartup, 20},
                     // Complete evidence: the start-up counts as a stop, the restart interlock holds.
                     {30, nullptr, S::kStop, C::kRestartInterlock, 200},
                     {50, [](Rig& r) { r.press_reset(); }, S::kStop, C::kRestartInterlock, {},
                      refused(ResetRefusal::kMinimumStopTime)},  // the start-up stop is a stop, too
                     {210, [](Rig& r) { r.press_reset(); }, S::kRun, C::kNone, {}, accepted()},
                     {220, nullptr, S::kRun, C::kNone, 400},
                 });
}

TEST(MonitorStartup, DefaultDecisionStopsTheArm) {
  const Decision d;
  EXPECT_EQ(d.state, S::kStop);
  EXPECT_EQ(d.speed_percent, 0);
}

TEST(MonitorStartup, NoRunWithoutFreshFramesFromBothCameras) {
  Rig rig;
  rig.cams[1].dead_from = test::at_ms(0);  // camera 1 never delivers
  run_table(rig, {
                     {0, nullptr, S::kStop, C::kStartup, 10000},
                     {500, [](Rig& r) { r.press_reset(); }, S::kStop, C::kStartup, {},
                      refused(ResetRefusal::kEvidenceIncomplete)},
                     // After the start-up grace time (10 s) the missing camera is a fault.
                     {10010, nullptr, S::kFault, C::kCameraTimeout},
                 });
}

TEST(MonitorStartup, NoRunWhileACameraFrameIsNotProcessed) {
  Rig rig;
  rig.cams[0].processed = false;  // frames arrive, but perception gives no result: no positive evidence
  run_table(rig, {
                     {0, nullptr, S::kStop, C::kStartup, 1000},
                     {500, [](Rig& r) { r.press_reset(); }, S::kStop, C::kStartup, {},
                      refused(ResetRefusal::kEvidenceIncomplete)},
                 });
}

TEST(MonitorStartup, NoRunWithoutTheChainsResult) {
  Rig rig;
  rig.evidence = false;  // both cameras fine, but no perception/stereo result for their pairs
  run_table(rig, {{0, nullptr, S::kStop, C::kStartup, 1000},
                  {300, [](Rig& r) { r.press_reset(); }, S::kStop, C::kStartup, {},
                   refused(ResetRefusal::kEvidenceIncomplete)}});
}

TEST(MonitorFields, ProtectiveStopAndRestartInterlock) {
  Rig rig;
  bring_to_run(rig);
  run_table(rig, {
                     {0, [](Rig& r) { r.person(1, 3.5); }, S::kRun, C::kNone},
                     // 2.1 m < 2.2 m (set 1, the arm at full speed): STOP in the same step.
                     {10, [](Rig& r) { r.person(1, 2.1); }, S::kStop, C::kProtectiveField, 90,
                      [](Rig& r) {
                        EXPECT_EQ(r.last().decision.track_id, 1);
                        EXPECT_EQ(r.last().decision.min_distance_mm, 2100);
                        EXPECT_EQ(r.last().decision.speed_percent, 0);
                        EXPECT_EQ(r.last().decision.field_set, 1);
                      }},
                     {50, [](Rig& r) { r.press_reset(); }, S::kStop, C::kProtectiveField, {},
                      refused(ResetRefusal::kPersonInField)},
                     // Out of the protective field (2.5 > 2.2 + 0.05): still STOP, the interlock needs a reset.
                     {100, [](Rig& r) { r.person(1, 2.5); }, S::kStop, C::kRestartInterlock, 300},
                     {310, [](Rig& r) { r.press_reset(); }, S::kSlow, C::kWarningField, 400, nullptr},
                     {410, [](Rig& r) { r.nobody(); }, S::kRun, C::kNone, 500},
                 });
}

TEST(MonitorFields, WarningFieldSlowsAndReleasesWithoutReset) {
  Rig rig;
  bring_to_run(rig);
  run_table(rig, {
                     {0, [](Rig& r) { r.person(4, 2.8); }, S::kSlow, C::kWarningField, 100,
                      [](Rig& r) {
                        EXPECT_EQ(r.last().decision.speed_percent, 30);
                        EXPECT_EQ(r.last().decision.track_id, 4);
                      }},
                     {110, [](Rig& r) { r.person(4, 3.2); }, S::kRun, C::kNone, 200,
                      [](Rig& r) { EXPECT_EQ(r.last().decision.speed_percent, 100); }},
                 });
}

TEST(MonitorFields, SingleCameraPersonIsJudgedByItsLowerBound) {
  Rig rig;
  bring_to_run(rig);
  run_table(rig, {{0,
                   [](Rig& r) {
                     r.person(9, 2.0, 1);
                     r.persons[0].distance_hi_m = std::numeric_limits<double>::infinity();  // far end unknown
                   },
                   S::kStop, C::kProtectiveField}});
}

TEST(MonitorFields, HysteresisOnTheWarningBoundary) {
  Rig rig;
  bring_to_run(rig);
  run_table(rig, {
                     {0, [](Rig& r) { r.person(1, 2.95); }, S::kSlow, C::kWarningField},
                     {50, [](Rig& r) { r.person(1, 3.03); }, S::kSlow, C::kWarningField, 100},  // < 3.00 + 0.05
                     {110, [](Rig& r) { r.person(1, 3.06); }, S::kRun, C::kNone},
                     {200, [](Rig& r) { r.person(1, 3.03); }, S::kRun, C::kNone},  // entering needs < 3.00
                     {210, [](Rig& r) { r.person(1, 2.99); }, S::kSlow, C::kWarningField},
                 });
}

TEST(MonitorFields, HysteresisOnTheProtectiveBoundary) {
  Rig rig(auto_restart(0ms));
  bring_to_run(rig);
  run_table(rig, {
                     {0, [](Rig& r) { r.person(1, 2.15); }, S::kStop, C::kProtectiveField},
                     {100, [](Rig& r) { r.person(1, 2.23); }, S::kStop, C::kProtectiveField, 200},  // < 2.25
                     {210, [](Rig& r) { r.person(1, 2.26); }, S::kSlow, C::kWarningField},
                 });
}

TEST(MonitorFields, MinimumStopTime) {
  Rig rig(auto_restart(0ms));
  bring_to_run(rig);
  run_table(rig, {
                     {10, [](Rig& r) { r.person(1, 2.0); }, S::kStop, C::kProtectiveField},
                     // Gone after one cycle: the stop is still held for 80 ms from its start.
                     {20, [](Rig& r) { r.nobody(); }, S::kStop, C::kMinimumStopTime, 80},
                     {90, nullptr, S::kRun, C::kNone},
                 });
}

TEST(MonitorFields, ResetRefusedDuringMinimumStopTime) {
  Rig rig;
  bring_to_run(rig);
  run_table(rig, {
                     {10, [](Rig& r) { r.person(1, 2.0); }, S::kStop, C::kProtectiveField},
                     {20, [](Rig& r) { r.nobody(); }, S::kStop, C::kRestartInterlock},
                     {40, [](Rig& r) { r.press_reset(); }, S::kStop, C::kRestartInterlock, {},
                      refused(ResetRefusal::kMinimumStopTime)},
                     {100, [](Rig& r) { r.press_reset(); }, S::kRun, C::kNone, {}, accepted()},
                 });
}

TEST(MonitorFields, AutomaticRestartAfterTheFieldHasBeenClearForTheConfiguredTime) {
  Rig rig(auto_restart(500ms));
  bring_to_run(rig);
  run_table(rig, {
                     {10, [](Rig& r) { r.person(1, 2.0); }, S::kStop, C::kProtectiveField},
                     {20, [](Rig& r) { r.nobody(); }, S::kStop, C::kRestartInterlock, 510},
                     {520, nullptr, S::kRun, C::kNone, 600},
                     // A second entry restarts the clear timer.
                     {700, [](Rig& r) { r.person(2, 1.0); }, S::kStop, C::kProtectiveField},
                     {710, [](Rig& r) { r.nobody(); }, S::kStop, C::kRestartInterlock},
                     {900, [](Rig& r) { r.person(2, 1.0); }, S::kStop, C::kProtectiveField},
                     {910, [](Rig& r) { r.nobody(); }, S::kStop, C::kRestartInterlock, 1400},
                     {1410, nullptr, S::kRun, C::kNone},
                 });
}

// A rebuilding background model (phase 1: frame differencing) does not see a person who stood still through the
// fault that caused the rebuild (a covered lens, a light switch), so it cannot confirm the field is clear: a reset
// is refused until the rebuild is over (session 9: people missed in the second after a cover cleared).
TEST(MonitorReset, RefusedWhileABackgroundModelRebuilds) {
  Rig rig;
  bring_to_run(rig);
  run_table(rig, {
                     {0, [](Rig& r) { r.internal_fault = true; }, S::kFault, C::kInternalPanic},
                     {10,
                      [](Rig& r) {
                        r.internal_fault = false;
                        r.rebuild_since = r.now();
                      },
                      S::kFault, C::kInternalPanic, 200},
                     {210, [](Rig& r) { r.press_reset(); }, S::kFault, C::kInternalPanic, {},
                      refused(ResetRefusal::kModelRebuilding)},
                     {220, [](Rig& r) { r.rebuild_since.reset(); }, S::kFault, C::kInternalPanic},
                     {230, [](Rig& r) { r.press_reset(); }, S::kRun, C::kNone, {}, accepted()},
                 });
}

// Automatic restart: the clear time does not run while a model rebuilds, and starts again when it is over.
TEST(MonitorFields, AutomaticRestartWaitsForTheRebuildToEnd) {
  Rig rig(auto_restart(500ms));
  bring_to_run(rig);
  run_table(rig, {
                     {10, [](Rig& r) { r.person(1, 2.0); }, S::kStop, C::kProtectiveField},
                     {20,
                      [](Rig& r) {
                        r.nobody();
                        r.rebuild_since = r.now();
                      },
                      S::kStop, C::kRestartInterlock, 1000},
                     {1010, [](Rig& r) { r.rebuild_since.reset(); }, S::kStop, C::kRestartInterlock, 1500},
                     {1510, nullptr, S::kRun, C::kNone},
                 });
}

TEST(MonitorFields, AutomaticRestartNeverClearsAFault) {
  Rig rig(auto_restart(0ms));
  bring_to_run(rig);
  run_table(rig, {
                     {0, [](Rig& r) { r.internal_fault = true; }, S::kFault, C::kInternalPanic},
                     {10, [](Rig& r) { r.internal_fault = false; }, S::kFault, C::kInternalPanic, 2000},
                     {2010, [](Rig& r) { r.press_reset(); }, S::kRun, C::kNone, {}, accepted()},
                 });
}

// Crash-latched restart (issue 8): the daemon found its run marker, so the previous run was killed or crashed. The
// start is latched like a fault: automatic restart (here with no clear time at all) never releases it, a reset
// with the field clear does.
TEST(MonitorCrashLatch, AbnormalPreviousRunIsLatchedUntilResetEvenWithAutomaticRestart) {
  Rig rig(auto_restart(0ms), StartCondition::kAfterAbnormalEnd);
  run_table(rig, {
                     {0, nullptr, S::kFault, C::kPreviousRunAbnormal, 5000},
                     {5010, [](Rig& r) { r.press_reset(); }, S::kRun, C::kNone, {}, accepted()},
                     {5020, nullptr, S::kRun, C::kNone, 6000},
                 });
}

// The same start without the marker: automatic restart releases the start-up stop by itself (the control case).
TEST(MonitorCrashLatch, CleanPreviousRunStartsWithoutAFault) {
  Rig rig(auto_restart(0ms), StartCondition::kClean);
  run_table(rig, {
                     {0, nullptr, S::kStop, C::kStartup},
                     {200, nullptr, S::kRun, C::kNone, 1000},
                 });
}

TEST(MonitorCrashLatch, ResetIsRefusedWhileSomeoneIsInTheProtectiveField) {
  Rig rig(auto_restart(0ms), StartCondition::kAfterAbnormalEnd);
  run_table(rig, {
                     {0, nullptr, S::kFault, C::kPreviousRunAbnormal},
                     {100, [](Rig& r) { r.person(1, 1.0); }, S::kFault, C::kPreviousRunAbnormal},
                     {200, [](Rig& r) { r.press_reset(); }, S::kFault, C::kPreviousRunAbnormal, {},
                      refused(ResetRefusal::kPersonInField)},
                     {210, nullptr, S::kFault, C::kPreviousRunAbnormal, 400},
                     {410, [](Rig& r) { r.nobody(); }, S::kFault, C::kPreviousRunAbnormal, 3000},
                     {3010, [](Rig& r) { r.press_reset(); }, S::kRun, C::kNone, {}, accepted()},
                 });
}

TEST(MonitorCrashLatch, TheFaultIsAnEventOfTheFirstStep) {
  Rig rig(Rig::make_config(), StartCondition::kAfterAbnormalEnd);
  run_table(rig, {{0, nullptr, S::kFault, C::kPreviousRunAbnormal}});
  ASSERT_FALSE(rig.all_events.empty());
  EXPECT_EQ(rig.all_events[0].kind, EventKind::kFaultRaised);
  EXPECT_EQ(rig.all_events[0].cause, C::kPreviousRunAbnormal);
  EXPECT_TRUE(rig.last().latched_faults.test(C::kPreviousRunAbnormal));
  // Present in the first step only: afterwards nothing is active, so a reset can release it.
  run_table(rig, {{0, nullptr, S::kFault, C::kPreviousRunAbnormal}});
  EXPECT_FALSE(rig.last().active_faults.any());
  EXPECT_STREQ(cause_message(C::kPreviousRunAbnormal), "previous run ended abnormally");
}

TEST(MonitorFields, MostSevereRequestWins) {
  {
    Rig rig;
    bring_to_run(rig);
    run_table(rig, {{0,
                     [](Rig& r) {
                       r.person(1, 1.0);
                       r.config_crc = 1;
                     },
                     S::kFault, C::kChecksumMismatch}});
  }
  {
    Rig rig;
    bring_to_run(rig);
    run_table(rig, {{0,
                     [](Rig& r) {
                       r.person(1, 2.9);
                       r.rebuild_since = r.now();
                     },
                     S::kSlow, C::kWarningField}});  // same severity: the first listed (field) is reported
  }
  {
    MonitorConfig c = Rig::make_config();
    c.rebuild_reaction = S::kStop;
    Rig rig(c);
    bring_to_run(rig);
    run_table(rig, {{0,
                     [](Rig& r) {
                       r.person(1, 2.9);
                       r.rebuild_since = r.now();
                     },
                     S::kStop, C::kBackgroundRebuild}});
  }
}

TEST(MonitorReset, ButtonPressDurationAndSourceAreChecked) {
  MonitorConfig c = Rig::make_config();
  c.restart.software_reset_allowed = false;
  Rig rig(c);
  run_table(rig, {
                     {100, [](Rig& r) { r.press_reset(50ms); }, S::kStop, C::kRestartInterlock, {},
                      refused(ResetRefusal::kPressTooShort)},
                     {110, [](Rig& r) { r.press_reset(30s); }, S::kStop, C::kRestartInterlock, {},
                      refused(ResetRefusal::kPressTooLong)},
                     {120, [](Rig& r) { r.software_reset(); }, S::kStop, C::kRestartInterlock, {},
                      refused(ResetRefusal::kSourceNotAllowed)},
                     {130, [](Rig& r) { r.press_reset(300ms); }, S::kRun, C::kNone, {}, accepted()},
                     {140, [](Rig& r) { r.press_reset(); }, S::kRun, C::kNone, {},
                      refused(ResetRefusal::kNotNeeded)},
                 });
}

TEST(MonitorReset, SoftwareResetWhenAllowed) {
  Rig rig;
  run_table(rig, {{100, [](Rig& r) { r.software_reset(); }, S::kRun, C::kNone, {}, accepted()}});
}

TEST(MonitorReset, ARequestIsHandledOnce) {
  Rig rig;
  bring_to_run(rig);
  rig.person(1, 2.0);
  rig.step();
  rig.advance();
  rig.nobody();
  rig.step();  // STOP, interlock
  rig.advance();
  // The same request id stays in the inputs for many steps (as it would when the daemon does not clear it):
  // only its first appearance counts.
  rig.step();
  EXPECT_FALSE(rig.last().reset.handled);
  EXPECT_EQ(rig.last().decision.cause, C::kRestartInterlock);
}

TEST(MonitorFieldSets, LowerSpeedLevelTakesEffectOnlyAfterConfirmation) {
  Rig rig;  // the arm reports level 1 (full speed): set 1 (2.2 m / 3.0 m)
  bring_to_run(rig);
  run_table(rig, {
                     {0, [](Rig& r) { r.person(1, 2.5); }, S::kSlow, C::kWarningField, {},
                      [](Rig& r) { EXPECT_EQ(r.last().decision.field_set, 1); }},
                     // Level 0 reported: both sets are evaluated until it has been reported for 100 ms.
                     {10, [](Rig& r) { r.arm.speed_level = 0; }, S::kSlow, C::kWarningField, 100,
                      [](Rig& r) { EXPECT_EQ(r.last().decision.field_set, 1); }},
                     // Set 0 (1.6 m / 2.4 m + 0.05 m hysteresis): 2.5 m is clear.
                     {110, nullptr, S::kRun, C::kNone, 200,
                      [](Rig& r) { EXPECT_EQ(r.last().decision.field_set, 0); }},
                     // Back to full speed: the more protective set applies in the same step.
                     {210, [](Rig& r) { r.arm.speed_level = 1; }, S::kSlow, C::kWarningField, {},
                      [](Rig& r) { EXPECT_EQ(r.last().decision.field_set, 1); }},
                 });
}

TEST(MonitorFieldSets, PendingSwitchKeepsTheLargerFieldsActive) {
  Rig rig;
  bring_to_run(rig);
  run_table(rig, {
                     {0, [](Rig& r) { r.arm.speed_level = 0; }, S::kRun, C::kNone},
                     // 2.0 m: inside set 1's protective field (2.2 m), only in set 0's warning field (2.4 m).
                     {50, [](Rig& r) { r.person(1, 2.0); }, S::kStop, C::kProtectiveField},
                 });
}

TEST(MonitorFieldSets, UnknownSpeedLevelIsAFault) {
  Rig rig;
  bring_to_run(rig);
  run_table(rig, {{0, [](Rig& r) { r.arm.speed_level = 7; }, S::kFault, C::kBadInput}});
}

TEST(MonitorEvents, TransitionsAndFaultsAreEvents) {
  Rig rig;
  bring_to_run(rig);
  rig.all_events.clear();
  run_table(rig, {
                     {0, [](Rig& r) { r.person(3, 2.1); }, S::kStop, C::kProtectiveField},
                     {10, [](Rig& r) { r.cams[0].mean = 1.0; }, S::kFault, C::kCoveredLens},
                 });
  ASSERT_GE(rig.all_events.size(), 3U);
  const Event& stop = rig.all_events[0];
  EXPECT_EQ(stop.kind, EventKind::kTransition);
  EXPECT_EQ(stop.from, S::kRun);
  EXPECT_EQ(stop.to, S::kStop);
  EXPECT_EQ(stop.cause, C::kProtectiveField);
  EXPECT_EQ(stop.track_id, 3);
  EXPECT_EQ(stop.distance_mm, 2100);
  EXPECT_EQ(stop.field_set, 1);
  const Event& raised = rig.all_events[1];
  EXPECT_EQ(raised.kind, EventKind::kFaultRaised);
  EXPECT_EQ(raised.cause, C::kCoveredLens);
  EXPECT_EQ(raised.at - stop.at, 10ms);
  const Event& fault = rig.all_events[2];
  EXPECT_EQ(fault.kind, EventKind::kTransition);
  EXPECT_EQ(fault.to, S::kFault);
}

TEST(MonitorConfigValidation, RefusesBadRestartSettings) {
  MonitorConfig c = Rig::make_config();
  c.restart.reset_press_min = 6s;  // > max
  EXPECT_FALSE(Monitor::create(c).has_value());
  c = Rig::make_config();
  c.rebuild_reaction = S::kRun;
  EXPECT_FALSE(Monitor::create(c).has_value());
}

}  // namespace
}  // namespace safetyd::safety

// The decision log format (safety/decision_log.hpp): what is encoded decodes to the same bytes, a replay of an
// untouched log reproduces every step, and a tampered, truncated or corrupt log is reported, never accepted.
// The inputs are a scripted approach driven through the real monitor (default_monitor_config, docs/safety.md).
#include <gtest/gtest.h>

#include <vector>

#include "safety/decision_log.hpp"
#include "safety/monitor.hpp"

namespace safetyd::safety {
namespace {

struct Recorded {
  DecisionLogHeader header;
  std::vector<StepRecord> records;
  std::vector<std::uint8_t> bytes;
};

// 3 s at 30 steps/s: complete evidence, then a person walking from 4 m to 0.5 m and back out, arm acknowledging.
Recorded record_scripted_run() {
  Recorded r;
  r.header.config_checksum = 0x0123456789abcdefULL;
  r.header.calibration_checksum = 0x89abcdefU;
  r.header.monitor = default_monitor_config();
  auto mon = Monitor::create(r.header.monitor);
  EXPECT_TRUE(mon.has_value());
  MonitorState st = mon->initial_state();
  MonitorInputs in;
  SafetyState commanded = SafetyState::kStop;
  for (int k = 0; k < 90; ++k) {
    const MonoTime now = MonoTime::from_ns(1'000'000'000LL + k * 33'333'333LL);
    for (std::size_t c = 0; c < kCameraCount; ++c) {
      auto& cam = in.cameras[c];
      cam.present = true;
      cam.sequence = static_cast<std::uint64_t>(k + 1);
      cam.captured_at = now;
      cam.processed_ok = true;
      cam.health_ok = true;
      cam.health.mean_luma = 120.0;
      cam.health.contrast = 30.0;
      cam.health.signature = static_cast<std::uint64_t>(k * 7919 + static_cast<int>(c));
      cam.health.samples = 1000;
      in.pair_captured_at[c] = now;
    }
    in.evidence_valid = true;
    in.deadline_met = true;
    in.persons.clear();
    if (k >= 20 && k < 80) {
      PersonInput p;
      p.track_id = 3;
      const double d = k < 50 ? 4.0 - 0.12 * (k - 20) : 0.5 + 0.12 * (k - 50);
      p.distance_lo_m = d;
      p.distance_hi_m = d + 0.3;
      p.cameras = 2;
      (void)in.persons.push_back(p);
    }
    in.config_checksum = r.header.monitor.diagnostics.expected_config_checksum;
    in.calibration_checksum = r.header.monitor.diagnostics.expected_calibration_checksum;
    in.arm_status_present = true;
    in.arm.speed_level = 1;
    in.arm.received_at = now;
    const bool stopped = commanded == SafetyState::kStop || commanded == SafetyState::kFault;
    in.arm.state = stopped ? ArmState::kStopped : commanded == SafetyState::kSlow ? ArmState::kSlowed : ArmState::kRunning;
    in.arm.stop_acknowledged = stopped;
    in.arm.slow_acknowledged = commanded == SafetyState::kSlow;
    if (k == 85) {  // an operator's reset once the person has left
      in.reset.id += 1;
      in.reset.source = ResetSource::kSoftware;
    }
    const StepResult res = mon->step(st, in, now);
    StepRecord rec;
    rec.step = static_cast<std::uint64_t>(k);
    rec.kind = k == 85 ? StepKind::kReset : StepKind::kFrame;
    rec.now = now;
    rec.prev = st;
    rec.in = in;
    rec.out = outcome_of(res);
    r.records.push_back(rec);
    st = res.state;
    commanded = res.decision.state;
  }
  encode_header(r.header, r.bytes);
  for (const auto& rec : r.records) encode_record(rec, r.bytes);
  return r;
}

std::vector<std::uint8_t> encode_all(const DecodedLog& log) {
  std::vector<std::uint8_t> out;
  encode_header(log.header, out);
  for (const auto& rec : log.records) encode_record(rec, out);
  return out;
}

TEST(DecisionLog, DecodesToTheSameBytesAndReplaysWithoutDifference) {
  const Recorded r = record_scripted_run();
  auto log = decode_log(r.bytes);
  ASSERT_TRUE(log.has_value()) << log.error().message;
  ASSERT_EQ(log->records.size(), 90U);
  EXPECT_EQ(log->header.config_checksum, r.header.config_checksum);
  EXPECT_EQ(encode_all(*log), r.bytes);  // every field survives, bit for bit
  // The scripted approach reaches STOP (0.5 m is inside every default protective field): the log is not trivial.
  bool stopped = false;
  for (const auto& rec : log->records) stopped = stopped || rec.out.decision.cause == Cause::kProtectiveField;
  EXPECT_TRUE(stopped);
  auto mon = Monitor::create(log->header.monitor);
  ASSERT_TRUE(mon.has_value());
  const ReplayReport rep = replay_log(*mon, *log);
  EXPECT_EQ(rep.steps, 90U);
  EXPECT_TRUE(rep.differences.empty()) << rep.differences.front().diff.field;
}

TEST(DecisionLog, ATamperedDecisionOrInputIsReportedWithItsStepAndField) {
  const Recorded r = record_scripted_run();
  auto log = decode_log(r.bytes);
  ASSERT_TRUE(log.has_value());
  auto mon = Monitor::create(log->header.monitor);
  ASSERT_TRUE(mon.has_value());

  DecodedLog t1 = *log;  // the recorded decision says RUN where the monitor said something else
  t1.records[40].out.decision.state = SafetyState::kRun;
  t1.records[40].out.decision.speed_percent = 100;
  auto d1 = decode_log(encode_all(t1));
  ASSERT_TRUE(d1.has_value());
  const ReplayReport rep1 = replay_log(*mon, *d1);
  ASSERT_FALSE(rep1.differences.empty());
  EXPECT_EQ(rep1.differences.front().step, 40U);
  EXPECT_EQ(rep1.differences.front().diff.field, "out.decision.state");
  EXPECT_EQ(rep1.differences.front().diff.recorded, "RUN");

  DecodedLog t2 = *log;  // a person's distance edited: the recorded decision no longer follows from the inputs
  ASSERT_FALSE(t2.records[45].in.persons.empty());
  t2.records[45].in.persons[0].distance_lo_m = 10.0;
  auto d2 = decode_log(encode_all(t2));
  ASSERT_TRUE(d2.has_value());
  const ReplayReport rep2 = replay_log(*mon, *d2);
  ASSERT_FALSE(rep2.differences.empty());
  EXPECT_EQ(rep2.differences.front().step, 45U);

  DecodedLog t3 = *log;  // a recorded state that does not follow from the previous step
  t3.records[60].prev.interlock = !t3.records[60].prev.interlock;
  auto d3 = decode_log(encode_all(t3));
  ASSERT_TRUE(d3.has_value());
  const ReplayReport rep3 = replay_log(*mon, *d3);
  ASSERT_FALSE(rep3.differences.empty());
  EXPECT_EQ(rep3.differences.front().diff.field, "prev.interlock");
}

TEST(DecisionLog, TruncatedCorruptOrForeignLogsAreClearErrors) {
  const Recorded r = record_scripted_run();
  std::vector<std::uint8_t> cut(r.bytes.begin(), r.bytes.end() - 100);
  auto a = decode_log(cut);
  ASSERT_FALSE(a.has_value());
  EXPECT_NE(a.error().message.find("record 89: truncated"), std::string::npos) << a.error().message;

  std::vector<std::uint8_t> flipped = r.bytes;
  flipped[flipped.size() / 2] ^= 0x10;
  auto b = decode_log(flipped);
  ASSERT_FALSE(b.has_value());
  EXPECT_NE(b.error().message.find("check mismatch"), std::string::npos) << b.error().message;

  std::vector<std::uint8_t> foreign = {'%', 'Y', 'A', 'M', 'L', ':', '1', '.', '0', '\n', 'x', 'y'};
  auto c = decode_log(foreign);
  ASSERT_FALSE(c.has_value());
  EXPECT_NE(c.error().message.find("not a safetyd decision log"), std::string::npos);

  std::vector<std::uint8_t> future = r.bytes;
  future[8] = 2;  // version 2
  auto d = decode_log(future);
  ASSERT_FALSE(d.has_value());
  EXPECT_NE(d.error().message.find("version 2"), std::string::npos);

  auto e = decode_log(std::span<const std::uint8_t>(r.bytes.data(), 20));
  ASSERT_FALSE(e.has_value());
  EXPECT_NE(e.error().message.find("header: truncated"), std::string::npos) << e.error().message;
}

}  // namespace
}  // namespace safetyd::safety

// Every row of the black-channel error table (docs/protocol.md) injected into the consumer, each detected by the
// measure the table names, and each leaving the consumer's output at STOP.
#include <gtest/gtest.h>

#include <chrono>
#include <vector>

#include "drivers/can/protocol.hpp"
#include "drivers/can/receivers.hpp"
#include "drivers/can/validator.hpp"
#include "tests/support/alloc_counter.hpp"

namespace safetyd::drivers::can {
namespace {

using namespace std::chrono_literals;
using safety::SafetyState;

constexpr Duration kFrameGap = 100us;  // between frames of one transmission
constexpr Duration kCycle = 20ms;

SafetyCommandMsg run_command(std::uint32_t checksum = 0xC0FFEE) {
  SafetyCommandMsg m;
  m.command = SafetyState::kRun;
  m.speed_percent = 100;
  m.min_distance_mm = 3000;
  m.config_checksum = checksum;
  m.cause = safety::Cause::kNone;
  return m;
}

std::array<CanFrame, kCommandFrames> command_frames(const ProtocolConfig& c, std::uint8_t counter,
                                                    const SafetyCommandMsg& m = run_command()) {
  return build_group_frames(c, Group::kCommand, encode_command(m).value(), counter);
}

class CommandConsumer : public ::testing::Test {
 protected:
  RxFrame rx(const CanFrame& f) {
    RxFrame r;
    r.frame = f;
    r.rx_time = now_;
    return r;
  }
  // Feeds one frame at the current time and advances by the frame gap.
  FeedOutcome feed(const CanFrame& f) {
    const FeedOutcome o = receiver_.feed(rx(f));
    now_ += kFrameGap;
    return o;
  }
  // Feeds frames; returns the first error (kNone if none).
  template <class Frames>
  LinkErrc feed_all(const Frames& frames) {
    LinkErrc first = LinkErrc::kNone;
    for (const CanFrame& f : frames) {
      const FeedOutcome o = feed(f);
      if (o.kind == FeedKind::kError && first == LinkErrc::kNone) first = o.error;
    }
    return first;
  }
  // One cycle: poll at the cycle boundary, then a complete transmission.
  LinkErrc cycle(std::uint8_t counter) {
    const LinkErrc p = receiver_.poll(now_);
    const LinkErrc f = feed_all(command_frames(config_, counter));
    advance_to_next_cycle();
    return p != LinkErrc::kNone ? p : f;
  }
  void advance_to_next_cycle() { now_ = cycle_start_ = cycle_start_ + kCycle; }
  // Runs the link to a healthy RUN state with counters 0..n-1.
  void establish(std::uint8_t n = 3) {
    for (std::uint8_t i = 0; i < n; ++i) ASSERT_EQ(cycle(i), LinkErrc::kNone);
    ASSERT_TRUE(receiver_.healthy());
    ASSERT_EQ(receiver_.effective().command, SafetyState::kRun);
  }
  void expect_stop_output() {
    EXPECT_FALSE(receiver_.healthy());
    EXPECT_EQ(receiver_.effective().command, SafetyState::kStop);
    EXPECT_EQ(receiver_.effective().speed_percent, 0);
  }

  ProtocolConfig config_{};
  MonoTime start_ = MonoTime::from_seconds(10.0);
  MonoTime now_ = start_;
  MonoTime cycle_start_ = start_;
  CommandReceiver receiver_{config_, std::uint32_t{0xC0FFEE}, start_};
};

TEST_F(CommandConsumer, NominalStreamIsHealthyAfterResyncAndStaysSo) {
  EXPECT_EQ(receiver_.effective().command, SafetyState::kStop);  // nothing received yet
  EXPECT_EQ(cycle(250), LinkErrc::kNone);
  EXPECT_FALSE(receiver_.healthy());  // resync_groups = 2
  EXPECT_EQ(receiver_.effective().command, SafetyState::kStop);
  for (int i = 1; i < 300; ++i) {  // wraps 255 -> 0
    EXPECT_EQ(cycle(static_cast<std::uint8_t>(250 + i)), LinkErrc::kNone) << i;
    EXPECT_TRUE(receiver_.healthy());
  }
  EXPECT_EQ(receiver_.effective().command, SafetyState::kRun);
  EXPECT_EQ(receiver_.effective().min_distance_mm, 3000);
  EXPECT_EQ(receiver_.validator().total_errors(), 0U);
}

// ---- Corruption: inverted copy, CRC -----------------------------------------------------------------------------

TEST_F(CommandConsumer, CorruptionOfOneCopyIsCaughtByTheInvertedCopy) {
  establish();
  auto frames = command_frames(config_, 3);
  frames[0].data[4] = static_cast<std::uint8_t>(frames[0].data[4] ^ 0x10U);  // one bit in the normal frame
  EXPECT_EQ(feed_all(frames), LinkErrc::kInvertedMismatch);
  expect_stop_output();
}

TEST_F(CommandConsumer, ConsistentCorruptionOfBothCopiesIsCaughtByTheCrc) {
  establish();
  auto frames = command_frames(config_, 3);
  frames[0].data[4] = static_cast<std::uint8_t>(frames[0].data[4] ^ 0x10U);
  frames[1].data[4] = static_cast<std::uint8_t>(frames[1].data[4] ^ 0x10U);  // the copies still agree
  EXPECT_EQ(feed_all(frames), LinkErrc::kCrc);
  expect_stop_output();
}

// ---- Repetition: counter ----------------------------------------------------------------------------------------

TEST_F(CommandConsumer, RepetitionIsCaughtByTheCounter) {
  establish();
  EXPECT_EQ(feed_all(command_frames(config_, 2)), LinkErrc::kRepeated);  // the last transmission again
  expect_stop_output();
}

// ---- Loss: counter, pairing, SRVT, SCT --------------------------------------------------------------------------

TEST_F(CommandConsumer, LossOfATransmissionIsCaughtByTheCounter) {
  establish();
  EXPECT_EQ(cycle(4), LinkErrc::kCounterJump);  // 3 never arrived
  expect_stop_output();
}

TEST_F(CommandConsumer, LossOfTheStreamIsCaughtBySct) {
  establish();
  const MonoTime last = now_ - kCycle + 5 * kFrameGap;  // the completing frame of the last transmission
  EXPECT_EQ(receiver_.poll(last + config_.sct), LinkErrc::kNone);  // exactly SCT: still valid
  EXPECT_TRUE(receiver_.healthy());
  EXPECT_EQ(receiver_.poll(last + config_.sct + 1ms), LinkErrc::kSctTimeout);
  expect_stop_output();
  EXPECT_EQ(receiver_.poll(last + config_.sct + 30ms), LinkErrc::kNone);  // reported once per outage
}

// After the stream was lost (SCT), a producer that restarted begins a new counter sequence anywhere, here one
// that would read as "backwards" against the old one: it is a new reference, and the link is trusted again after
// resync_groups clean groups of it, exactly as at start-up (NominalStreamIsHealthyAfterResyncAndStaysSo).
TEST_F(CommandConsumer, AfterLossOfTheStreamANewCounterSequenceResyncs) {
  establish(100);  // the old producer's counter ended at 99
  now_ += config_.sct + 10ms;
  EXPECT_EQ(receiver_.poll(now_), LinkErrc::kSctTimeout);
  cycle_start_ = now_;
  EXPECT_EQ(cycle(0), LinkErrc::kNone);  // the restarted producer's first transmission: 0 - 99 is "backwards"
  expect_stop_output();                  // one group is not enough
  EXPECT_EQ(cycle(1), LinkErrc::kNone);
  EXPECT_TRUE(receiver_.healthy());
  EXPECT_EQ(receiver_.effective().command, SafetyState::kRun);
  EXPECT_EQ(receiver_.validator().error_count(LinkErrc::kCounterBackwards), 0U);
}

// While the stream is alive the counter reference holds: a sequence starting again at 0 is an error.
TEST_F(CommandConsumer, WithinSctACounterStartingAgainIsBackwards) {
  establish(100);
  EXPECT_EQ(cycle(0), LinkErrc::kCounterBackwards);
  expect_stop_output();
}

TEST_F(CommandConsumer, NoLinkAtAllIsCaughtBySctFromStart) {
  EXPECT_EQ(receiver_.poll(start_ + config_.sct + 1ms), LinkErrc::kSctTimeout);
  expect_stop_output();
}

TEST_F(CommandConsumer, LossOfAnInvertedCopyIsCaughtByPairing) {
  establish();
  const auto frames = command_frames(config_, 3);
  EXPECT_EQ(feed(frames[0]).kind, FeedKind::kAccepted);
  // frames[1] lost; the next normal frame of the same message arrives
  const auto next = command_frames(config_, 4);
  const FeedOutcome o = feed(next[0]);
  EXPECT_EQ(o.kind, FeedKind::kError);
  EXPECT_EQ(o.error, LinkErrc::kMissingInverted);
  expect_stop_output();
}

TEST_F(CommandConsumer, LossOfTheLastInvertedCopyIsCaughtBySrvt) {
  establish();
  const auto frames = command_frames(config_, 3);
  for (std::size_t i = 0; i < 5; ++i) EXPECT_NE(feed(frames[i]).kind, FeedKind::kError);
  const MonoTime normal_at = now_ - kFrameGap;
  EXPECT_EQ(receiver_.poll(normal_at + config_.srvt), LinkErrc::kNone);
  EXPECT_EQ(receiver_.poll(normal_at + config_.srvt + 1ms), LinkErrc::kSrvtExceeded);
  expect_stop_output();
}

TEST_F(CommandConsumer, LossOfANormalCopyIsCaughtByPairing) {
  establish();
  const auto frames = command_frames(config_, 3);
  const FeedOutcome o = feed(frames[1]);  // the inverted copy alone
  EXPECT_EQ(o.error, LinkErrc::kUnpairedInverted);
  expect_stop_output();
}

TEST_F(CommandConsumer, LossOfOneMemberIsCaughtByTheGroupCheck) {
  establish();
  auto frames = command_frames(config_, 3);
  // SafetyDiag (member 2) of transmission 3 lost entirely.
  for (std::size_t i = 0; i < 4; ++i) EXPECT_NE(feed(frames[i]).kind, FeedKind::kError);
  advance_to_next_cycle();
  EXPECT_EQ(feed_all(command_frames(config_, 4)), LinkErrc::kGroupIncomplete);
  expect_stop_output();
}

// ---- Insertion: pairing, counter --------------------------------------------------------------------------------

TEST_F(CommandConsumer, InsertedFrameBetweenTheCopiesIsCaughtByPairing) {
  establish();
  const auto old = command_frames(config_, 1);
  const auto frames = command_frames(config_, 3);
  EXPECT_EQ(feed(frames[0]).kind, FeedKind::kAccepted);
  EXPECT_EQ(feed(old[0]).error, LinkErrc::kMissingInverted);  // an extra normal frame on the identifier
  expect_stop_output();
}

TEST_F(CommandConsumer, InsertedWellFormedTransmissionOutOfSequenceIsCaughtByTheCounter) {
  establish();
  EXPECT_EQ(feed_all(command_frames(config_, 40)), LinkErrc::kCounterJump);
  expect_stop_output();
}

TEST_F(CommandConsumer, InsertedTransmissionWithTheNextCounterMakesTheRealOneARepetition) {
  establish();
  EXPECT_EQ(feed_all(command_frames(config_, 3)), LinkErrc::kNone);  // the inserted one passes as valid ...
  EXPECT_EQ(feed_all(command_frames(config_, 3)), LinkErrc::kRepeated);  // ... the genuine one then collides
  expect_stop_output();
}

// ---- Incorrect sequence: counter, group order -------------------------------------------------------------------

TEST_F(CommandConsumer, SwappedTransmissionsAreCaughtByTheCounter) {
  establish();
  EXPECT_EQ(feed_all(command_frames(config_, 4)), LinkErrc::kCounterJump);
  EXPECT_EQ(feed_all(command_frames(config_, 3)), LinkErrc::kCounterBackwards);
  expect_stop_output();
}

TEST_F(CommandConsumer, MembersOutOfOrderAreCaughtByTheGroupCheck) {
  establish();
  const auto f = command_frames(config_, 3);
  const std::array<CanFrame, 6> swapped{f[0], f[1], f[4], f[5], f[2], f[3]};
  EXPECT_EQ(feed_all(swapped), LinkErrc::kGroupIncomplete);
  expect_stop_output();
}

TEST_F(CommandConsumer, InvertedBeforeNormalIsCaughtByPairing) {
  establish();
  const auto f = command_frames(config_, 3);
  EXPECT_EQ(feed(f[1]).error, LinkErrc::kUnpairedInverted);
  expect_stop_output();
}

// ---- Delay: SRVT, SCT -------------------------------------------------------------------------------------------

TEST_F(CommandConsumer, InvertedCopyLaterThanSrvtIsCaughtBySrvt) {
  establish();
  const auto f = command_frames(config_, 3);
  EXPECT_EQ(feed(f[0]).kind, FeedKind::kAccepted);
  now_ += config_.srvt;  // + the frame gap already added: beyond SRVT
  EXPECT_EQ(feed(f[1]).error, LinkErrc::kSrvtExceeded);
  expect_stop_output();
}

TEST_F(CommandConsumer, SrvtIsMeasuredOnKernelTimestampsWhenBothFramesHaveThem) {
  establish();
  const auto f = command_frames(config_, 3);
  // Read late by the process (scheduling), but on the bus 200 us apart: valid.
  RxFrame a = rx(f[0]);
  a.kernel_ns = 5'000'000'000;
  RxFrame b = rx(f[1]);
  b.rx_time = a.rx_time + 30ms;
  b.kernel_ns = a.kernel_ns + 200'000;
  EXPECT_EQ(receiver_.feed(a).kind, FeedKind::kAccepted);
  EXPECT_EQ(receiver_.feed(b).kind, FeedKind::kAccepted);
  // And the other way round: read promptly but 15 ms apart on the bus (hardware clock wins over kernel).
  RxFrame c = rx(f[2]);
  c.kernel_ns = 6'000'000'000;
  c.hardware_ns = 1'000'000;
  RxFrame d = rx(f[3]);
  d.rx_time = c.rx_time + 100us;
  d.kernel_ns = c.kernel_ns + 100'000;
  d.hardware_ns = c.hardware_ns + 15'000'000;
  EXPECT_EQ(receiver_.feed(c).kind, FeedKind::kAccepted);
  EXPECT_EQ(receiver_.feed(d).error, LinkErrc::kSrvtExceeded);
  expect_stop_output();
}

TEST_F(CommandConsumer, DelayedTransmissionsAreCaughtBySctAndNeedResync) {
  establish();
  now_ += config_.sct + 10ms;
  EXPECT_EQ(receiver_.poll(now_), LinkErrc::kSctTimeout);
  expect_stop_output();
  cycle_start_ = now_;
  EXPECT_EQ(cycle(3), LinkErrc::kNone);  // the late transmission itself is valid ...
  expect_stop_output();                  // ... but one is not enough to trust the link again
  EXPECT_EQ(cycle(4), LinkErrc::kNone);
  EXPECT_TRUE(receiver_.healthy());
  EXPECT_EQ(receiver_.effective().command, SafetyState::kRun);
}

// ---- Masquerade: data ID in the CRC -----------------------------------------------------------------------------

TEST(CommandMasquerade, AnotherConnectionOnOurIdentifiersIsCaughtByTheDataId) {
  ProtocolConfig ours;
  ours.foreign_data_ids = {};
  ProtocolConfig other = ours;
  other.connection_id = 0x5B;  // a second cell on the same bus, same identifiers
  (void)ours.foreign_data_ids.push_back(data_id(other, Message::kSafetyCommand));
  const MonoTime t0 = MonoTime::from_seconds(1.0);
  CommandReceiver rx_listed(ours, std::nullopt, t0);
  ProtocolConfig unlisted = ours;
  unlisted.foreign_data_ids = {};
  CommandReceiver rx_unlisted(unlisted, std::nullopt, t0);
  const auto frames = command_frames(other, 0);
  RxFrame r;
  r.frame = frames[0];
  r.rx_time = t0;
  (void)rx_listed.feed(r);
  (void)rx_unlisted.feed(r);
  r.frame = frames[1];
  EXPECT_EQ(rx_listed.feed(r).error, LinkErrc::kMasquerade);
  EXPECT_EQ(rx_unlisted.feed(r).error, LinkErrc::kCrc);  // unknown sender: still rejected, as corruption
  EXPECT_EQ(rx_listed.effective().command, SafetyState::kStop);
  EXPECT_EQ(rx_unlisted.effective().command, SafetyState::kStop);
}

TEST_F(CommandConsumer, AnotherMessageOnOurIdentifierIsCaughtByTheDataId) {
  establish();
  // A SafetyConfig payload (with SafetyConfig's data ID) sent on the SafetyCommand identifiers.
  const auto p = encode_command(run_command()).value();
  const FrameBytes forged = e2e_protect(p[1], 3, data_id(config_, Message::kSafetyConfig));
  const CanFrame n{normal_id(config_, Message::kSafetyCommand), false, false, 8, forged};
  const CanFrame i{inverted_id(config_, Message::kSafetyCommand), false, false, 8, inverted(forged)};
  EXPECT_EQ(feed(n).kind, FeedKind::kAccepted);
  EXPECT_EQ(feed(i).error, LinkErrc::kMasquerade);
  expect_stop_output();
}

// ---- Format and content -----------------------------------------------------------------------------------------

TEST_F(CommandConsumer, WrongLengthRemoteFrameAndReservedBitsAreRejected) {
  establish();
  auto f = command_frames(config_, 3);
  CanFrame short_frame = f[0];
  short_frame.len = 7;
  EXPECT_EQ(feed(short_frame).error, LinkErrc::kBadLength);
  expect_stop_output();

  CanFrame remote = f[0];
  remote.rtr = true;
  EXPECT_EQ(feed(remote).error, LinkErrc::kBadFormat);

  // A reserved bit set by the sender, with a valid CRC and inverted copy: only the content check sees it.
  Payload p = encode_command(run_command()).value()[0];
  p[0] = static_cast<std::uint8_t>(p[0] | 0x08U);
  const FrameBytes bytes = e2e_protect(p, 4, data_id(config_, Message::kSafetyCommand));
  EXPECT_EQ(feed(CanFrame{0x101, false, false, 8, bytes}).kind, FeedKind::kAccepted);
  EXPECT_EQ(feed(CanFrame{0x102, false, false, 8, inverted(bytes)}).error, LinkErrc::kBadContent);
  expect_stop_output();
}

TEST_F(CommandConsumer, ConfigChecksumMismatchStopsTheArm) {
  establish();
  EXPECT_EQ(feed_all(command_frames(config_, 3, run_command(0xBADC0DE))), LinkErrc::kConfigMismatch);
  expect_stop_output();
}

TEST_F(CommandConsumer, ValidStopCommandIsObeyedAtOnce) {
  establish();
  SafetyCommandMsg stop = run_command();
  stop.command = SafetyState::kStop;
  stop.speed_percent = 0;
  stop.cause = safety::Cause::kProtectiveField;
  EXPECT_EQ(feed_all(command_frames(config_, 3, stop)), LinkErrc::kNone);
  EXPECT_TRUE(receiver_.healthy());
  EXPECT_EQ(receiver_.effective().command, SafetyState::kStop);
  EXPECT_EQ(receiver_.effective().cause, safety::Cause::kProtectiveField);
}

TEST_F(CommandConsumer, RecoveryNeedsResyncGroupsAfterAnyError) {
  establish();
  EXPECT_EQ(cycle(5), LinkErrc::kCounterJump);
  expect_stop_output();
  EXPECT_EQ(cycle(6), LinkErrc::kNone);
  expect_stop_output();
  EXPECT_EQ(cycle(7), LinkErrc::kNone);
  EXPECT_TRUE(receiver_.healthy());
  EXPECT_EQ(receiver_.effective().command, SafetyState::kRun);
}

TEST_F(CommandConsumer, FeedAndPollDoNotAllocate) {
  establish();
  const auto frames = command_frames(config_, 3);
  test::AllocationScope scope;
  for (const CanFrame& f : frames) (void)feed(f);
  (void)receiver_.poll(now_);
  (void)receiver_.effective();
  EXPECT_EQ(scope.count(), 0U);
}

// ---- The monitor's side ------------------------------------------------------------------------------------------

TEST(ArmStatusConsumer, ValidStatusIsReportedAndCommandFramesFromOthersAreFlagged) {
  const ProtocolConfig c;
  MonoTime t = MonoTime::from_seconds(5.0);
  ArmStatusReceiver receiver(c, t);
  ArmStatusMsg m;
  m.state = safety::ArmState::kStopped;
  m.stop_acknowledged = true;
  m.speed_level = 0;
  m.joint_rad = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7};
  for (std::uint8_t k = 0; k < 2; ++k) {
    for (const CanFrame& f : build_group_frames(c, Group::kArmStatus, encode_arm_status(m).value(), k)) {
      RxFrame r;
      r.frame = f;
      r.rx_time = t;
      t += 100us;
      EXPECT_NE(receiver.feed(r).kind, FeedKind::kError);
    }
    t += 18ms;
  }
  ASSERT_TRUE(receiver.status().has_value());
  EXPECT_EQ(receiver.status()->state, safety::ArmState::kStopped);
  EXPECT_TRUE(receiver.status()->stop_acknowledged);
  EXPECT_NEAR(receiver.status()->joint_rad[6], 0.7, 1e-4);
  EXPECT_EQ(receiver.status()->received_at.ns, (t - 18ms - 100us).ns);

  // safetyd never receives its own frames: a command frame on the bus is someone else commanding the arm.
  RxFrame foreign;
  foreign.frame = command_frames(c, 0)[0];
  foreign.rx_time = t;
  EXPECT_EQ(receiver.feed(foreign).error, LinkErrc::kMasquerade);
  EXPECT_FALSE(receiver.status().has_value());
  EXPECT_FALSE(receiver.healthy());
  EXPECT_EQ(diagnostic_cause(LinkErrc::kSctTimeout), safety::Cause::kArmStatusTimeout);
  EXPECT_EQ(diagnostic_cause(LinkErrc::kCrc), safety::Cause::kBadInput);
}

}  // namespace
}  // namespace safetyd::drivers::can

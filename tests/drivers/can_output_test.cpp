// CanStopOutput (producer), the loopback bus end to end, and the SocketCAN adapter's pure parts.
#include <gtest/gtest.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/errqueue.h>
#include <sys/socket.h>

#include <cerrno>
#include <chrono>
#include <cstring>

#include "drivers/can/can_stop_output.hpp"
#include "drivers/can/fake_transport.hpp"
#include "drivers/can/loopback.hpp"
#include "drivers/can/receivers.hpp"
#include "drivers/can/socketcan.hpp"
#include "tests/support/alloc_counter.hpp"

namespace safetyd::drivers::can {
namespace {

using namespace std::chrono_literals;
using safety::Cause;
using safety::Decision;
using safety::SafetyState;

Decision decision(SafetyState s, MonoTime at, std::uint8_t speed = 100) {
  Decision d;
  d.state = s;
  d.speed_percent = speed;
  d.min_distance_mm = 2500;
  d.cause = s == SafetyState::kRun ? Cause::kNone : Cause::kProtectiveField;
  d.field_set = 1;
  d.track_id = 7;
  d.made_at = at;
  return d;
}

SafetyCommandMsg decode_sent(const ProtocolConfig& c, const std::vector<CanFrame>& sent, std::size_t group) {
  CommandPayloads p{};
  for (std::size_t i = 0; i < kCommandMembers; ++i) {
    const CanFrame& f = sent[group * kCommandFrames + 2 * i];
    EXPECT_EQ(f.id, normal_id(c, member_message(Group::kCommand, i)));
    EXPECT_TRUE(e2e_crc_matches(f.data, data_id(c, member_message(Group::kCommand, i))));
    p[i] = e2e_payload(f.data);
  }
  return decode_command(p);
}

class CanOutput : public ::testing::Test {
 protected:
  ProtocolConfig config_{};
  FakeClock clock_{MonoTime::from_seconds(100.0)};
  FakeCanTransport transport_{};
  CanStopOutput output_{transport_, config_, 0xABCD1234, clock_, 100ms};
};

TEST_F(CanOutput, EachPublishSendsTheWholeGroupWithTheNextCounter) {
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(output_.publish(decision(SafetyState::kRun, clock_.now())).has_value());
    clock_.advance(20ms);
  }
  const auto& sent = transport_.sent();
  ASSERT_EQ(sent.size(), 3 * kCommandFrames);
  for (std::size_t g = 0; g < 3; ++g) {
    for (std::size_t k = 0; k < kCommandFrames; ++k) {
      const CanFrame& f = sent[g * kCommandFrames + k];
      EXPECT_EQ(f.len, 8);
      if (k % 2 == 0) {
        EXPECT_EQ(f.data[2], g);  // counter
      } else {
        EXPECT_EQ(f.data, inverted(sent[g * kCommandFrames + k - 1].data));
      }
    }
  }
  const SafetyCommandMsg m = decode_sent(config_, sent, 2);
  EXPECT_EQ(m.command, SafetyState::kRun);
  EXPECT_EQ(m.speed_percent, 100);
  EXPECT_EQ(m.min_distance_mm, 2500);
  EXPECT_EQ(m.field_set, 1);
  EXPECT_EQ(m.config_checksum, 0xABCD1234U);
  EXPECT_EQ(m.cause, Cause::kNone);
  EXPECT_EQ(m.track, 7);
}

TEST_F(CanOutput, StopAndFaultCarryZeroSpeedAndDistanceSaturates) {
  Decision d = decision(SafetyState::kStop, clock_.now(), 80);
  d.min_distance_mm = 123456;
  ASSERT_TRUE(output_.publish(d).has_value());
  d = decision(SafetyState::kSlow, clock_.now(), 30);
  d.min_distance_mm = -5;
  d.track_id = -1;
  ASSERT_TRUE(output_.publish(d).has_value());
  const SafetyCommandMsg stop = decode_sent(config_, transport_.sent(), 0);
  EXPECT_EQ(stop.command, SafetyState::kStop);
  EXPECT_EQ(stop.speed_percent, 0);
  EXPECT_EQ(stop.min_distance_mm, 65535);
  const SafetyCommandMsg slow = decode_sent(config_, transport_.sent(), 1);
  EXPECT_EQ(slow.speed_percent, 30);
  EXPECT_EQ(slow.min_distance_mm, 0);
  EXPECT_EQ(slow.track, kNoTrack);
}

TEST_F(CanOutput, SendErrorsAreReportedNotSwallowed) {
  transport_.fail_next_sends(1, CanIoError{CanErrc::kNoBufferSpace, ENOBUFS, 0});
  const auto r = output_.publish(decision(SafetyState::kRun, clock_.now()));
  ASSERT_FALSE(r.has_value());
  EXPECT_EQ(r.error(), OutputError::kSendFailed);
  EXPECT_EQ(output_.last_io_error().code, CanErrc::kNoBufferSpace);
  EXPECT_EQ(transport_.send_calls(), 1U);  // stops at the first refusal: no half group
  transport_.fail_next_sends(1, CanIoError{CanErrc::kNetworkDown, ENETDOWN, 0});
  EXPECT_EQ(output_.publish(decision(SafetyState::kRun, clock_.now())).error(), OutputError::kSendFailed);
  EXPECT_EQ(output_.last_io_error().code, CanErrc::kNetworkDown);
  transport_.set_bus_state(BusState::kBusOff);
  EXPECT_EQ(output_.publish(decision(SafetyState::kRun, clock_.now())).error(), OutputError::kBusOff);
}

TEST_F(CanOutput, InvalidDecisionIsSentAsFaultAndReported) {
  Decision d = decision(SafetyState::kRun, clock_.now());
  d.field_set = 16;  // the layout carries 0..15
  EXPECT_EQ(output_.publish(d).error(), OutputError::kSendFailed);
  d = decision(SafetyState::kRun, clock_.now());
  d.state = static_cast<SafetyState>(9);  // a corrupted value
  EXPECT_EQ(output_.publish(d).error(), OutputError::kSendFailed);
  for (std::size_t g = 0; g < 2; ++g) {
    const SafetyCommandMsg m = decode_sent(config_, transport_.sent(), g);
    EXPECT_EQ(m.command, SafetyState::kFault);
    EXPECT_EQ(m.cause, Cause::kBadInput);
  }
}

TEST_F(CanOutput, StaleDecisionIsSentAsStop) {
  const Decision d = decision(SafetyState::kRun, clock_.now());
  clock_.advance(101ms);
  ASSERT_TRUE(output_.publish(d).has_value());
  const SafetyCommandMsg m = decode_sent(config_, transport_.sent(), 0);
  EXPECT_EQ(m.command, SafetyState::kStop);
  EXPECT_EQ(m.cause, Cause::kStaleDecision);
  EXPECT_EQ(m.speed_percent, 0);
}

TEST_F(CanOutput, ForceStopSendsStopAndLatches) {
  output_.force_stop();
  const auto r = output_.publish(decision(SafetyState::kRun, clock_.now()));
  ASSERT_FALSE(r.has_value());  // sent as STOP, and reported: a forced channel is never counted as healthy
  EXPECT_EQ(r.error(), OutputError::kForcedStop);
  for (std::size_t g = 0; g < 2; ++g) {
    const SafetyCommandMsg m = decode_sent(config_, transport_.sent(), g);
    EXPECT_EQ(m.command, SafetyState::kStop);
    EXPECT_EQ(m.cause, Cause::kInternalPanic);
  }
}

TEST_F(CanOutput, DueOnCycleAndOnChange) {
  const Decision run = decision(SafetyState::kRun, clock_.now());
  EXPECT_TRUE(output_.due(run, clock_.now()));  // nothing sent yet
  ASSERT_TRUE(output_.publish(run).has_value());
  clock_.advance(5ms);
  EXPECT_FALSE(output_.due(run, clock_.now()));
  EXPECT_TRUE(output_.due(decision(SafetyState::kStop, clock_.now()), clock_.now()));  // a change: at once
  clock_.advance(15ms);
  EXPECT_TRUE(output_.due(run, clock_.now()));  // the cycle elapsed
}

TEST_F(CanOutput, ChecksumFollowsReload) {
  output_.set_config_checksum(0x01020304);
  ASSERT_TRUE(output_.publish(decision(SafetyState::kRun, clock_.now())).has_value());
  EXPECT_EQ(decode_sent(config_, transport_.sent(), 0).config_checksum, 0x01020304U);
}

TEST_F(CanOutput, PublishDoesNotAllocate) {
  ASSERT_TRUE(output_.publish(decision(SafetyState::kRun, clock_.now())).has_value());
  test::AllocationScope scope;
  for (int i = 0; i < 50; ++i) (void)output_.publish(decision(SafetyState::kSlow, clock_.now(), 40));
  EXPECT_EQ(scope.count(), 0U);
}

TEST(LoopbackBus, ProducerToConsumerEndToEndAndFaults) {
  FakeClock clock(MonoTime::from_seconds(1.0));
  LoopbackCanBus bus(clock);
  LoopbackEndpoint* monitor = bus.add_endpoint();
  LoopbackEndpoint* arm = bus.add_endpoint();
  ASSERT_NE(monitor, nullptr);
  ASSERT_NE(arm, nullptr);
  const ProtocolConfig c;
  CanStopOutput out(*monitor, c, 77, clock);
  CommandReceiver rx(c, std::uint32_t{77}, clock.now());
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(out.publish(decision(SafetyState::kSlow, clock.now(), 25)).has_value());
    for (;;) {
      auto got = arm->receive();
      ASSERT_TRUE(got.has_value());
      if (!got->has_value()) break;
      EXPECT_NE(rx.feed(**got).kind, FeedKind::kError);
    }
    EXPECT_EQ(rx.poll(clock.now()), LinkErrc::kNone);
    clock.advance(20ms);
  }
  EXPECT_TRUE(rx.healthy());
  EXPECT_EQ(rx.effective().command, SafetyState::kSlow);
  EXPECT_EQ(rx.effective().speed_percent, 25);
  EXPECT_EQ(monitor->queued(), 0U);  // a sender does not hear itself

  bus.set_down(true);
  EXPECT_EQ(out.publish(decision(SafetyState::kRun, clock.now())).error(), OutputError::kSendFailed);
  EXPECT_EQ(out.last_io_error().code, CanErrc::kNetworkDown);
  EXPECT_EQ(arm->receive().error().code, CanErrc::kNetworkDown);
  bus.set_down(false);

  for (std::size_t i = 0; i < LoopbackEndpoint::kQueueCapacity + 3; ++i) {
    ASSERT_TRUE(monitor->send(CanFrame{0x200, false, false, 0, {}}).has_value());
  }
  const auto overflow = arm->receive();
  ASSERT_FALSE(overflow.has_value());
  EXPECT_EQ(overflow.error().code, CanErrc::kRxOverflow);
  EXPECT_EQ(overflow.error().detail, 3U);
}

TEST(ReceiveIds, EachEndListensToWhatItConsumesAndTheMonitorAlsoToTheCommands) {
  const ProtocolConfig c;
  const auto arm = arm_receive_ids(c);
  EXPECT_EQ(arm, (std::vector<std::uint32_t>{0x101, 0x102, 0x103, 0x104, 0x105, 0x106}));
  const auto mon = monitor_receive_ids(c);
  ASSERT_EQ(mon.size(), 2 * kMessageCount);
  EXPECT_EQ(mon.front(), 0x111U);
  EXPECT_EQ(mon[9], 0x11AU);
  EXPECT_EQ(mon.back(), 0x106U);
}

// ---- SocketCAN pure parts ----------------------------------------------------------------------------------------

TEST(SocketCanErrors, ErrorFramesMapToTheMostSevereErrorAndTrackTheBusState) {
  BusState state = BusState::kErrorActive;
  std::array<std::uint8_t, 8> data{};
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, data, state).code, CanErrc::kBusOff);
  EXPECT_EQ(state, BusState::kBusOff);
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_RESTARTED, data, state).code, CanErrc::kRestarted);
  EXPECT_EQ(state, BusState::kErrorActive);

  data[1] = CAN_ERR_CRTL_TX_PASSIVE;
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, data, state).code, CanErrc::kErrorPassive);
  EXPECT_EQ(state, BusState::kErrorPassive);
  data[1] = CAN_ERR_CRTL_RX_WARNING;
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, data, state).code, CanErrc::kErrorWarning);
  EXPECT_EQ(state, BusState::kErrorWarning);
  data[1] = CAN_ERR_CRTL_RX_OVERFLOW;
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, data, state).code, CanErrc::kControllerOverflow);
  data[1] = CAN_ERR_CRTL_ACTIVE;
  (void)decode_error_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, data, state);
  EXPECT_EQ(state, BusState::kErrorActive);

  data = {};
  data[2] = CAN_ERR_PROT_STUFF;
  data[3] = CAN_ERR_PROT_LOC_DATA;
  const CanIoError prot = decode_error_frame(CAN_ERR_FLAG | CAN_ERR_PROT, data, state);
  EXPECT_EQ(prot.code, CanErrc::kProtocolViolation);
  EXPECT_EQ(prot.detail, static_cast<std::uint32_t>((CAN_ERR_PROT_STUFF << 8) | CAN_ERR_PROT_LOC_DATA));
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_ACK | CAN_ERR_PROT, data, state).code, CanErrc::kNoAck);
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_TX_TIMEOUT, data, state).code, CanErrc::kTxTimeout);
  data[4] = CAN_ERR_TRX_CANH_NO_WIRE;
  const CanIoError trx = decode_error_frame(CAN_ERR_FLAG | CAN_ERR_TRX, data, state);
  EXPECT_EQ(trx.code, CanErrc::kTransceiver);
  EXPECT_EQ(trx.detail, static_cast<std::uint32_t>(CAN_ERR_TRX_CANH_NO_WIRE));
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_BUSERROR, data, state).code, CanErrc::kBusError);
  // Bus-off wins over everything else in the same frame.
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF | CAN_ERR_ACK | CAN_ERR_PROT, data, state).code,
            CanErrc::kBusOff);
}

TEST(SocketCanControlMessages, TimestampsAndDropCountsAreRead) {
  alignas(cmsghdr) std::array<char, CMSG_SPACE(sizeof(scm_timestamping)) + CMSG_SPACE(sizeof(std::uint32_t))> buf{};
  msghdr msg{};
  msg.msg_control = buf.data();
  msg.msg_controllen = buf.size();
  cmsghdr* c = CMSG_FIRSTHDR(&msg);
  c->cmsg_level = SOL_SOCKET;
  c->cmsg_type = SO_TIMESTAMPING;
  c->cmsg_len = CMSG_LEN(sizeof(scm_timestamping));
  scm_timestamping ts{};
  ts.ts[0].tv_sec = 12;
  ts.ts[0].tv_nsec = 345;
  ts.ts[2].tv_sec = 7;
  ts.ts[2].tv_nsec = 8;
  std::memcpy(CMSG_DATA(c), &ts, sizeof ts);
  c = CMSG_NXTHDR(&msg, c);
  ASSERT_NE(c, nullptr);
  c->cmsg_level = SOL_SOCKET;
  c->cmsg_type = SO_RXQ_OVFL;
  c->cmsg_len = CMSG_LEN(sizeof(std::uint32_t));
  const std::uint32_t drops = 42;
  std::memcpy(CMSG_DATA(c), &drops, sizeof drops);

  const ReceiveMeta meta = parse_control_messages(msg);
  EXPECT_EQ(meta.software_ns, 12'000'000'345);
  EXPECT_EQ(meta.hardware_ns, 7'000'000'008);
  EXPECT_TRUE(meta.has_drop_count);
  EXPECT_EQ(meta.drop_count, 42U);
}

TEST(SocketCanOpen, AMissingInterfaceOrCanSupportIsAClearError) {
  // Works on any kernel: without CAN the socket() fails, with CAN the interface lookup fails.
  SteadyClock clock;
  SocketCanConfig cfg;
  cfg.interface = "nosuchcan9";
  const auto t = SocketCanTransport::open(cfg, clock);
  ASSERT_FALSE(t.has_value());
  EXPECT_TRUE(t.error().code == CanErrc::kSocket || t.error().code == CanErrc::kNoDevice);
  EXPECT_NE(t.error().sys_errno, 0);
  EXPECT_FALSE(t.error().message.empty());
  cfg.interface = "a-name-longer-than-ifnamsiz";
  EXPECT_EQ(SocketCanTransport::open(cfg, clock).error().code, CanErrc::kNoDevice);
}

}  // namespace
}  // namespace safetyd::drivers::can

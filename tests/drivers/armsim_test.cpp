// The arm simulator on the in-process loopback bus, with the real producer (CanStopOutput) and the real
// monitor-side receiver, on simulated time; and the safety-armsim executable in --loopback mode.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "drivers/can/can_stop_output.hpp"
#include "drivers/can/loopback.hpp"
#include "drivers/can/receivers.hpp"
#include "tools/safety-armsim/arm_controller.hpp"
#include "tools/safety-armsim/fault_injector.hpp"
#include "tools/safety-armsim/gpio_sim_wiring.hpp"
#include "tools/safety-armsim/timeline.hpp"

namespace safetyd::armsim {
namespace {

using namespace std::chrono_literals;
namespace can = drivers::can;
using safety::SafetyState;

constexpr std::uint32_t kChecksum = 0x5AFE7001;

struct Event {
  double t = 0.0;
  std::string line;
};

// The value of "key" in one timeline line: a string without its quotes, or a number/true/false as written.
std::optional<std::string> field(const std::string& line, const std::string& key) {
  const std::string pattern = "\"" + key + "\":";
  const std::size_t at = line.find(pattern);
  if (at == std::string::npos) return std::nullopt;
  std::size_t i = at + pattern.size();
  if (i < line.size() && line[i] == '"') {
    const std::size_t end = line.find('"', i + 1);
    return line.substr(i + 1, end - i - 1);
  }
  const std::size_t end = line.find_first_of(",}", i);
  return line.substr(i, end - i);
}

std::vector<Event> events(const std::vector<std::string>& lines, const std::string& name) {
  std::vector<Event> out;
  for (const std::string& l : lines) {
    if (l.find("\"event\":\"" + name + "\"") != std::string::npos) out.push_back(Event{std::stod(*field(l, "t")), l});
  }
  return out;
}

class Rig {
 public:
  explicit Rig(ArmControllerConfig cfg = make_config(), std::uint32_t monitor_checksum = kChecksum)
      : config_(cfg),
        mon_tx_(*mon_, cfg.protocol, can::Group::kCommand, clock_),
        arm_tx_(*arm_, cfg.protocol, can::Group::kArmStatus, clock_),
        monitor_checksum_(monitor_checksum),
        monitor_rx_(cfg.protocol, clock_.now()),
        timeline_(clock_.now(), nullptr, true),
        controller_(cfg, *arm_, arm_tx_, timeline_, clock_.now(), &arm_tx_) {
    restart_monitor();
  }

  // A new monitor process: a fresh producer whose counter starts at 0.
  void restart_monitor() { output_.emplace(mon_tx_, config_.protocol, monitor_checksum_, clock_); }

  static ArmControllerConfig make_config() {
    ArmControllerConfig c;
    c.expected_config_checksum = kChecksum;
    return c;
  }

  // Runs for `d` in 1 ms ticks; the monitor publishes `state` every cycle and on change, or nothing (silent).
  void run(Duration d, std::optional<SafetyState> state, std::uint8_t speed = 100) {
    const MonoTime end = clock_.now() + d;
    while (clock_.now() < end) {
      clock_.advance(1ms);
      const MonoTime now = clock_.now();
      mon_tx_.tick();
      if (state) {
        safety::Decision dec;
        dec.state = *state;
        dec.speed_percent = speed;
        dec.cause = *state == SafetyState::kRun ? safety::Cause::kNone : safety::Cause::kProtectiveField;
        dec.made_at = now;
        if (output_->due(dec, now)) (void)output_->publish(dec);
      }
      controller_.step(now);
      for (;;) {
        auto got = mon_->receive();
        if (!got || !got->has_value()) break;
        const auto o = monitor_rx_.feed(**got);
        if (o.kind == can::FeedKind::kError) monitor_errors_.push_back(o.error);
      }
      if (const auto e = monitor_rx_.poll(now); e != can::LinkErrc::kNone) monitor_errors_.push_back(e);
      if (const auto s = monitor_rx_.status()) last_status_ = *s;
    }
  }

  [[nodiscard]] double t() const { return std::chrono::duration<double>(clock_.now() - timeline_.origin()).count(); }
  [[nodiscard]] std::vector<Event> ev(const std::string& name) const { return events(timeline_.lines(), name); }
  [[nodiscard]] std::vector<std::string> link_error_codes() const {
    std::vector<std::string> out;
    for (const Event& e : ev("link_error")) out.push_back(*field(e.line, "code"));
    return out;
  }

  FakeClock clock_{MonoTime::from_seconds(3.0)};
  can::LoopbackCanBus bus_{clock_};
  can::LoopbackEndpoint* mon_ = bus_.add_endpoint();
  can::LoopbackEndpoint* arm_ = bus_.add_endpoint();
  ArmControllerConfig config_;
  FaultInjectingTransport mon_tx_;
  FaultInjectingTransport arm_tx_;
  std::uint32_t monitor_checksum_;
  std::optional<can::CanStopOutput> output_;
  can::ArmStatusReceiver monitor_rx_;
  Timeline timeline_;
  ArmController controller_;
  std::vector<can::LinkErrc> monitor_errors_;
  std::optional<safety::ArmStatus> last_status_;
};

TEST(ArmSim, StopsWhenCommandPairsStopArrivingWithinSct) {
  Rig rig;
  rig.run(2s, SafetyState::kRun);
  ASSERT_EQ(rig.controller_.state(), safety::ArmState::kRunning);
  ASSERT_GT(rig.controller_.model().scale(), 0.99);
  const double silent_from = rig.t();
  rig.run(1s, std::nullopt);  // safetyd dies: no more frames

  const auto timeouts = rig.ev("link_error");
  ASSERT_FALSE(timeouts.empty());
  EXPECT_EQ(*field(timeouts.front().line, "code"), "sct_timeout");
  const double sct = 0.050;
  const double cycle = 0.020;
  // The last transmission left at most one cycle before the silence; SCT runs from it (1 ms tick resolution).
  EXPECT_LE(timeouts.front().t, silent_from + sct + 0.0015);
  EXPECT_GE(timeouts.front().t, silent_from + sct - cycle);

  const auto begin = rig.ev("stop_begin");
  ASSERT_EQ(begin.size(), 1U);
  EXPECT_EQ(*field(begin.front().line, "reason"), "link");
  EXPECT_NEAR(begin.front().t, timeouts.front().t, 1e-9);
  const auto end = rig.ev("stop_end");
  ASSERT_EQ(end.size(), 1U);
  EXPECT_EQ(*field(end.front().line, "within_limits"), "true");
  EXPECT_LE(std::stod(*field(end.front().line, "stop_time_s")), std::stod(*field(end.front().line, "limit_time_s")));
  EXPECT_EQ(rig.controller_.state(), safety::ArmState::kStopped);
  EXPECT_TRUE(rig.controller_.model().at_standstill());
  // The monitor sees the arm stop and then loses nothing: the arm keeps reporting.
  ASSERT_TRUE(rig.last_status_.has_value());
  EXPECT_EQ(rig.last_status_->state, safety::ArmState::kStopped);
  EXPECT_TRUE(rig.last_status_->stop_acknowledged);
  EXPECT_TRUE(rig.monitor_errors_.empty());
}

TEST(ArmSim, ObeysSlowAndStopAndAcknowledgesThem) {
  Rig rig;
  rig.run(1s, SafetyState::kRun);
  rig.run(1s, SafetyState::kSlow, 25);
  EXPECT_EQ(rig.controller_.state(), safety::ArmState::kSlowed);
  EXPECT_NEAR(rig.controller_.model().scale(), 0.25, 1e-9);
  ASSERT_TRUE(rig.last_status_.has_value());
  EXPECT_TRUE(rig.last_status_->slow_acknowledged);
  EXPECT_EQ(rig.last_status_->speed_level, 1);
  rig.run(1s, SafetyState::kStop);
  EXPECT_EQ(rig.controller_.state(), safety::ArmState::kStopped);
  EXPECT_TRUE(rig.last_status_->stop_acknowledged);
  const auto end = rig.ev("stop_end");
  ASSERT_EQ(end.size(), 1U);
  EXPECT_EQ(*field(end.front().line, "level"), "1");  // the stop began at reduced speed
  EXPECT_EQ(*field(end.front().line, "within_limits"), "true");
  EXPECT_TRUE(rig.link_error_codes().empty());
  rig.run(500ms, SafetyState::kRun);
  EXPECT_EQ(rig.controller_.state(), safety::ArmState::kRunning);
}

TEST(ArmSim, StopsFromFullSpeedWithinTheConfiguredTimeAndDistance) {
  Rig rig;
  rig.run(2s, SafetyState::kRun);
  rig.run(1s, SafetyState::kStop);
  const StopRecord& s = rig.controller_.model().last_stop();
  ASSERT_TRUE(s.complete);
  EXPECT_EQ(s.level, 2U);
  EXPECT_LE(std::chrono::duration<double>(s.end - s.begin).count(), s.limit_time_s + 1e-9);
  EXPECT_LE(s.travel_rad, s.limit_distance_rad);
  EXPECT_GT(s.travel_rad, 0.0);
}

TEST(ArmSim, ConfigChecksumMismatchKeepsTheArmStopped) {
  Rig rig(Rig::make_config(), kChecksum + 1);
  rig.run(1s, SafetyState::kRun);
  EXPECT_EQ(rig.controller_.state(), safety::ArmState::kStopped);
  EXPECT_DOUBLE_EQ(rig.controller_.model().scale(), 0.0);
  const auto codes = rig.link_error_codes();
  ASSERT_FALSE(codes.empty());
  EXPECT_EQ(codes.front(), "config_mismatch");
}

struct InjectCase {
  const char* spec;
  const char* first_error;
};

class ArmSimCommandFaults : public ::testing::TestWithParam<InjectCase> {};

TEST_P(ArmSimCommandFaults, InjectedIntoTheCommandsDetectedAndTheArmStops) {
  Rig rig;
  rig.run(1s, SafetyState::kRun);
  const auto inj = parse_injection(GetParam().spec, rig.timeline_.origin(), rig.config_.protocol.connection_id);
  ASSERT_TRUE(inj.has_value()) << GetParam().spec;
  rig.mon_tx_.add(*inj);
  rig.run(1s, SafetyState::kRun);
  const auto codes = rig.link_error_codes();
  ASSERT_FALSE(codes.empty()) << GetParam().spec;
  EXPECT_EQ(codes.front(), GetParam().first_error) << GetParam().spec;
  const auto begin = rig.ev("stop_begin");
  ASSERT_FALSE(begin.empty());
  EXPECT_EQ(*field(begin.front().line, "reason"), "link");
  EXPECT_NEAR(begin.front().t, rig.ev("link_error").front().t, 1e-9);  // in the same step
  // After the fault the link resynchronises and the arm resumes.
  EXPECT_FALSE(rig.ev("link_ok").empty());
  EXPECT_EQ(rig.controller_.state(), safety::ArmState::kRunning);
}

INSTANTIATE_TEST_SUITE_P(BlackChannel, ArmSimCommandFaults,
                         ::testing::Values(InjectCase{"drop@1.2", "counter_jump"},
                                           InjectCase{"drop@1.2+0.1", "sct_timeout"},
                                           InjectCase{"corrupt@1.2", "inverted_mismatch"},
                                           InjectCase{"corrupt_both@1.2", "crc"},
                                           InjectCase{"repeat@1.2", "repeated"},
                                           InjectCase{"delay@1.2+0.1:100", "sct_timeout"},
                                           InjectCase{"reorder@1.2", "counter_jump"},
                                           InjectCase{"masquerade@1.2", "crc"}));

TEST(ArmSim, MasqueradeFromAListedConnectionIsReportedAsSuch) {
  ArmControllerConfig cfg = Rig::make_config();
  can::ProtocolConfig other = cfg.protocol;
  other.connection_id = static_cast<std::uint8_t>(cfg.protocol.connection_id ^ 0x01U);
  (void)cfg.protocol.foreign_data_ids.push_back(can::data_id(other, can::Message::kSafetyCommand));
  Rig rig(cfg);
  rig.run(1s, SafetyState::kRun);
  rig.mon_tx_.add(*parse_injection("masquerade@1.2", rig.timeline_.origin(), cfg.protocol.connection_id));
  rig.run(500ms, SafetyState::kRun);
  const auto codes = rig.link_error_codes();
  ASSERT_FALSE(codes.empty());
  EXPECT_EQ(codes.front(), "masquerade");
}

class ArmSimStatusFaults : public ::testing::TestWithParam<InjectCase> {};

TEST_P(ArmSimStatusFaults, InjectedIntoTheArmStatusDetectedByTheMonitor) {
  Rig rig;
  rig.run(1s, SafetyState::kRun);
  ASSERT_TRUE(rig.monitor_errors_.empty());
  rig.arm_tx_.add(*parse_injection(GetParam().spec, rig.timeline_.origin(), rig.config_.protocol.connection_id));
  rig.run(500ms, SafetyState::kRun);
  ASSERT_FALSE(rig.monitor_errors_.empty()) << GetParam().spec;
  EXPECT_STREQ(can::to_string(rig.monitor_errors_.front()), GetParam().first_error) << GetParam().spec;
  EXPECT_FALSE(rig.ev("inject").empty());
}

INSTANTIATE_TEST_SUITE_P(BlackChannel, ArmSimStatusFaults,
                         ::testing::Values(InjectCase{"drop@1.2", "counter_jump"},
                                           InjectCase{"drop@1.2+0.1", "sct_timeout"},
                                           InjectCase{"corrupt@1.2", "inverted_mismatch"},
                                           InjectCase{"corrupt_both@1.2", "crc"},
                                           InjectCase{"repeat@1.2", "repeated"},
                                           InjectCase{"delay@1.2+0.1:100", "sct_timeout"},
                                           InjectCase{"reorder@1.2", "counter_jump"},
                                           InjectCase{"masquerade@1.2", "crc"}));

TEST(ArmSim, ArmSideFaultsAreVisibleToTheMonitor) {
  {
    Rig rig;
    rig.controller_.add_arm_fault(ArmFaultWindow{ArmFault::kIgnoreStop, rig.clock_.now() + 1s, {}});
    rig.run(1s, SafetyState::kRun);
    rig.run(1s, SafetyState::kStop);
    ASSERT_TRUE(rig.last_status_.has_value());
    EXPECT_FALSE(rig.last_status_->stop_acknowledged);  // the monitor's "arm not confirming" has what it needs
    EXPECT_EQ(rig.last_status_->state, safety::ArmState::kRunning);
  }
  {
    Rig rig;
    rig.controller_.add_arm_fault(ArmFaultWindow{ArmFault::kNoAck, rig.clock_.now(), {}});
    rig.run(1s, SafetyState::kRun);
    rig.run(1s, SafetyState::kStop);
    EXPECT_EQ(rig.last_status_->state, safety::ArmState::kStopped);
    EXPECT_FALSE(rig.last_status_->stop_acknowledged);
  }
  {
    Rig rig;
    rig.controller_.add_arm_fault(ArmFaultWindow{ArmFault::kSilent, rig.clock_.now() + 1s, {}});
    rig.run(1500ms, SafetyState::kRun);
    ASSERT_FALSE(rig.monitor_errors_.empty());
    EXPECT_EQ(rig.monitor_errors_.front(), can::LinkErrc::kSctTimeout);
    EXPECT_FALSE(rig.monitor_rx_.status().has_value());
  }
  {
    Rig rig;
    rig.controller_.add_arm_fault(ArmFaultWindow{ArmFault::kInternalFault, rig.clock_.now() + 1s, {}});
    rig.run(2s, SafetyState::kRun);
    EXPECT_EQ(rig.last_status_->state, safety::ArmState::kFault);
    EXPECT_TRUE(rig.controller_.model().at_standstill());
  }
}

TEST(ArmSim, RestartAfterALinkErrorCanRequireAStopCommandFirst) {
  ArmControllerConfig cfg = Rig::make_config();
  cfg.restart_needs_stop_command = true;
  Rig rig(cfg);
  rig.run(1s, SafetyState::kRun);
  rig.run(200ms, std::nullopt);
  rig.run(1s, SafetyState::kRun);  // the link is back, but RUN alone does not restart the arm
  EXPECT_TRUE(rig.controller_.receiver().healthy());
  EXPECT_EQ(rig.controller_.state(), safety::ArmState::kStopped);
  rig.run(100ms, SafetyState::kStop);
  rig.run(500ms, SafetyState::kRun);
  EXPECT_EQ(rig.controller_.state(), safety::ArmState::kRunning);
}

// A restarted monitor (safetyd restarted by systemd) starts its counter at 0, wherever the old process left off.
// The stream was lost (SCT), so the old counter is no reference for the new one: after the new process's STOP the
// arm must accept its RUN once `resync` valid groups arrived, for any counter the old process ended on. (Before
// this, an old counter 1..128 ahead made every new transmission "counter_backwards" until the new counter caught
// up: up to 128 cycles in STOP, 5 s at the HIL's 40 ms.)
TEST(ArmSim, AcceptsARestartedMonitorWhoseCounterStartsAgain) {
  for (const auto run_for : {20ms, 500ms, 1300ms, 2540ms, 2600ms, 5100ms}) {  // old counters 1..255, both halves
    Rig rig;
    rig.run(run_for, SafetyState::kRun);
    rig.run(1s, std::nullopt);  // the old process is gone: SCT expires, the arm stops
    ASSERT_EQ(rig.controller_.state(), safety::ArmState::kStopped) << run_for.count();
    rig.restart_monitor();
    rig.run(100ms, SafetyState::kStop);  // the new process's start-up STOP
    const std::size_t errors_before = rig.ev("link_error").size();
    rig.run(300ms, SafetyState::kRun);
    EXPECT_EQ(rig.controller_.state(), safety::ArmState::kRunning) << "old counter after " << run_for.count() << " ms";
    EXPECT_TRUE(rig.controller_.receiver().healthy());
    EXPECT_EQ(rig.ev("link_error").size(), errors_before) << run_for.count();  // the new stream is clean
  }
}

// Forgetting the counter after an outage must not let an old transmission through while the stream is alive: a
// repeated or backwards counter within SCT is still an error.
TEST(ArmSim, WithinSctAnOldCounterIsStillRejected) {
  Rig rig;
  rig.run(500ms, SafetyState::kRun);
  rig.restart_monitor();  // a second sender starting at 0 while the first one's stream is alive
  rig.run(100ms, SafetyState::kRun);
  const auto codes = rig.link_error_codes();
  ASSERT_FALSE(codes.empty());
  EXPECT_EQ(codes.front(), "counter_backwards");
}

TEST(ArmSim, WithoutHardwiredPowerTheArmStopsWhateverTheBusSays) {
  Rig rig;
  rig.run(1s, SafetyState::kRun);
  rig.controller_.set_hardwired(false, true);  // the contactor dropped (GPIO permission removed)
  rig.run(1s, SafetyState::kRun);
  EXPECT_EQ(rig.controller_.state(), safety::ArmState::kStopped);
  const auto begin = rig.ev("stop_begin");
  ASSERT_EQ(begin.size(), 1U);
  EXPECT_EQ(*field(begin.front().line, "reason"), "gpio");
  rig.controller_.set_hardwired(true, false);  // power back, SLOW line de-energised: reduced speed at most
  rig.run(1s, SafetyState::kRun);
  EXPECT_LE(rig.controller_.model().scale(), rig.config_.model.levels[1].max_scale + 1e-9);
  EXPECT_GT(rig.controller_.model().scale(), 0.0);
}

// A gpio-sim chip folder as the kernel lays it out (sim_gpioN/value, sim_gpioN/pull), on a temporary directory.
class FakeGpioSim : public ::testing::Test {
 protected:
  void SetUp() override {
    // One folder per process: ctest -j runs this fixture's tests side by side (seen: one's SetUp removed the
    // folder under the other).
    dir_ = std::filesystem::path(::testing::TempDir()) / ("armsim_gpio_sim_" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir_);
    for (int i = 0; i < 7; ++i) {
      std::filesystem::create_directories(dir_ / ("sim_gpio" + std::to_string(i)));
      set_value(static_cast<unsigned>(i), false);
      std::ofstream(dir_ / ("sim_gpio" + std::to_string(i)) / "pull") << "pull-down";
    }
    config_.chip_dir = dir_.string();
    config_.feedback_full_speed = 6;
  }
  void TearDown() override {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  void set_value(unsigned offset, bool v) {
    std::ofstream(dir_ / ("sim_gpio" + std::to_string(offset)) / "value") << (v ? "1\n" : "0\n");
  }
  std::string pull(unsigned offset) {
    std::ifstream in(dir_ / ("sim_gpio" + std::to_string(offset)) / "pull");
    std::string s;
    in >> s;
    return s;
  }
  std::filesystem::path dir_;
  GpioSimConfig config_;
  MonoTime t_ = MonoTime::from_seconds(1.0);
};

TEST_F(FakeGpioSim, FeedsBackTheOutputsAndDrivesTheEdmFromTheContactor) {
  GpioSimWiring w(config_);
  ASSERT_EQ(w.check(), "");
  std::string err;
  ASSERT_TRUE(w.step(t_, {}, err)) << err;
  EXPECT_EQ(pull(3), "pull-down");
  EXPECT_EQ(pull(5), "pull-up");  // contactor released
  set_value(0, true);
  set_value(1, true);
  set_value(2, true);
  ASSERT_TRUE(w.step(t_ += 1ms, {}, err)) << err;
  EXPECT_EQ(pull(3), "pull-up");
  EXPECT_EQ(pull(4), "pull-up");
  EXPECT_EQ(pull(6), "pull-up");
  EXPECT_EQ(pull(5), "pull-up");  // not yet pulled in
  ASSERT_TRUE(w.step(t_ += config_.contactor_delay, {}, err)) << err;
  EXPECT_TRUE(w.contactor_closed());
  EXPECT_EQ(pull(5), "pull-down");
  set_value(1, false);  // one channel drops: the coil loses power
  ASSERT_TRUE(w.step(t_ += 1ms, {}, err)) << err;
  EXPECT_EQ(pull(4), "pull-down");
  ASSERT_TRUE(w.step(t_ += config_.contactor_delay, {}, err)) << err;
  EXPECT_FALSE(w.contactor_closed());
  EXPECT_EQ(pull(5), "pull-up");
}

TEST_F(FakeGpioSim, StuckReadBackAndWeldedContactor) {
  GpioSimWiring w(config_);
  std::string err;
  set_value(0, true);
  set_value(1, true);
  ASSERT_TRUE(w.step(t_, {}, err));
  ASSERT_TRUE(w.step(t_ += 100ms, {}, err));
  ASSERT_TRUE(w.contactor_closed());
  GpioSimFaults f;
  f.feedback_b_stuck = true;
  f.contactor_welded = true;
  set_value(0, false);
  set_value(1, false);
  ASSERT_TRUE(w.step(t_ += 1ms, f, err));
  ASSERT_TRUE(w.step(t_ += 100ms, f, err));
  EXPECT_EQ(pull(3), "pull-down");
  EXPECT_EQ(pull(4), "pull-up");  // stuck at its last level
  EXPECT_TRUE(w.contactor_closed());
  EXPECT_EQ(pull(5), "pull-down");  // EDM: not released
}

TEST_F(FakeGpioSim, MissingFilesAreReported) {
  GpioSimConfig c = config_;
  c.edm = 9;
  GpioSimWiring w(c);
  EXPECT_NE(w.check().find("sim_gpio9"), std::string::npos);
  GpioSimConfig parsed;
  EXPECT_TRUE(parse_gpio_offsets("8,9,10,11,12,13", parsed));
  EXPECT_EQ(parsed.edm, 13U);
  EXPECT_FALSE(parsed.feedback_full_speed.has_value());
  EXPECT_FALSE(parse_gpio_offsets("1,2,3", parsed));
  EXPECT_FALSE(parse_gpio_offsets("1,2,x,4,5,6", parsed));
}

// ---- The executable ----------------------------------------------------------------------------------------------

std::vector<std::string> run_cli(const std::string& args, int& exit_code) {
  // One file per test and process: ctest runs these tests in parallel, and a shared name let one test read
  // another's timeline.
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::string path = ::testing::TempDir() + "armsim_cli_" + info->name() + "_" +
                           std::to_string(static_cast<long>(::getpid())) + ".jsonl";
  std::remove(path.c_str());
  const std::string cmd = std::string(SAFETYD_ARMSIM_PATH) + " " + args + " --timeline " + path + " 2>/dev/null";
  const int status = std::system(cmd.c_str());
  exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::vector<std::string> lines;
  std::ifstream in(path);
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  return lines;
}

TEST(ArmSimCli, LoopbackModeStopsTheArmWhenTheMonitorFallsSilent) {
  int code = -1;
  const auto lines = run_cli("--loopback --duration 2 --config-checksum 0x1234 --script 0:RUN,1:SILENT", code);
  ASSERT_EQ(code, 0);
  const auto errors = events(lines, "link_error");
  ASSERT_FALSE(errors.empty());
  EXPECT_EQ(*field(errors.front().line, "code"), "sct_timeout");
  EXPECT_GE(errors.front().t, 1.0);
  EXPECT_LE(errors.front().t, 1.0 + 0.050 + 0.0025);  // SCT after the last pair, at the 2 ms tick
  const auto stops = events(lines, "stop_end");
  ASSERT_EQ(stops.size(), 1U);
  EXPECT_EQ(*field(stops.front().line, "within_limits"), "true");
  const auto end = events(lines, "end");
  ASSERT_EQ(end.size(), 1U);
  EXPECT_EQ(*field(end.front().line, "state"), "STOPPED");
}

TEST(ArmSimCli, LoopbackFaultInjectionBothWays) {
  int code = -1;
  const auto lines = run_cli(
      "--loopback --duration 1.5 --no-config-check --script 0:RUN --monitor-inject corrupt@0.5 --inject repeat@1.0",
      code);
  ASSERT_EQ(code, 0);
  const auto errors = events(lines, "link_error");
  ASSERT_FALSE(errors.empty());
  EXPECT_EQ(*field(errors.front().line, "code"), "inverted_mismatch");
  const auto monitor_errors = events(lines, "monitor_link_error");
  ASSERT_FALSE(monitor_errors.empty());
  EXPECT_EQ(*field(monitor_errors.front().line, "code"), "repeated");
}

// --pose (HIL: the arm works in place at the pose the camera scene renders): the path has zero length, so a stop from
// full speed travels no joint at all, while the speed scale, the stop profile and the acknowledgement run as on a
// moving path. The timeline's start carries the clock's reading at t = 0 (the loopback clock starts at 1 s).
TEST(ArmSimCli, PoseHoldsTheJointsWhileSpeedAndStopsRunAsUsual) {
  int code = -1;
  const auto lines = run_cli("--loopback --duration 3 --no-config-check --pose 0,30,0,60,0,40,0 --script 0:RUN,2:STOP",
                             code);
  ASSERT_EQ(code, 0);
  const auto start = events(lines, "start");
  ASSERT_EQ(start.size(), 1U);
  EXPECT_DOUBLE_EQ(std::stod(*field(start.front().line, "clock_s")), 1.0);
  bool ran = false;
  for (const auto& e : events(lines, "arm_state")) ran = ran || *field(e.line, "state") == "RUNNING";
  EXPECT_TRUE(ran);
  const auto stops = events(lines, "stop_end");
  ASSERT_EQ(stops.size(), 1U);
  EXPECT_EQ(std::stod(*field(stops.front().line, "travel_rad")), 0.0);
  EXPECT_EQ(*field(stops.front().line, "within_limits"), "true");
  EXPECT_EQ(*field(events(lines, "end").front().line, "state"), "STOPPED");
}

TEST(ArmSimCli, BadPoseIsRefused) {
  int code = -1;
  (void)run_cli("--loopback --duration 1 --no-config-check --pose 1,2,3", code);  // 7 angles needed
  EXPECT_EQ(code, 2);
  (void)run_cli("--loopback --duration 1 --no-config-check --pose 0,30,0,60,0,40,x", code);
  EXPECT_EQ(code, 2);
}

TEST(ArmSimCli, BadArgumentsAreRefused) {
  int code = -1;
  (void)run_cli("--loopback --duration 1 --config-checksum 1 --inject explode@1", code);
  EXPECT_EQ(code, 2);
  (void)run_cli("--loopback --duration 1", code);  // neither a checksum nor --no-config-check
  EXPECT_EQ(code, 2);
  (void)run_cli("--loopback --duration 1 --no-config-check --sct-ms 10", code);  // SCT below the cycle
  EXPECT_EQ(code, 2);
}

}  // namespace
}  // namespace safetyd::armsim

// safety-armsim: the arm-controller end of the safety link (see tools/safety-armsim/arm_controller.hpp).
//   --iface vcan0   real time over SocketCAN, until --duration or SIGINT/SIGTERM
//   --loopback      in-process with a scripted monitor on simulated time (as fast as possible), for tests
#include <poll.h>

#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "core/clock.hpp"
#include "drivers/can/can_stop_output.hpp"
#include "drivers/can/loopback.hpp"
#include "drivers/can/receivers.hpp"
#include "drivers/can/socketcan.hpp"
#include "tools/safety-armsim/arm_controller.hpp"
#include "tools/safety-armsim/fault_injector.hpp"
#include "tools/safety-armsim/gpio_sim_wiring.hpp"
#include "tools/safety-armsim/timeline.hpp"

namespace {

using namespace safetyd;
namespace can = safetyd::drivers::can;
using armsim::ArmController;
using armsim::ArmControllerConfig;
using armsim::JsonFields;
using armsim::Timeline;

volatile std::sig_atomic_t g_stop = 0;
extern "C" void on_signal(int /*sig*/) { g_stop = 1; }

Duration seconds(double s) { return std::chrono::duration_cast<Duration>(std::chrono::duration<double>(s)); }
Duration millis(double ms) { return std::chrono::duration_cast<Duration>(std::chrono::duration<double, std::milli>(ms)); }

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, sep)) out.push_back(item);
  return out;
}

bool parse_double(const std::string& s, double& v) {
  char* end = nullptr;
  v = std::strtod(s.c_str(), &end);
  return end != s.c_str() && *end == '\0';
}

// One entry of the loopback monitor script: from `at` on, publish `decision` (or nothing when silent).
struct ScriptStep {
  double at_s = 0.0;
  bool silent = false;
  safety::SafetyState state = safety::SafetyState::kStop;
  int speed = 0;
  int field_set = 0;
};

std::optional<std::vector<ScriptStep>> parse_script(const std::string& text) {
  std::vector<ScriptStep> steps;
  for (const std::string& entry : split(text, ',')) {
    const auto parts = split(entry, ':');
    if (parts.size() < 2) return std::nullopt;
    ScriptStep s;
    if (!parse_double(parts[0], s.at_s)) return std::nullopt;
    const std::string& st = parts[1];
    if (st == "RUN") {
      s.state = safety::SafetyState::kRun;
      s.speed = 100;
    } else if (st == "SLOW") {
      s.state = safety::SafetyState::kSlow;
      s.speed = 25;
    } else if (st == "STOP") {
      s.state = safety::SafetyState::kStop;
    } else if (st == "FAULT") {
      s.state = safety::SafetyState::kFault;
    } else if (st == "SILENT") {
      s.silent = true;
    } else {
      return std::nullopt;
    }
    double v = 0.0;
    if (parts.size() > 2) {
      if (!parse_double(parts[2], v)) return std::nullopt;
      s.speed = static_cast<int>(v);
    }
    if (parts.size() > 3) {
      if (!parse_double(parts[3], v)) return std::nullopt;
      s.field_set = static_cast<int>(v);
    }
    steps.push_back(s);
  }
  return steps;
}

std::optional<armsim::ArmFaultWindow> parse_arm_fault_spec(const std::string& spec, MonoTime origin) {
  const auto at = spec.find('@');
  if (at == std::string::npos) return std::nullopt;
  const auto kind = armsim::parse_arm_fault(spec.substr(0, at));
  if (!kind) return std::nullopt;
  std::string rest = spec.substr(at + 1);
  double dur = 0.0;
  if (const auto plus = rest.find('+'); plus != std::string::npos) {
    if (!parse_double(rest.substr(plus + 1), dur)) return std::nullopt;
    rest = rest.substr(0, plus);
  }
  double start = 0.0;
  if (!parse_double(rest, start)) return std::nullopt;
  return armsim::ArmFaultWindow{*kind, origin + seconds(start), seconds(dur)};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"safety-armsim: simulated PA10 arm controller at the far end of the safetyd safety link"};
  std::string iface;
  bool loopback = false;
  std::string timeline_path = "-";
  double duration_s = 0.0;
  std::string checksum_text;
  bool no_config_check = false;
  int connection_id = 0x5A;
  int command_base = 0x101;
  int arm_base = 0x111;
  double cycle_ms = 20.0;
  double srvt_ms = 10.0;
  double sct_ms = 50.0;
  int resync = 2;
  std::vector<int> foreign_ids;
  double status_cycle_ms = 20.0;
  double tick_ms = 2.0;
  std::vector<std::string> levels;
  std::string pose_text;
  std::vector<std::string> injects;
  std::vector<std::string> arm_faults;
  std::vector<std::string> monitor_injects;
  std::string script = "0:RUN";
  bool restart_needs_stop = false;
  bool log_status = false;
  std::string gpio_sim_dir;
  std::string gpio_offsets = "0,1,2,3,4,5";
  double contactor_ms = 40.0;

  auto* mode = app.add_option_group("mode");
  mode->add_option("--iface", iface, "SocketCAN interface (real time)");
  mode->add_flag("--loopback", loopback, "in-process monitor + arm on simulated time");
  mode->require_option(1);
  app.add_option("--timeline", timeline_path, "JSON-lines timeline file ('-' = stdout)");
  app.add_option("--duration", duration_s, "seconds to run (0 = until SIGINT/SIGTERM; required with --loopback)");
  app.add_option("--config-checksum", checksum_text, "the monitor config checksum the arm accepts (hex or decimal)");
  app.add_flag("--no-config-check", no_config_check, "accept any config checksum (demo only)");
  app.add_option("--connection-id", connection_id, "data ID high byte")->check(CLI::Range(0, 255));
  app.add_option("--command-base-id", command_base, "CAN id of SafetyCommand")->check(CLI::Range(1, 0x7FF));
  app.add_option("--arm-base-id", arm_base, "CAN id of ArmState")->check(CLI::Range(1, 0x7FF));
  app.add_option("--cycle-ms", cycle_ms, "producer cycle");
  app.add_option("--srvt-ms", srvt_ms, "safety-related validation time");
  app.add_option("--sct-ms", sct_ms, "safeguard cycle time");
  app.add_option("--resync", resync, "valid groups needed after an error")->check(CLI::Range(1, 255));
  app.add_option("--foreign-data-id", foreign_ids, "data IDs of other connections on the bus (masquerade diagnosis)");
  app.add_option("--status-cycle-ms", status_cycle_ms, "arm status period");
  app.add_option("--tick-ms", tick_ms, "controller step period");
  app.add_option("--speed-level", levels, "SCALE:STOP_TIME_S:STOP_RAD, ascending (replaces the defaults)");
  app.add_option("--pose", pose_text, "Q1,...,Q7 in degrees: the arm works in place at this pose (replaces the "
                                      "trajectory; speed, stops and acknowledgements behave as before). HIL: the "
                                      "pose the camera scene renders, so the daemon's arm model and self-filter agree");
  app.add_option("--inject", injects, "fault in the arm status sent: KIND@START[+DUR][:DELAY_MS], KIND in "
                                      "drop corrupt corrupt_both repeat delay reorder masquerade");
  app.add_option("--arm-fault", arm_faults, "arm-side fault: KIND@START[+DUR], KIND in ignore_stop no_ack silent "
                                            "internal_fault freeze_joints feedback_a_stuck feedback_b_stuck "
                                            "contactor_welded");
  app.add_option("--script", script, "loopback monitor: T:RUN|SLOW|STOP|FAULT|SILENT[:SPEED[:FIELD_SET]],...");
  app.add_option("--monitor-inject", monitor_injects, "loopback: fault in the commands sent by the monitor");
  app.add_flag("--restart-needs-stop", restart_needs_stop, "after a link error, resume only after a STOP command");
  app.add_flag("--log-status", log_status, "one timeline line per status transmission");
  app.add_option("--gpio-sim-dir", gpio_sim_dir, "--iface: gpio-sim chip folder (sim_gpioN/) wired as the arm's side");
  app.add_option("--gpio-offsets", gpio_offsets, "perm_a,perm_b,full_speed,feedback_a,feedback_b,edm[,feedback_full_speed]");
  app.add_option("--contactor-ms", contactor_ms, "contactor pull-in / drop-out delay");
  CLI11_PARSE(app, argc, argv);

  ArmControllerConfig cfg;
  cfg.protocol.connection_id = static_cast<std::uint8_t>(connection_id);
  cfg.protocol.command_base_id = static_cast<std::uint32_t>(command_base);
  cfg.protocol.arm_base_id = static_cast<std::uint32_t>(arm_base);
  cfg.protocol.cycle = millis(cycle_ms);
  cfg.protocol.srvt = millis(srvt_ms);
  cfg.protocol.sct = millis(sct_ms);
  cfg.protocol.resync_groups = static_cast<std::uint8_t>(resync);
  for (const int id : foreign_ids) {
    if (id < 0 || id > 0xFFFF || !cfg.protocol.foreign_data_ids.push_back(static_cast<std::uint16_t>(id))) {
      std::fprintf(stderr, "safety-armsim: bad or too many --foreign-data-id\n");
      return 2;
    }
  }
  if (const auto ok = can::validate(cfg.protocol); !ok) {
    std::fprintf(stderr, "safety-armsim: protocol config: %s\n", can::to_string(ok.error()));
    return 2;
  }
  if (!checksum_text.empty()) {
    char* end = nullptr;
    const unsigned long long v = std::strtoull(checksum_text.c_str(), &end, 0);
    if (end == checksum_text.c_str() || *end != '\0' || v > 0xFFFFFFFFULL) {
      std::fprintf(stderr, "safety-armsim: bad --config-checksum '%s'\n", checksum_text.c_str());
      return 2;
    }
    cfg.expected_config_checksum = static_cast<std::uint32_t>(v);
  } else if (!no_config_check) {
    std::fprintf(stderr, "safety-armsim: give --config-checksum (from safetyd --check-config) or --no-config-check\n");
    return 2;
  }
  if (!levels.empty()) {
    cfg.model.levels = {armsim::SpeedLevel{0.0, 0.0, 0.0}};
    for (const std::string& l : levels) {
      const auto p = split(l, ':');
      armsim::SpeedLevel s;
      if (p.size() != 3 || !parse_double(p[0], s.max_scale) || !parse_double(p[1], s.stop_time_s) ||
          !parse_double(p[2], s.stop_distance_rad)) {
        std::fprintf(stderr, "safety-armsim: bad --speed-level '%s'\n", l.c_str());
        return 2;
      }
      cfg.model.levels.push_back(s);
    }
  }
  if (!pose_text.empty()) {
    const auto q = split(pose_text, ',');
    armsim::Joints pose{};
    bool ok = q.size() == pose.size();
    for (std::size_t i = 0; ok && i < q.size(); ++i) {
      double deg = 0.0;
      ok = parse_double(q[i], deg) && deg >= -360.0 && deg <= 360.0;
      pose[i] = deg * std::numbers::pi / 180.0;
    }
    if (!ok) {
      std::fprintf(stderr, "safety-armsim: bad --pose '%s' (7 joint angles in degrees)\n", pose_text.c_str());
      return 2;
    }
    // Two equal waypoints: the path has zero length, so the joints hold while the speed scale, the stop profile
    // and the acknowledgements run exactly as on a moving path.
    cfg.model.waypoints = {pose, pose};
  }
  if (const char* why = armsim::validate(cfg.model); why[0] != '\0') {
    std::fprintf(stderr, "safety-armsim: arm model: %s\n", why);
    return 2;
  }
  cfg.status_cycle = millis(status_cycle_ms);
  cfg.restart_needs_stop_command = restart_needs_stop;
  cfg.log_status = log_status;
  if (!(tick_ms > 0.0)) {
    std::fprintf(stderr, "safety-armsim: --tick-ms must be > 0\n");
    return 2;
  }

  std::ofstream file;
  std::ostream* out = &std::cout;
  if (timeline_path != "-") {
    file.open(timeline_path, std::ios::out | std::ios::trunc);
    if (!file) {
      std::fprintf(stderr, "safety-armsim: cannot write timeline '%s'\n", timeline_path.c_str());
      return 2;
    }
    out = &file;
  }

  if (loopback) {
    if (!(duration_s > 0.0)) {
      std::fprintf(stderr, "safety-armsim: --loopback needs --duration > 0\n");
      return 2;
    }
    const auto steps = parse_script(script);
    if (!steps) {
      std::fprintf(stderr, "safety-armsim: bad --script '%s'\n", script.c_str());
      return 2;
    }
    FakeClock clock(MonoTime::from_seconds(1.0));
    const MonoTime origin = clock.now();
    can::LoopbackCanBus bus(clock);
    can::LoopbackEndpoint* monitor_ep = bus.add_endpoint();
    can::LoopbackEndpoint* arm_ep = bus.add_endpoint();
    Timeline timeline(origin, out);

    armsim::FaultInjectingTransport monitor_tx(*monitor_ep, cfg.protocol, can::Group::kCommand, clock);
    for (const std::string& s : monitor_injects) {
      const auto inj = armsim::parse_injection(s, origin, cfg.protocol.connection_id);
      if (!inj) {
        std::fprintf(stderr, "safety-armsim: bad --monitor-inject '%s'\n", s.c_str());
        return 2;
      }
      monitor_tx.add(*inj);
    }
    armsim::FaultInjectingTransport arm_tx(*arm_ep, cfg.protocol, can::Group::kArmStatus, clock);
    const std::uint32_t checksum = cfg.expected_config_checksum.value_or(0);
    can::CanStopOutput monitor(monitor_tx, cfg.protocol, checksum, clock);
    can::ArmStatusReceiver monitor_rx(cfg.protocol, origin);
    ArmController controller(cfg, *arm_ep, arm_tx, timeline, origin, &arm_tx);
    for (const std::string& s : injects) {
      const auto inj = armsim::parse_injection(s, origin, cfg.protocol.connection_id);
      if (!inj) {
        std::fprintf(stderr, "safety-armsim: bad --inject '%s'\n", s.c_str());
        return 2;
      }
      arm_tx.add(*inj);
    }
    for (const std::string& s : arm_faults) {
      const auto f = parse_arm_fault_spec(s, origin);
      if (!f) {
        std::fprintf(stderr, "safety-armsim: bad --arm-fault '%s'\n", s.c_str());
        return 2;
      }
      controller.add_arm_fault(*f);
    }

    const Duration tick = millis(tick_ms);
    const MonoTime end = origin + seconds(duration_s);
    bool monitor_healthy = false;
    std::optional<safety::ArmState> monitor_seen_state;
    for (MonoTime now = origin; now <= end; now += tick) {
      clock.set(now);
      const double t = std::chrono::duration<double>(now - origin).count();
      const ScriptStep* current = nullptr;
      for (const ScriptStep& s : *steps) {
        if (s.at_s <= t + 1e-12) current = &s;
      }
      monitor_tx.tick();
      for (const auto& a : monitor_tx.take_applied()) {
        timeline.emit(a.at, "monitor_inject", JsonFields().str("kind", to_string(a.kind)).integer("counter", a.counter));
      }
      if (current != nullptr && !current->silent) {
        safety::Decision d;
        d.state = current->state;
        d.speed_percent = static_cast<std::uint8_t>(current->speed);
        d.field_set = static_cast<std::uint8_t>(current->field_set);
        d.cause = d.state == safety::SafetyState::kRun ? safety::Cause::kNone : safety::Cause::kProtectiveField;
        d.min_distance_mm = 2000;
        d.made_at = now;
        if (monitor.due(d, now)) {
          if (const auto r = monitor.publish(d); !r) {
            timeline.emit(now, "monitor_send_error", JsonFields().integer("code", static_cast<int>(r.error())));
          }
        }
      }
      controller.step(now);
      // The monitor's side of the arm status, as safetyd would see it.
      for (;;) {
        auto got = monitor_ep->receive();
        if (!got || !got->has_value()) break;
        const auto o = monitor_rx.feed(**got);
        if (o.kind == can::FeedKind::kError) {
          timeline.emit(now, "monitor_link_error",
                        JsonFields().str("code", can::to_string(o.error)).str("message", can::to_string(o.message)));
        }
      }
      if (const auto e = monitor_rx.poll(now); e != can::LinkErrc::kNone) {
        timeline.emit(now, "monitor_link_error", JsonFields().str("code", can::to_string(e)));
      }
      if (monitor_rx.healthy() != monitor_healthy) {
        monitor_healthy = monitor_rx.healthy();
        timeline.emit(now, monitor_healthy ? "monitor_link_ok" : "monitor_link_lost");
      }
      if (const auto st = monitor_rx.status(); st && (!monitor_seen_state || *monitor_seen_state != st->state)) {
        monitor_seen_state = st->state;
        timeline.emit(now, "monitor_arm_status",
                      JsonFields().integer("state", static_cast<int>(st->state))
                          .boolean("stop_ack", st->stop_acknowledged)
                          .integer("level", st->speed_level));
      }
    }
    controller.finish(clock.now());
    return 0;
  }

  // Real time over SocketCAN.
  SteadyClock clock;
  can::SocketCanConfig sc;
  sc.interface = iface;
  sc.receive_ids = can::arm_receive_ids(cfg.protocol);
  auto transport = can::SocketCanTransport::open(sc, clock);
  if (!transport) {
    std::fprintf(stderr, "safety-armsim: %s\n", transport.error().message.c_str());
    return 1;
  }
  can::SocketCanTransport& t = **transport;
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  const MonoTime origin = clock.now();
  Timeline timeline(origin, out);
  armsim::FaultInjectingTransport tx(t, cfg.protocol, can::Group::kArmStatus, clock);
  for (const std::string& s : injects) {
    const auto inj = armsim::parse_injection(s, origin, cfg.protocol.connection_id);
    if (!inj) {
      std::fprintf(stderr, "safety-armsim: bad --inject '%s'\n", s.c_str());
      return 2;
    }
    tx.add(*inj);
  }
  ArmController controller(cfg, t, tx, timeline, origin, &tx);
  for (const std::string& s : arm_faults) {
    const auto f = parse_arm_fault_spec(s, origin);
    if (!f) {
      std::fprintf(stderr, "safety-armsim: bad --arm-fault '%s'\n", s.c_str());
      return 2;
    }
    controller.add_arm_fault(*f);
  }
  timeline.emit(origin, "socketcan",
                JsonFields().str("iface", iface).integer("timestamp_mode", static_cast<int>(t.timestamp_mode())));

  std::optional<armsim::GpioSimWiring> wiring;
  if (!gpio_sim_dir.empty()) {
    armsim::GpioSimConfig gc;
    gc.chip_dir = gpio_sim_dir;
    gc.contactor_delay = millis(contactor_ms);
    if (!armsim::parse_gpio_offsets(gpio_offsets, gc)) {
      std::fprintf(stderr, "safety-armsim: bad --gpio-offsets '%s'\n", gpio_offsets.c_str());
      return 2;
    }
    wiring.emplace(gc);
    if (const std::string why = wiring->check(); !why.empty()) {
      std::fprintf(stderr, "safety-armsim: %s\n", why.c_str());
      return 1;
    }
    controller.set_hardwired(false, false);  // no power until safetyd energises both channels
  }

  const Duration tick = millis(tick_ms);
  MonoTime next = origin;
  const bool bounded = duration_s > 0.0;
  const MonoTime end = origin + seconds(bounded ? duration_s : 0.0);
  while (g_stop == 0) {
    const MonoTime now = clock.now();
    if (bounded && now >= end) break;
    if (now >= next) {
      if (wiring) {
        armsim::GpioSimFaults f;
        f.feedback_a_stuck = controller.arm_fault_active(armsim::ArmFault::kFeedbackAStuck, now);
        f.feedback_b_stuck = controller.arm_fault_active(armsim::ArmFault::kFeedbackBStuck, now);
        f.contactor_welded = controller.arm_fault_active(armsim::ArmFault::kContactorWelded, now);
        std::string err;
        if (!wiring->step(now, f, err)) {
          timeline.emit(now, "gpio_error", JsonFields().str("message", err));
          controller.set_hardwired(false, false);  // fail closed: no readable permission, no power
        } else {
          controller.set_hardwired(wiring->contactor_closed(), wiring->full_speed());
          if (wiring->take_changed()) {
            timeline.emit(now, "gpio", JsonFields().boolean("permitted", wiring->permitted())
                                           .boolean("full_speed", wiring->full_speed())
                                           .boolean("contactor_closed", wiring->contactor_closed()));
          }
        }
      }
      controller.step(now);
      next = next + tick;
      if (next < now) next = now + tick;  // fell behind (e.g. TCG): do not try to catch up in a burst
    }
    const auto wait_ns = (next - clock.now()).count();
    pollfd p{t.poll_fd(), POLLIN, 0};
    const int timeout_ms = wait_ns <= 0 ? 0 : static_cast<int>((wait_ns + 999'999) / 1'000'000);
    (void)::poll(&p, 1, timeout_ms);
  }
  controller.finish(clock.now());
  return 0;
}

// safetyd: the composition root. Parses the command line, loads and validates the configuration, builds the
// pipeline and the output channels, and runs them (daemon/runtime.hpp) until SIGTERM; SIGHUP validates a new
// configuration and, only when it is valid, rebuilds everything with it.
#include <CLI/CLI.hpp>

#include <cinttypes>
#include <cstdio>
#include <memory>
#include <string>

#include "config/daemon_config.hpp"
#include "core/clock.hpp"
#include "daemon/journal.hpp"
#include "daemon/notifier.hpp"
#include "daemon/pipeline_factory.hpp"
#include "daemon/realtime.hpp"
#include "daemon/run_marker.hpp"
#include "daemon/runtime.hpp"
#include "daemon/safety_wiring.hpp"
#include "safety/monitor.hpp"
#include "daemon/stdout_sink.hpp"

namespace {

using namespace safetyd;

double ms(Duration d) { return static_cast<double>(d.count()) * 1e-6; }

void print_check(const config::DaemonConfig& c) {
  const auto t = config::derive_timing(c);
  std::printf("config %s: OK\n", c.source_file.c_str());
  std::printf("checksum fnv1a64 0x%016" PRIx64 "\n", c.checksum);
  std::printf("cameras: source %s, %.1f fps, %dx%d, max stereo skew %.1f ms\n", config::to_string(c.cameras.source),
              c.cameras.fps, c.cameras.width, c.cameras.height, ms(c.cameras.max_stereo_skew));
  std::printf("timing: frame period %.3f ms, processing deadline %.1f ms (%.2f frame periods), output cycle %.1f ms, "
              "SCT %.1f ms\n",
              ms(c.timing.frame_period), ms(c.timing.processing_deadline), t.frames_per_deadline,
              ms(c.timing.output_cycle), ms(c.timing.sct));
  std::printf("derived: system response (frame + deadline + output) %.1f ms; a decision older than %.1f ms is "
              "replaced by STOP at the output\n",
              ms(t.system_response), ms(t.decision_max_age));
  const safety::SeparationConfig sep = config::to_separation_config(c);
  for (std::size_t i = 0; i < c.zones.field_sets.size(); ++i) {
    const auto& f = c.zones.field_sets[i];
    std::printf("field set %zu \"%s\" (speed level %d): protective %.3f m, warning %.3f m, SLOW at %d%%\n", i,
                f.name.c_str(), f.speed_level, f.protective_m, f.warning_m, f.slow_speed_percent);
    if (auto terms = safety::minimum_separation(sep, static_cast<std::uint8_t>(f.speed_level))) {
      std::printf("  minimum protective separation: %s\n", safety::describe(*terms).c_str());
    }
  }
  std::printf("restart: %s; minimum STOP time %.0f ms\n", config::to_string(c.zones.restart), ms(c.zones.min_stop_time));
  std::printf("outputs: can %s, gpio %s, stdout %s\n", c.outputs.can.enabled ? c.outputs.can.interface.c_str() : "off",
              c.outputs.gpio.enabled ? c.outputs.gpio.chip.c_str() : "off", c.outputs.stdout_sink ? "on" : "off");
}

struct Built {
  std::unique_ptr<daemon::Pipeline> pipeline;
  daemon::BuiltOutputs outputs;
};

Expected<Built, std::string> build(const config::DaemonConfig& c, const MonotonicClock& clock,
                                   safety::StartCondition start) {
  Built b;
  auto outputs = daemon::make_outputs(c, clock);
  if (!outputs) return unexpected(outputs.error());
  b.outputs = std::move(*outputs);
  auto p = daemon::make_pipeline(c, clock, b.outputs.can, start);
  if (!p) return unexpected(p.error());
  b.pipeline = std::move(*p);
  return b;
}

int run_daemon(const std::string& path) {
  auto log = daemon::make_default_log_sink();
  auto loaded = config::load_daemon_config(path);
  if (!loaded) {
    std::fprintf(stderr, "%s", loaded.error().to_string().c_str());
    log->message(daemon::LogLevel::kError, "configuration rejected, not starting: " + path);
    return 2;
  }
  auto cfg = std::make_shared<const config::DaemonConfig>(std::move(*loaded));

  // Before any thread exists, so that every thread inherits the mask and only the signalfd sees the signals.
  auto sfd = daemon::block_signals_to_fd();
  if (!sfd) {
    log->message(daemon::LogLevel::kError, sfd.error());
    return 1;
  }
  daemon::SdNotifier notifier;
  SteadyClock clock;

  // Crash-latched restart (issue 8): a marker left by the previous run means it never shut down cleanly (SIGKILL,
  // crash, watchdog abort). The monitor then starts with "previous run ended abnormally" latched, which only a
  // reset clears: a restart by systemd must not resume the arm on its own. The path stays the first config's
  // for the whole process (a reload does not move it).
  const std::string marker = cfg->daemon.run_marker;
  auto found = daemon::begin_run(marker);
  if (!found) {
    log->message(daemon::LogLevel::kError, "cannot start: " + found.error() + " (a crash could not be latched)");
    return 1;
  }
  bool crash_latched = *found;  // until a reset is accepted
  if (crash_latched) {
    log->message(daemon::LogLevel::kWarning, "previous run ended abnormally (run marker " + marker +
                                                 " found): FAULT latched until a reset");
  }

  for (;;) {
    const config::DaemonConfig& c = *cfg;
    if (c.daemon.mlockall) {
      if (auto r = daemon::lock_memory(); !r) {
        log->message(daemon::LogLevel::kError, r.error());
        return 1;
      }
    }
    auto built = build(c, clock,
                       crash_latched ? safety::StartCondition::kAfterAbnormalEnd : safety::StartCondition::kClean);
    if (!built) {
      log->message(daemon::LogLevel::kError, "cannot start: " + built.error());
      return 1;
    }
    std::array<drivers::StopOutput*, daemon::kMaxOutputs> outs{};
    std::size_t n = 0;
    for (auto& o : built->outputs.owned) {
      if (n < outs.size()) outs[n++] = o.get();
    }
    char sum[32];
    std::snprintf(sum, sizeof sum, "0x%016" PRIx64, c.checksum);
    log->message(daemon::LogLevel::kInfo, "starting with " + c.source_file + " (checksum " + sum + ")");

    daemon::RuntimeOptions opt;
    opt.output_cycle = c.timing.output_cycle;
    opt.decision_max_age = config::derive_timing(c).decision_max_age;
    opt.status_period = c.daemon.status_period;
    // A stage is stalled when it misses several of its own deadlines in a row; at least half a second so that
    // a busy host does not cause restarts.
    opt.stall_limit = std::max<Duration>(std::chrono::milliseconds(500),
                                         4 * (c.timing.frame_period + c.timing.processing_deadline));
    opt.run_for = Duration{static_cast<std::int64_t>(c.daemon.run_seconds * 1e9)};
    opt.signal_fd = *sfd;
    opt.socket_path = c.daemon.socket_path;
    opt.reset_group = c.daemon.reset_group;
    opt.config_checksum = c.checksum;
    opt.status_out = stdout;
    opt.fifo_priority = c.daemon.sched_fifo_priority;
    opt.cpus = c.daemon.cpu_affinity;
    opt.output_cpus = c.daemon.output_cpu_affinity;
    std::shared_ptr<const config::DaemonConfig> next;
    opt.validate_reload = [&]() -> Expected<void, std::string> {
      auto r = config::load_daemon_config(path);
      if (!r) return unexpected(r.error().to_string());
      next = std::make_shared<const config::DaemonConfig>(std::move(*r));
      return {};
    };
    drivers::gpio::GpioStopOutput* gpio = built->outputs.gpio;
    opt.poll_reset_input = [gpio] { return gpio != nullptr && gpio->take_reset(); };
    log->message(daemon::LogLevel::kInfo, "outputs: " + built->outputs.description);
    daemon::StdoutSink* sink = built->outputs.stdout_sink;
    opt.on_tick = [sink] {
      if (sink != nullptr) sink->flush(stdout);
    };

    daemon::Runtime runtime(*built->pipeline, outs, n, notifier, *log, clock, std::move(opt));
    const daemon::RunResult r = runtime.run();
    if (r.reset_accepted) crash_latched = false;
    switch (r.reason) {
      case daemon::ExitReason::kReload:
        // The new monitor starts from its initial state: without this, a reload would clear a latched fault
        // without a reset (with automatic restart the arm would run again once the field is clear).
        if (r.fault_at_exit) {
          crash_latched = true;
          log->message(daemon::LogLevel::kWarning,
                       "reload while a fault is latched: the new configuration starts latched (0x1011) until a reset");
        }
        log->message(daemon::LogLevel::kInfo, "reloading " + path);
        cfg = next;
        continue;
      case daemon::ExitReason::kSignal:
      case daemon::ExitReason::kRequested:
      case daemon::ExitReason::kTimeUp:
      case daemon::ExitReason::kSourceEnded:
        // A clean stop with the crash latch still unreset keeps the marker: stopping and starting again must not
        // be a way around the reset.
        if (crash_latched) {
          log->message(daemon::LogLevel::kWarning,
                       "run marker " + marker + " kept: the previous abnormal end was not reset");
        } else if (auto e = daemon::end_run_cleanly(marker); !e) {
          log->message(daemon::LogLevel::kError, e.error());
          return 1;
        }
        return 0;
      case daemon::ExitReason::kFatal: return 1;
    }
    return 1;
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"safetyd: stereo fisheye safety monitor for a mobile manipulator"};
  std::string config_path;
  std::string check_path;
  bool print_schema = false;
  app.add_option("--config", config_path, "configuration file to run with (TOML)");
  app.add_option("--check-config", check_path,
                 "validate a configuration, print the derived numbers and its checksum, and exit (non-zero on any "
                 "problem)");
  app.add_flag("--print-schema", print_schema, "print every configuration key with type, unit, default and range");
  CLI11_PARSE(app, argc, argv);

  if (print_schema) {
    std::fputs(config::format_schema(config::daemon_config_schema()).c_str(), stdout);
    return 0;
  }
  if (!check_path.empty()) {
    auto c = config::load_daemon_config(check_path);
    if (!c) {
      std::fprintf(stderr, "%s", c.error().to_string().c_str());
      std::fprintf(stderr, "config %s: %zu error(s)\n", check_path.c_str(), c.error().errors.size());
      return 2;
    }
    // The safety function validates its own view too (field sizes against the minimum separation, diagnostics
    // against the response time): a config it would refuse at start-up is refused here.
    if (auto m = safety::Monitor::create(daemon::to_monitor_config(*c, 0)); !m) {
      std::fprintf(stderr, "%s: safety monitor: %s\n", check_path.c_str(), m.error().message.c_str());
      return 2;
    }
    if (!daemon::to_chain_config(*c).valid()) {
      std::fprintf(stderr, "%s: perception chain: parameters out of range\n", check_path.c_str());
      return 2;
    }
    print_check(*c);
    return 0;
  }
  if (config_path.empty()) {
    std::fprintf(stderr, "safetyd: --config FILE is required (or --check-config FILE, --print-schema)\n");
    return 2;
  }
  return run_daemon(config_path);
}

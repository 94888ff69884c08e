#include "daemon/runtime.hpp"

#include <poll.h>
#include <signal.h>
#include <sys/signalfd.h>
#include <sys/timerfd.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cinttypes>
#include <cstring>

#include "daemon/realtime.hpp"

namespace safetyd::daemon {
namespace {

int make_timer(Duration period, bool nonblocking) {
  const int fd = ::timerfd_create(CLOCK_MONOTONIC, TFD_CLOEXEC | (nonblocking ? TFD_NONBLOCK : 0));
  if (fd < 0) return -1;
  itimerspec spec{};
  const auto ns = period.count();
  spec.it_interval.tv_sec = static_cast<time_t>(ns / 1'000'000'000);
  spec.it_interval.tv_nsec = static_cast<long>(ns % 1'000'000'000);
  spec.it_value = spec.it_interval;
  if (::timerfd_settime(fd, 0, &spec, nullptr) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

double ms_of(Duration d) { return static_cast<double>(d.count()) * 1e-6; }

std::string hex64(std::uint64_t v) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "0x%016" PRIx64, v);
  return buf;
}

}  // namespace

const char* to_string(ExitReason r) {
  switch (r) {
    case ExitReason::kSignal: return "signal";
    case ExitReason::kReload: return "reload";
    case ExitReason::kSourceEnded: return "source ended";
    case ExitReason::kTimeUp: return "run time elapsed";
    case ExitReason::kFatal: return "fatal error";
    case ExitReason::kRequested: return "stop requested";
  }
  return "invalid";
}

Runtime::Runtime(Pipeline& pipeline, std::array<drivers::StopOutput*, kMaxOutputs> outputs, std::size_t output_count,
                 Notifier& notifier, LogSink& log, const MonotonicClock& clock, RuntimeOptions options)
    : pipeline_(pipeline),
      outputs_(outputs),
      output_count_(output_count),
      notifier_(notifier),
      log_(log),
      clock_(clock),
      opt_(std::move(options)),
      stage_(outputs, output_count, opt_.decision_max_age) {}

Runtime::~Runtime() {
  // run() joins both threads on every path; a detached stuck pipeline thread is the one exception (logged).
  if (output_thread_.joinable()) output_thread_.join();
  if (pipeline_thread_.joinable()) pipeline_thread_.detach();
}

std::uint64_t Runtime::events_dropped() const noexcept {
  return pipeline_events_.dropped() + output_events_.dropped() +
         step_events_dropped_.load(std::memory_order_relaxed);
}

void Runtime::pipeline_main() {
  if (opt_.fifo_priority > 0) {
    if (auto r = set_fifo_priority(opt_.fifo_priority); !r) {
      rt_failed_.store(1);
      pipeline_exited_.store(true);
      return;
    }
  }
  if (!opt_.cpus.empty()) {
    if (auto r = set_cpu_affinity(opt_.cpus); !r) {
      rt_failed_.store(1);
      pipeline_exited_.store(true);
      return;
    }
  }
  while (!stop_threads_.load(std::memory_order_acquire)) {
    ResetRequest rr;
    while (resets_.try_pop(rr)) {
      const MonoTime now = clock_.now();
      const ResetOutcome o = pipeline_.reset(now);
      if (o.accepted) {
        clear_output_fault_.store(true, std::memory_order_release);
        reset_accepted_.store(true, std::memory_order_release);
      }
      Event e;
      e.at = now;
      e.kind = o.accepted ? EventKind::kResetAccepted : EventKind::kResetRefused;
      e.detail = static_cast<std::int32_t>(rr.token);
      e.set_text(o.reason);
      (void)pipeline_events_.try_push(e);
    }
    auto r = pipeline_.step(beats_);
    if (!r) {
      pipeline_end_.store(static_cast<int>(r.error()), std::memory_order_release);
      break;
    }
    // A full ring means the output thread is stuck: it then sends nothing, and the arm controller's SCT stops
    // the arm. The drop is counted.
    (void)decisions_.try_push(r->decision);
    for (const Event& e : r->events) (void)pipeline_events_.try_push(e);  // a full ring counts its drops
    if (r->events_dropped > 0) step_events_dropped_.fetch_add(r->events_dropped, std::memory_order_relaxed);
    shared_.decided_state.store(static_cast<std::uint8_t>(r->decision.state), std::memory_order_relaxed);
    shared_.decided_cause.store(static_cast<std::uint16_t>(r->decision.cause), std::memory_order_relaxed);
    shared_.min_distance_mm.store(r->decision.min_distance_mm, std::memory_order_relaxed);
    shared_.field_set.store(r->decision.field_set, std::memory_order_relaxed);
    shared_.people.store(r->people_tracked, std::memory_order_relaxed);
    shared_.latency_ns.store(r->latency.count(), std::memory_order_relaxed);
    for (std::size_t i = 0; i < 2; ++i) {
      shared_.fps[i].store(r->cameras[i].fps, std::memory_order_relaxed);
      shared_.camera_healthy[i].store(r->cameras[i].healthy, std::memory_order_relaxed);
    }
    shared_.pairs.fetch_add(1, std::memory_order_relaxed);
    if (r->healthy_pair) ready_.first_pair_processed();
  }
  pipeline_exited_.store(true, std::memory_order_release);
}

void Runtime::output_main() {
  if (opt_.fifo_priority > 0) {
    // One level above the pipeline: the output cycle must preempt a long frame.
    if (auto r = set_fifo_priority(std::min(opt_.fifo_priority + 1, 99)); !r) rt_failed_.store(2);
  }
  if (const auto& cpus = opt_.output_cpus.empty() ? opt_.cpus : opt_.output_cpus; !cpus.empty()) {
    if (auto r = set_cpu_affinity(cpus); !r) rt_failed_.store(2);
  }
  const MonoTime timer_start = clock_.now();  // the timer's first expiry is one cycle after this
  const int tfd = make_timer(opt_.output_cycle, false);
  std::uint64_t expired = 0;
  if (tfd < 0) rt_failed_.store(2);
  safety::Decision newest;
  bool have = false;
  bool defined = false;
  bool fault_reported = false;
  while (tfd >= 0 && !stop_threads_.load(std::memory_order_acquire)) {
    std::uint64_t expirations = 0;
    const ssize_t n = ::read(tfd, &expirations, sizeof expirations);
    if (n != static_cast<ssize_t>(sizeof expirations)) {
      if (errno == EINTR) continue;
      break;
    }
    if (expirations > 1) overruns_.fetch_add(expirations - 1, std::memory_order_relaxed);
    {
      // Against the oldest expiry not yet served: with overruns, that cycle's send is the late one.
      const auto due = timer_start + opt_.output_cycle * static_cast<std::int64_t>(expired + 1);
      expired += expirations;
      const auto late = (clock_.now() - due).count();
      const auto bin = static_cast<std::size_t>(std::clamp<std::int64_t>(late / kLatenessBinNs, 0,
                                                                         static_cast<std::int64_t>(kLatenessBins - 1)));
      lateness_[bin].fetch_add(1, std::memory_order_relaxed);
      if (late > lateness_max_ns_.load(std::memory_order_relaxed)) lateness_max_ns_.store(late, std::memory_order_relaxed);
    }
    if (decisions_.drain_newest(newest) > 0) have = true;
    if (clear_output_fault_.exchange(false, std::memory_order_acq_rel)) {
      stage_.clear_output_fault();
      fault_reported = false;
    }
    const MonoTime now = clock_.now();
    const auto r = stage_.cycle(have ? &newest : nullptr, now);
    if (r.all_ok && !defined) {
      defined = true;
      ready_.outputs_defined();
    }
    if (!r.all_ok && !fault_reported) {
      fault_reported = true;
      Event e;
      e.at = now;
      e.kind = EventKind::kOutputError;
      e.state = r.sent.state;
      e.cause = safety::Cause::kOutputFault;
      e.detail = static_cast<std::int32_t>(stage_.last_failed_channel());
      e.set_text(to_string(stage_.last_error()));
      (void)output_events_.try_push(e);
    }
    if (r.changed) (void)output_events_.try_push(transition_event(r.sent, now));
    shared_.sent_state.store(static_cast<std::uint8_t>(r.sent.state), std::memory_order_relaxed);
    shared_.sent_cause.store(static_cast<std::uint16_t>(r.sent.cause), std::memory_order_relaxed);
    beats_.beat(Stage::kOutput);
  }
  // Every exit path of the output thread leaves every channel at STOP.
  const MonoTime now = clock_.now();
  stage_.stop_all(now);
  safety::Decision stop;
  stop.cause = safety::Cause::kShutdown;
  (void)output_events_.try_push(transition_event(stop, now));
  shared_.sent_state.store(static_cast<std::uint8_t>(safety::SafetyState::kStop), std::memory_order_relaxed);
  shared_.sent_cause.store(static_cast<std::uint16_t>(safety::Cause::kShutdown), std::memory_order_relaxed);
  if (tfd >= 0) ::close(tfd);
}

void Runtime::record(const Event& e) {
  history_[history_next_] = e;
  history_next_ = (history_next_ + 1) % history_.size();
  history_count_ = std::min(history_count_ + 1, history_.size());
  log_.event(e);
}

void Runtime::drain_events(MonoTime /*now*/) {
  Event e;
  while (output_events_.try_pop(e)) record(e);
  while (pipeline_events_.try_pop(e)) {
    record(e);
    if ((e.kind == EventKind::kResetAccepted || e.kind == EventKind::kResetRefused) && pending_reset_ &&
        static_cast<std::uint32_t>(e.detail) == *pending_reset_) {
      control_.complete_reset(*pending_reset_, e.kind == EventKind::kResetAccepted, e.text.data());
      pending_reset_.reset();
    }
  }
}

std::string Runtime::status_text() const {
  const auto sent = static_cast<safety::SafetyState>(shared_.sent_state.load());
  const auto sent_cause = static_cast<safety::Cause>(shared_.sent_cause.load());
  const auto decided = static_cast<safety::SafetyState>(shared_.decided_state.load());
  const auto decided_cause = static_cast<safety::Cause>(shared_.decided_cause.load());
  char buf[1024];
  std::snprintf(buf, sizeof buf,
                "state %s\ncause %s\ndecided_state %s\ndecided_cause %s\nmin_distance_mm %d\nfield_set %d\n"
                "people %d\nlatency_ms %.1f\ncamera0 healthy=%s fps=%.1f\ncamera1 healthy=%s fps=%.1f\n"
                "pairs %" PRIu64 "\nready %s\nuptime_s %.1f\nconfig_checksum %s\nevents_dropped %" PRIu64
                "\noutput_overruns %" PRIu64 "\n",
                safety::to_string(sent), cause_text(sent_cause), safety::to_string(decided),
                cause_text(decided_cause), shared_.min_distance_mm.load(), shared_.field_set.load(),
                shared_.people.load(), static_cast<double>(shared_.latency_ns.load()) * 1e-6,
                shared_.camera_healthy[0].load() ? "yes" : "no", shared_.fps[0].load(),
                shared_.camera_healthy[1].load() ? "yes" : "no", shared_.fps[1].load(), shared_.pairs.load(),
                ready_flag_.load() ? "yes" : "no", static_cast<double>((clock_.now() - started_).count()) * 1e-9,
                hex64(opt_.config_checksum).c_str(), events_dropped(), overruns_.load());
  return std::string(buf) + lateness_text() + "pipeline " + wiring_ + "\n" + events_text(3);
}

std::string Runtime::lateness_text() const {
  std::uint64_t total = 0;
  for (const auto& b : lateness_) total += b.load(std::memory_order_relaxed);
  // The upper edge of the bin where the cumulative count reaches q of all cycles.
  auto quantile_us = [&](double q) {
    const auto want = static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(total)));
    std::uint64_t run = 0;
    for (std::size_t i = 0; i < lateness_.size(); ++i) {
      run += lateness_[i].load(std::memory_order_relaxed);
      if (run >= want && run > 0) return static_cast<double>((static_cast<std::int64_t>(i) + 1) * kLatenessBinNs) * 1e-3;
    }
    return 0.0;
  };
  char buf[192];
  std::snprintf(buf, sizeof buf, "output_lateness_us cycles=%" PRIu64 " p50<=%.0f p99<=%.0f p999<=%.0f max=%.0f\n",
                total, quantile_us(0.5), quantile_us(0.99), quantile_us(0.999),
                static_cast<double>(lateness_max_ns_.load(std::memory_order_relaxed)) * 1e-3);
  return buf;
}

std::string Runtime::events_text(int count) const {
  std::string out;
  const std::size_t n = std::min(history_count_, static_cast<std::size_t>(std::max(count, 0)));
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t idx = (history_next_ + history_.size() - n + i) % history_.size();
    out += "event " + format_event(history_[idx]) + "\n";
  }
  return out;
}

void Runtime::status_line(MonoTime now) {
  const auto sent = static_cast<safety::SafetyState>(shared_.sent_state.load());
  const auto cause = static_cast<safety::Cause>(shared_.sent_cause.load());
  const int people = shared_.people.load();
  char dist[32];
  if (people > 0) {
    std::snprintf(dist, sizeof dist, "%.2fm", shared_.min_distance_mm.load() * 1e-3);
  } else {
    std::snprintf(dist, sizeof dist, "none");
  }
  char line[256];
  std::snprintf(line, sizeof line, "t=%.1fs state=%s cause=%s min_distance=%s people=%d latency=%.1fms fps=%.1f/%.1f",
                static_cast<double>((now - started_).count()) * 1e-9, safety::to_string(sent), cause_text(cause), dist, people,
                static_cast<double>(shared_.latency_ns.load()) * 1e-6, shared_.fps[0].load(), shared_.fps[1].load());
  if (opt_.status_out != nullptr) {
    std::fprintf(opt_.status_out, "%s\n", line);
    std::fflush(opt_.status_out);
  }
  char st[128];
  std::snprintf(st, sizeof st, "%s (%s), min distance %s, %d people", safety::to_string(sent), cause_text(cause),
                dist, people);
  // Only changes go to systemd: the notify socket is a bounded datagram queue, and systemd needs no repeats.
  if (last_status_text_ != st) {
    last_status_text_ = st;
    notifier_.status(st);
  }
}

RunResult Runtime::run() {
  started_ = clock_.now();
  wiring_ = pipeline_.describe();
  log_.message(LogLevel::kInfo, "pipeline: " + wiring_);
  for (std::size_t i = 0; i < output_count_; ++i) {
    if (!register_for_panic_stop(outputs_[i])) return {ExitReason::kFatal, "panic hook table is full"};
  }
  if (!opt_.socket_path.empty()) {
    ControlServer::Handlers h;
    h.status = [this] { return status_text(); };
    h.events = [this](int n) { return events_text(n); };
    h.reset = [this]() -> std::optional<std::uint32_t> {
      if (pending_reset_) return std::nullopt;
      const std::uint32_t token = next_reset_token_++;
      if (!resets_.try_push(ResetRequest{token})) return std::nullopt;
      pending_reset_ = token;
      return token;
    };
    if (auto r = control_.open(opt_.socket_path, opt_.reset_group, std::move(h)); !r) {
      return {ExitReason::kFatal, "control socket " + opt_.socket_path + ": " + r.error()};
    }
  }
  const int tick_fd = make_timer(opt_.service_tick, true);
  if (tick_fd < 0) return {ExitReason::kFatal, std::string("timerfd: ") + std::strerror(errno)};

  output_thread_ = std::thread([this] { output_main(); });
  pipeline_thread_ = std::thread([this] { pipeline_main(); });
  set_thread_name(output_thread_, "sd-output");
  set_thread_name(pipeline_thread_, "sd-pipeline");

  WatchdogGate gate(beats_, opt_.stall_limit, started_);
  const std::optional<Duration> wd_period = notifier_.watchdog_period();
  MonoTime last_watchdog = started_ - std::chrono::hours(1);
  MonoTime last_status = started_;
  bool stall_reported = false;
  std::uint64_t reported_drops = 0;
  RunResult result;
  bool done = false;
  std::vector<int> fds;
  std::vector<pollfd> pfds;
  while (!done) {
    fds.clear();
    fds.push_back(tick_fd);
    if (opt_.signal_fd >= 0) fds.push_back(opt_.signal_fd);
    control_.fds(fds);
    pfds.clear();
    for (int fd : fds) pfds.push_back(pollfd{fd, POLLIN, 0});
    if (::poll(pfds.data(), pfds.size(), 1000) < 0 && errno != EINTR) {
      result = {ExitReason::kFatal, std::string("poll: ") + std::strerror(errno)};
      break;
    }
    std::uint64_t ticks = 0;
    (void)::read(tick_fd, &ticks, sizeof ticks);
    if (opt_.signal_fd >= 0) {
      signalfd_siginfo si{};
      while (::read(opt_.signal_fd, &si, sizeof si) == static_cast<ssize_t>(sizeof si)) {
        if (si.ssi_signo == SIGTERM || si.ssi_signo == SIGINT) {
          result = {ExitReason::kSignal, si.ssi_signo == SIGTERM ? "SIGTERM" : "SIGINT"};
          done = true;
        } else if (si.ssi_signo == SIGHUP) {
          notifier_.reloading();
          auto v = opt_.validate_reload ? opt_.validate_reload()
                                        : Expected<void, std::string>(unexpected(std::string("reload unsupported")));
          if (v) {
            result = {ExitReason::kReload, "SIGHUP: new configuration valid"};
            done = true;
          } else {
            log_.message(LogLevel::kError, "reload rejected, the running configuration stays: " + v.error());
            Event e;
            e.at = clock_.now();
            e.kind = EventKind::kConfigRejected;
            e.set_text(v.error().c_str());
            record(e);
            notifier_.ready();  // back to running with the old configuration
          }
        }
      }
    }
    const MonoTime now = clock_.now();
    beats_.beat(Stage::kService);
    drain_events(now);
    if (opt_.on_tick) opt_.on_tick();
    if (opt_.poll_reset_input && opt_.poll_reset_input()) {
      // Token 0: nobody waits for the answer; the outcome is an event like any other.
      if (!resets_.try_push(ResetRequest{0})) log_.message(LogLevel::kWarning, "reset button: request queue full");
    }
    control_.service(now);
    if (ready_.take_ready()) {
      ready_flag_.store(true, std::memory_order_release);
      notifier_.ready();
      log_.message(LogLevel::kInfo, "ready: first healthy stereo pair processed, outputs in a defined state");
    }
    if (const std::uint64_t dropped = events_dropped(); dropped != reported_drops) {
      // The rings never block their producers; what they had to refuse is reported here, off the frame path.
      log_.message(LogLevel::kWarning, "event queue overflow: " + std::to_string(dropped - reported_drops) +
                                           " event(s) dropped (" + std::to_string(dropped) + " in total)");
      reported_drops = dropped;
    }
    const auto verdict = gate.check(now);
    if (verdict.healthy) {
      stall_reported = false;
      if (wd_period && now - last_watchdog >= *wd_period / 2) {
        notifier_.watchdog();
        last_watchdog = now;
      }
    } else if (!stall_reported) {
      stall_reported = true;
      char msg[128];
      std::snprintf(msg, sizeof msg, "stage %s made no progress for %.0f ms: WATCHDOG=1 withheld",
                    to_string(*verdict.stalled), ms_of(verdict.stalled_for));
      log_.message(LogLevel::kError, msg);
      Event e;
      e.at = now;
      e.kind = EventKind::kStageStalled;
      e.detail = static_cast<std::int32_t>(*verdict.stalled);
      e.set_text(msg);
      record(e);
    }
    if (now - last_status >= opt_.status_period) {
      status_line(now);
      last_status = now;
    }
    if (done) break;
    if (const int f = rt_failed_.load(); f != 0) {
      result = {ExitReason::kFatal, f == 1 ? "the pipeline thread could not get its real-time settings"
                                           : "the output thread could not get its real-time settings or timer"};
      break;
    }
    if (const int end = pipeline_end_.load(); end >= 0) {
      const auto e = static_cast<PipelineErrc>(end);
      result = e == PipelineErrc::kSourceEnded ? RunResult{ExitReason::kSourceEnded, "the frame source ended"}
                                               : RunResult{ExitReason::kFatal, e == PipelineErrc::kNotWired
                                                                                   ? "the pipeline is not wired"
                                                                                   : "the frame source failed"};
      break;
    }
    if (stop_requested_.load(std::memory_order_acquire)) {
      result = {ExitReason::kRequested, "stop requested"};
      break;
    }
    if (opt_.run_for.count() > 0 && now - started_ >= opt_.run_for) {
      result = {ExitReason::kTimeUp, "run time elapsed"};
      break;
    }
  }

  // Shutdown: the output thread leaves every channel at STOP before it ends.
  if (result.reason != ExitReason::kReload) notifier_.stopping();
  stop_threads_.store(true, std::memory_order_release);
  if (output_thread_.joinable()) output_thread_.join();
  const MonoTime wait_start = clock_.now();
  while (!pipeline_exited_.load(std::memory_order_acquire) && clock_.now() - wait_start < std::chrono::seconds(2)) {
    ::usleep(5000);
  }
  if (pipeline_exited_.load(std::memory_order_acquire)) {
    if (pipeline_thread_.joinable()) pipeline_thread_.join();
  } else {
    log_.message(LogLevel::kError, "the pipeline thread did not stop within 2 s (stuck stage); leaving it");
  }
  force_stop_registered();
  drain_events(clock_.now());
  if (opt_.on_tick) opt_.on_tick();
  status_line(clock_.now());
  control_.close();
  unregister_all_for_panic_stop();
  ::close(tick_fd);
  log_.message(result.reason == ExitReason::kFatal ? LogLevel::kError : LogLevel::kInfo,
               std::string("stopped (") + to_string(result.reason) + "): " + result.message);
  result.reset_accepted = reset_accepted_.load(std::memory_order_acquire);
  result.fault_at_exit = shared_.decided_state.load(std::memory_order_relaxed) ==
                         static_cast<std::uint8_t>(safety::SafetyState::kFault);
  return result;
}

}  // namespace safetyd::daemon

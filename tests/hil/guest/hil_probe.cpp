// hil_probe: the guest-side probe of the hardware-in-the-loop harness. It runs inside the QEMU-booted Debian kernel
// and proves that the kernel interfaces the daemon relies on behave as the adapters expect, with the same system
// calls: CAN_RAW sockets on vcan with filters and kernel receive timestamps, and libgpiod 1.6 lines on gpio-sim
// whose far side is driven and read through gpio-sim's sysfs attributes. It also reports the run's result to the
// host (serial line + isa-debug-exit port), so a shell script is not trusted with either signal.
//
//   hil_probe can IFACE                      CAN_RAW send/receive, filter, own-message echo, RX timestamps
//   hil_probe gpio OUT_LINE IN_LINE EDGE_LINE gpio-sim lines found by name: output, input, edge events
//   hil_probe result PASS|FAIL               print "RESULT: X" on the console, drain it, exit QEMU via port 0xf4
//   hil_probe notify-then-stall              as a Type=notify main process: READY=1, then never pet the watchdog
//   hil_probe stop-latency IFACE CMD_ID ARM_ID  with a monitor commanding RUN/SLOW on CMD_ID: waits for the arm
//                                            controller's FAULT report on ARM_ID and measures, with kernel RX
//                                            timestamps, its arrival to the first STOP/FAULT command frame after it
//
// Statically linked (libgpiod.a) so it runs in a bare busybox initramfs. Exit status 0 = check passed.

#include <fcntl.h>
#include <gpiod.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <linux/errqueue.h>
#include <linux/net_tstamp.h>
#include <net/if.h>
#include <poll.h>
#include <sys/io.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <termios.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <climits>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstddef>
#include <cstring>
#include <ctime>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace {

// Prints a failure reason with errno text and returns false, so checks read as `if (!x) return fail(...)`.
bool fail(const char* what) {
  std::fprintf(stderr, "hil_probe: %s\n", what);
  return false;
}
bool fail_errno(const char* what) {
  std::fprintf(stderr, "hil_probe: %s: %s\n", what, std::strerror(errno));
  return false;
}

std::int64_t to_ns(const timespec& t) { return static_cast<std::int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec; }

std::int64_t realtime_ns() {
  timespec t{};
  clock_gettime(CLOCK_REALTIME, &t);  // SO_TIMESTAMPING software stamps are CLOCK_REALTIME
  return to_ns(t);
}

// Owns a file descriptor; closes it on every exit path.
class Fd {
 public:
  explicit Fd(int fd) : fd_(fd) {}
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  Fd(Fd&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
  Fd& operator=(Fd&&) = delete;
  ~Fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  [[nodiscard]] int get() const { return fd_; }
  [[nodiscard]] bool ok() const { return fd_ >= 0; }

 private:
  int fd_;
};

// ---------------------------------------------------------------------------------------------------------------
// CAN

struct Received {
  can_frame frame{};
  std::int64_t stamp_ns = 0;  // kernel software RX timestamp
};

Fd open_can(const char* iface) {
  Fd s(::socket(PF_CAN, SOCK_RAW, CAN_RAW));
  if (!s.ok()) {
    fail_errno("socket(PF_CAN)");
    return Fd(-1);
  }
  ifreq ifr{};
  std::strncpy(ifr.ifr_name, iface, IFNAMSIZ - 1);
  if (::ioctl(s.get(), SIOCGIFINDEX, &ifr) < 0) {
    fail_errno("SIOCGIFINDEX");
    return Fd(-1);
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  if (::bind(s.get(), reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) {
    fail_errno("bind(CAN)");
    return Fd(-1);
  }
  const int flags = SOF_TIMESTAMPING_RX_SOFTWARE | SOF_TIMESTAMPING_SOFTWARE;
  if (::setsockopt(s.get(), SOL_SOCKET, SO_TIMESTAMPING, &flags, sizeof flags) < 0) {
    fail_errno("SO_TIMESTAMPING");
    return Fd(-1);
  }
  return s;
}

// Receives one frame within timeout_ms; nullopt on timeout or error (the reason is printed).
std::optional<Received> receive(int fd, int timeout_ms) {
  pollfd p{fd, POLLIN, 0};
  const int r = ::poll(&p, 1, timeout_ms);
  if (r <= 0) {
    if (r == 0) fail("CAN receive timed out");
    else fail_errno("poll");
    return std::nullopt;
  }
  Received out;
  iovec iov{&out.frame, sizeof out.frame};
  alignas(cmsghdr) std::array<char, CMSG_SPACE(sizeof(scm_timestamping)) + 64> control{};
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control.data();
  msg.msg_controllen = control.size();
  const ssize_t n = ::recvmsg(fd, &msg, 0);
  if (n != static_cast<ssize_t>(sizeof(can_frame))) {
    fail_errno("recvmsg(CAN) short or failed");
    return std::nullopt;
  }
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMPING) {
      scm_timestamping ts{};
      std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
      out.stamp_ns = to_ns(ts.ts[0]);
    }
  }
  return out;
}

bool same_frame(const can_frame& a, const can_frame& b) {
  return a.can_id == b.can_id && a.len == b.len && std::memcmp(a.data, b.data, a.len) == 0;
}

bool check_can(const char* iface) {
  Fd tx = open_can(iface);
  Fd rx = open_can(iface);
  if (!tx.ok() || !rx.ok()) return false;

  // The receiver accepts only 0x123: a frame with another id must not reach it (the daemon relies on filters).
  const can_filter filter{0x123, CAN_SFF_MASK};
  if (::setsockopt(rx.get(), SOL_CAN_RAW, CAN_RAW_FILTER, &filter, sizeof filter) < 0)
    return fail_errno("CAN_RAW_FILTER");
  // The sender hears its own frame back: that echo's timestamp is the frame's time on the bus.
  const int one = 1;
  if (::setsockopt(tx.get(), SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &one, sizeof one) < 0)
    return fail_errno("CAN_RAW_RECV_OWN_MSGS");

  can_frame other{};
  other.can_id = 0x124;
  other.len = 1;
  other.data[0] = 0xEE;
  can_frame wanted{};
  wanted.can_id = 0x123;
  wanted.len = 8;
  for (std::uint8_t i = 0; i < 8; ++i) wanted.data[i] = static_cast<std::uint8_t>(0xA0U + i);

  const std::int64_t before = realtime_ns();
  if (::write(tx.get(), &other, sizeof other) != static_cast<ssize_t>(sizeof other)) return fail_errno("write 0x124");
  if (::write(tx.get(), &wanted, sizeof wanted) != static_cast<ssize_t>(sizeof wanted)) return fail_errno("write 0x123");

  const auto got = receive(rx.get(), 2000);
  if (!got) return false;
  const std::int64_t after = realtime_ns();
  if (!same_frame(got->frame, wanted)) return fail("receiver got a frame other than 0x123 (filter or payload wrong)");
  if (got->stamp_ns == 0) return fail("no SCM_TIMESTAMPING on received frame");
  if (got->stamp_ns < before || got->stamp_ns > after) return fail("RX timestamp outside the send/receive window");

  // Own echoes arrive in send order: 0x124 first, then 0x123.
  const auto echo1 = receive(tx.get(), 2000);
  const auto echo2 = receive(tx.get(), 2000);
  if (!echo1 || !echo2) return false;
  if (!same_frame(echo1->frame, other) || !same_frame(echo2->frame, wanted)) return fail("own-message echo wrong");
  if (echo2->stamp_ns == 0 || echo2->stamp_ns < before || echo2->stamp_ns > after)
    return fail("own-message echo timestamp missing or outside the window");

  // Nothing else may be queued at the receiver: 0x124 was filtered out.
  pollfd p{rx.get(), POLLIN, 0};
  if (::poll(&p, 1, 50) != 0) return fail("filtered frame 0x124 reached the receiver");

  std::printf("hil_probe: can %s ok: rx stamp - echo stamp = %lld ns, send->receive %lld us\n", iface,
              static_cast<long long>(got->stamp_ns - echo2->stamp_ns),
              static_cast<long long>((after - before) / 1000));
  return true;
}

// ---------------------------------------------------------------------------------------------------------------
// GPIO (libgpiod 1.6 C API) against gpio-sim

// A gpio line found by name, plus the sysfs folder of gpio-sim's simulated far side of that line.
class SimLine {
 public:
  explicit SimLine(const char* name) : line_(gpiod_line_find(name)) {
    if (line_ == nullptr) return;
    gpiod_chip* chip = gpiod_line_get_chip(line_);
    // /sys/bus/gpio/devices/<chip> resolves to /sys/devices/platform/<dev_name>/<chip>, which holds sim_gpioN.
    const std::string link = std::string("/sys/bus/gpio/devices/") + gpiod_chip_name(chip);
    char resolved[PATH_MAX];
    if (::realpath(link.c_str(), resolved) == nullptr) return;
    sim_ = std::string(resolved) + "/sim_gpio" + std::to_string(gpiod_line_offset(line_));
  }
  SimLine(const SimLine&) = delete;
  SimLine& operator=(const SimLine&) = delete;
  ~SimLine() {
    if (line_ != nullptr) {
      gpiod_line_release(line_);
      gpiod_line_close_chip(line_);
    }
  }
  [[nodiscard]] gpiod_line* line() const { return line_; }
  [[nodiscard]] bool ok() const { return line_ != nullptr && ::access(sim_.c_str(), F_OK) == 0; }
  [[nodiscard]] const std::string& sim() const { return sim_; }

  // The level gpio-sim sees on the line (what the consumer drives, for an output).
  [[nodiscard]] int sim_value() const {
    const std::string path = sim_ + "/value";
    Fd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
    char c = 0;
    if (!fd.ok() || ::read(fd.get(), &c, 1) != 1) return -1;
    return c == '1' ? 1 : (c == '0' ? 0 : -1);
  }
  // Drives the simulated far side of an input line.
  [[nodiscard]] bool set_pull(bool up) const {
    const std::string path = sim_ + "/pull";
    Fd fd(::open(path.c_str(), O_WRONLY | O_CLOEXEC));
    const std::string_view v = up ? "pull-up" : "pull-down";
    return fd.ok() && ::write(fd.get(), v.data(), v.size()) == static_cast<ssize_t>(v.size());
  }

 private:
  gpiod_line* line_;
  std::string sim_;
};

bool check_gpio(const char* out_name, const char* in_name, const char* edge_name) {
  constexpr const char* kConsumer = "hil_probe";
  SimLine out(out_name), in(in_name), edge(edge_name);
  if (!out.ok() || !in.ok() || !edge.ok()) return fail("gpio-sim line not found by name, or its sim_gpio folder");

  // Output: what libgpiod drives must be what the far side sees.
  if (gpiod_line_request_output(out.line(), kConsumer, 0) < 0) return fail_errno("request output");
  if (out.sim_value() != 0) return fail("output driven 0, sim side not 0");
  for (int v : {1, 0, 1}) {
    if (gpiod_line_set_value(out.line(), v) < 0) return fail_errno("set_value");
    if (out.sim_value() != v) return fail("sim side does not follow the driven output");
  }

  // Input: the far side's pull is what libgpiod reads.
  if (gpiod_line_request_input(in.line(), kConsumer) < 0) return fail_errno("request input");
  for (bool up : {true, false, true}) {
    if (!in.set_pull(up)) return fail_errno("write sim pull");
    if (gpiod_line_get_value(in.line()) != (up ? 1 : 0)) return fail("input does not follow the sim pull");
  }

  // Edge events go through the out-of-tree irq_sim (the patched part of the module): both edges must arrive.
  if (!edge.set_pull(false)) return fail_errno("write sim pull");
  if (gpiod_line_request_both_edges_events(edge.line(), kConsumer) < 0) return fail_errno("request events");
  for (bool up : {true, false}) {
    if (!edge.set_pull(up)) return fail_errno("write sim pull");
    const timespec timeout{2, 0};
    const int r = gpiod_line_event_wait(edge.line(), &timeout);
    if (r != 1) return r == 0 ? fail("no edge event within 2 s") : fail_errno("event_wait");
    gpiod_line_event ev{};
    if (gpiod_line_event_read(edge.line(), &ev) < 0) return fail_errno("event_read");
    const int want = up ? GPIOD_LINE_EVENT_RISING_EDGE : GPIOD_LINE_EVENT_FALLING_EDGE;
    if (ev.event_type != want) return fail("edge event of the wrong direction");
  }
  std::printf("hil_probe: gpio ok: out=%s in=%s edge=%s (%s)\n", out_name, in_name, edge_name, out.sim().c_str());
  return true;
}

// ---------------------------------------------------------------------------------------------------------------
// Result to the host: a console line (drained, so it is on the wire before QEMU exits) and the debug-exit port.

[[noreturn]] void report_result(bool pass) {
  const char* line = pass ? "RESULT: PASS\n" : "RESULT: FAIL\n";
  const int fd = ::open("/dev/console", O_WRONLY | O_NOCTTY | O_CLOEXEC);
  if (fd >= 0) {
    const auto n = static_cast<ssize_t>(std::strlen(line));
    if (::write(fd, line, static_cast<std::size_t>(n)) != n) std::perror("hil_probe: write /dev/console");
    ::tcdrain(fd);
    ::close(fd);
  }
  // isa-debug-exit at 0xf4: QEMU exits with (value << 1) | 1, so 0 -> 1 means PASS to the host, 1 -> 3 FAIL.
  if (::ioperm(0xf4, 4, 1) == 0) outb(pass ? 0 : 1, 0xf4);
  std::perror("hil_probe: isa-debug-exit did not end the VM");
  std::exit(2);
}

// ---------------------------------------------------------------------------------------------------------------
// A service that reports ready and then starves its watchdog: proves the guest's systemd watchdog path (SIGABRT,
// restart) that the daemon's stall row of the fault matrix relies on. sd_notify's protocol, without libsystemd.

bool notify_then_stall() {
  const char* path = std::getenv("NOTIFY_SOCKET");
  if (path == nullptr || path[0] == '\0') return fail("NOTIFY_SOCKET not set (not run by systemd as Type=notify?)");
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  const std::size_t len = std::strlen(path);
  if (len >= sizeof addr.sun_path) return fail("NOTIFY_SOCKET path too long");
  std::memcpy(addr.sun_path, path, len);
  if (addr.sun_path[0] == '@') addr.sun_path[0] = '\0';  // abstract namespace
  Fd s(::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0));
  if (!s.ok()) return fail_errno("socket(AF_UNIX)");
  constexpr std::string_view msg = "READY=1";
  const auto alen = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + len);
  if (::sendto(s.get(), msg.data(), msg.size(), 0, reinterpret_cast<sockaddr*>(&addr), alen) < 0)
    return fail_errno("sendto(NOTIFY_SOCKET)");
  for (;;) ::pause();
}

int usage() {
  std::fputs("usage: hil_probe can IFACE | gpio OUT IN EDGE | result PASS|FAIL | notify-then-stall\n", stderr);
  return 2;
}

}  // namespace

// SafetyCommand byte 3 bits 0-1 (docs/protocol.md): 0 RUN, 1 SLOW, 2 STOP, 3 FAULT.
int command_state(const can_frame& f) { return f.len >= 4 ? (f.data[3] & 0x3) : -1; }

// ArmState byte 3 bits 0-2 (docs/protocol.md): 0 RUNNING .. 3 STOPPED, 4 FAULT.
int arm_state(const can_frame& f) { return f.len >= 4 ? (f.data[3] & 0x7) : -1; }

bool parse_id(const char* text, canid_t& id) {
  char* end = nullptr;
  const unsigned long v = std::strtoul(text, &end, 0);
  if (end == text || *end != '\0' || v == 0 || v > CAN_SFF_MASK) return false;
  id = static_cast<canid_t>(v);
  return true;
}

// The latency of the monitor's STOP path on the bus: from the arrival of the first arm-status frame that reports
// the arm controller in FAULT (ArmState on ARM_ID, sent by the arm controller when a fault is injected into it) to
// the first command frame on CMD_ID saying STOP or FAULT. The monitor must react to that report (the arm's own
// fault is a FAULT cause), so the interval is its whole reaction: reading the bus, validating the group, the next
// monitor step and the send. Both times are kernel software RX stamps of one listening socket: the same clock at the
// same place in the stack. A trigger counts only after the monitor commanded RUN/SLOW for a second (there must be a
// STOP to measure); earlier fault reports are skipped and the next one is waited for.
bool stop_latency(const char* iface, const char* cmd_text, const char* arm_text) {
  canid_t cmd_id = 0;
  canid_t arm_id = 0;
  if (!parse_id(cmd_text, cmd_id) || !parse_id(arm_text, arm_id)) return fail("bad CMD_ID or ARM_ID");
  Fd rx = open_can(iface);
  if (!rx.ok()) return false;
  const std::array<can_filter, 2> filters{can_filter{cmd_id, CAN_SFF_MASK}, can_filter{arm_id, CAN_SFF_MASK}};
  if (::setsockopt(rx.get(), SOL_CAN_RAW, CAN_RAW_FILTER, filters.data(), sizeof filters) < 0)
    return fail_errno("CAN_RAW_FILTER");

  const std::int64_t give_up = realtime_ns() + 120'000'000'000;
  std::int64_t moving_since = 0;
  std::int64_t t_trigger = 0;
  while (realtime_ns() < give_up) {
    const auto got = receive(rx.get(), 10'000);
    if (!got) return false;
    if (got->stamp_ns == 0) return fail("no SCM_TIMESTAMPING on a received frame");
    const canid_t id = got->frame.can_id & CAN_SFF_MASK;
    if (t_trigger == 0) {
      if (id == cmd_id) {
        const int st = command_state(got->frame);
        if (st == 0 || st == 1) {
          if (moving_since == 0) moving_since = got->stamp_ns;
        } else {
          moving_since = 0;
        }
      } else if (id == arm_id && arm_state(got->frame) == 4) {
        if (moving_since != 0 && got->stamp_ns - moving_since >= 1'000'000'000) t_trigger = got->stamp_ns;
      }
      continue;
    }
    if (id != cmd_id) continue;
    const int st = command_state(got->frame);
    if (st == 2 || st == 3) {
      std::printf("hil_probe: stop-latency %s: arm FAULT report 0x%03x -> %s frame 0x%03x %lld us\n", iface,
                  static_cast<unsigned>(arm_id), st == 2 ? "STOP" : "FAULT", static_cast<unsigned>(cmd_id),
                  static_cast<long long>((got->stamp_ns - t_trigger) / 1000));
      return true;
    }
    if (got->stamp_ns - t_trigger > 10'000'000'000) return fail("no STOP/FAULT frame within 10 s of the trigger");
  }
  return fail(t_trigger == 0 ? "no arm FAULT report after 1 s of RUN/SLOW within 120 s" : "gave up");
}

int main(int argc, char** argv) {
  const std::span<char*> args(argv, static_cast<std::size_t>(argc));
  if (args.size() < 2) return usage();
  const std::string_view cmd = args[1];
  if (cmd == "can" && args.size() == 3) return check_can(args[2]) ? 0 : 1;
  if (cmd == "gpio" && args.size() == 5) return check_gpio(args[2], args[3], args[4]) ? 0 : 1;
  if (cmd == "result" && args.size() == 3) report_result(std::string_view(args[2]) == "PASS");
  if (cmd == "notify-then-stall" && args.size() == 2) return notify_then_stall() ? 0 : 1;
  if (cmd == "stop-latency" && args.size() == 5) return stop_latency(args[2], args[3], args[4]) ? 0 : 1;
  return usage();
}

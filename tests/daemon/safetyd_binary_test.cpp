// The safetyd executable end to end on a replayed frame folder: --check-config and --print-schema, the systemd
// notify protocol over a real $NOTIFY_SOCKET (no READY=1 while nothing is perceived, WATCHDOG=1 while every
// stage runs, STOPPING=1), safetyctl against the real socket, SIGTERM -> STOP before exit, and SIGHUP with a
// broken and then a valid config.
#include <fcntl.h>
#include <grp.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <atomic>
#include <functional>
#include <mutex>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "config/calibration_io.hpp"
#include "config/reference_file.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using namespace safetyd;

bool wait_until(const std::function<bool()>& pred, std::chrono::milliseconds limit = 20s) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(10ms);
  }
  return pred();
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Proc {
  pid_t pid = -1;
  int status = 0;
  bool exited = false;
  bool wait_exit(std::chrono::milliseconds limit = 20s) {
    return wait_until(
        [&] {
          if (exited) return true;
          const pid_t r = ::waitpid(pid, &status, WNOHANG);
          if (r == pid) exited = true;
          return exited;
        },
        limit);
  }
  [[nodiscard]] int code() const { return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status); }
  ~Proc() {
    if (pid > 0 && !exited) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
    }
  }
};

// Runs `argv` with stdout/stderr to files and extra environment entries.
void spawn(Proc& p, const std::vector<std::string>& args, const fs::path& out, const fs::path& err,
           const std::vector<std::string>& env_extra = {}) {
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  std::vector<std::string> env_store;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string s = *e;
    if (s.rfind("NOTIFY_SOCKET=", 0) == 0 || s.rfind("WATCHDOG_", 0) == 0 || s.rfind("JOURNAL_STREAM=", 0) == 0) {
      continue;
    }
    env_store.push_back(s);
  }
  for (const auto& e : env_extra) env_store.push_back(e);
  std::vector<char*> envp;
  for (auto& e : env_store) envp.push_back(e.data());
  envp.push_back(nullptr);
  ASSERT_EQ(::posix_spawn(&p.pid, argv[0], &fa, nullptr, argv.data(), envp.data()), 0);
  posix_spawn_file_actions_destroy(&fa);
}

int run(const std::vector<std::string>& args, const fs::path& dir, std::string& out, std::string& err) {
  Proc p;
  spawn(p, args, dir / "run.out", dir / "run.err");
  EXPECT_TRUE(p.wait_exit());
  out = slurp(dir / "run.out");
  err = slurp(dir / "run.err");
  return p.code();
}

class SafetydBinary : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/safetyd-bin-XXXXXX";
    ASSERT_NE(::mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Two folders of small frames: 64x48, enough for `seconds` at 30 fps, and a calibration for each camera (a
  // 185-degree KB4 lens looking up, the two cameras 0.40 m apart beside the arm, as on the robot).
  void make_frames(int frames) {
    for (int i = 0; i < 2; ++i) {
      vision::Kb4Params<double> kp;
      kp.fx = kp.fy = 16.0;
      kp.cx = 31.5;
      kp.cy = 23.5;
      kp.k = {0.03, -0.006, 0.0008, -0.00005};
      kp.max_incidence = 92.5 * M_PI / 180.0;
      kp.width = 64;
      kp.height = 48;
      vision::CameraCalibration cal;
      cal.model = vision::Kb4CameraD(kp);
      cal.T_robot_camera = Eigen::Isometry3d(Eigen::Translation3d(0.25, i == 0 ? 0.2 : -0.2, 0.5));
      ASSERT_TRUE(config::save_camera_yaml((dir_ / (i == 0 ? "a.yaml" : "b.yaml")).string(), cal));
    }
    for (const char* cam : {"a", "b"}) {
      fs::create_directories(dir_ / cam);
      for (int i = 0; i < frames; ++i) {
        // A textured, changing scene (a flat image is a covered lens to the diagnostics).
        cv::Mat3b img(48, 64);
        for (int y = 0; y < 48; ++y)
          for (int x = 0; x < 64; ++x) {
            const auto v = static_cast<unsigned char>(40 + ((x / 4 + y / 4) % 2) * 120 + (x * 7 + y * 13 + i) % 17);
            img(y, x) = cv::Vec3b(v, static_cast<unsigned char>(v / 2 + 30), static_cast<unsigned char>(255 - v));
          }
        char name[32];
        std::snprintf(name, sizeof name, "%06d.png", i);
        ASSERT_TRUE(cv::imwrite((dir_ / cam / name).string(), img));
      }
    }
  }

  std::string config_text(double sct_ms = 50.0) const {
    const group* g = ::getgrgid(::getgid());
    std::ostringstream s;
    s << "version = 1\n[cameras]\nsource = \"replay\"\nfps = 30.0\nwidth = 64\nheight = 48\n"
      << "[[cameras.camera]]\nname = \"a\"\nfolder = \"a\"\ncalibration = \"a.yaml\"\n"
      << "[[cameras.camera]]\nname = \"b\"\nfolder = \"b\"\ncalibration = \"b.yaml\"\n"
      << "[timing]\nframe_period_ms = 33.333\nprocessing_deadline_ms = 50.0\nsct_ms = " << sct_ms << "\n"
      << "[perception]\nmin_blob_px = 10\nmax_blob_px = 3000\ndetection_capability_mm = 1000.0\n"
      << "[robot]\n[[robot.speed_level]]\nlevel = 0\nmax_tcp_speed_mps = 0.25\nstop_time_ms = 200.0\n"
      << "stop_distance_m = 0.05\n"
      << "[zones]\n[[zones.field_set]]\nname = \"slow\"\nspeed_level = 0\nprotective_m = 1.7\nwarning_m = 2.5\n"
      << "[outputs]\nstdout = true\n"
      << "[daemon]\nsocket_path = \"" << (dir_ / "ctl.sock").string() << "\"\nreset_group = \""
      << (g != nullptr ? g->gr_name : "root") << "\"\nstatus_period_ms = 200.0\n";
    return s.str();
  }

  fs::path write_config(const std::string& text) const {
    const fs::path p = dir_ / "safetyd.toml";
    std::ofstream(p) << text;
    return p;
  }

  fs::path dir_;
};

TEST_F(SafetydBinary, CheckConfigPrintsDerivedNumbersOrFailsWithFileAndLine) {
  const fs::path good = write_config(config_text());
  std::string out, err;
  EXPECT_EQ(run({SAFETYD_BINARY, "--check-config", good.string()}, dir_, out, err), 0) << err;
  EXPECT_NE(out.find("checksum fnv1a64 0x"), std::string::npos) << out;
  EXPECT_NE(out.find("system response (frame + deadline + output) 103.3 ms"), std::string::npos) << out;

  const fs::path bad = write_config(config_text(10.0));  // SCT below the 20 ms output cycle
  EXPECT_EQ(run({SAFETYD_BINARY, "--check-config", bad.string()}, dir_, out, err), 2);
  EXPECT_NE(err.find(bad.string() + ":"), std::string::npos) << err;
  EXPECT_NE(err.find("timing.output_cycle_ms: output cycle 20 ms must be below the SCT 10 ms"), std::string::npos)
      << err;

  EXPECT_EQ(run({SAFETYD_BINARY, "--config", bad.string()}, dir_, out, err), 2);  // the daemon refuses it too
}

TEST_F(SafetydBinary, RefusesToStartWhenAnEnabledOutputCannotBeOpened) {
  // Fail closed: an enabled channel that cannot be opened (no such CAN interface here) stops the start-up.
  make_frames(3);
  std::string text = config_text();
  text += "[outputs.can]\nenabled = true\ninterface = \"safetyd-nocan\"\n";
  const fs::path cfg = write_config(text);
  std::string out, err;
  EXPECT_EQ(run({SAFETYD_BINARY, "--config", cfg.string()}, dir_, out, err), 1);
  EXPECT_NE(err.find("cannot start: outputs.can safetyd-nocan"), std::string::npos) << err;
  EXPECT_EQ(out.find("decision "), std::string::npos) << out;
}

TEST_F(SafetydBinary, RefusesToStartWhenTheRigCannotResolveTheDetectionCapability) {
  // The 64x48 replay rig (fx 16) with the 2.5 m warning field: a 1000 mm object at the field's edge images to
  // about 16 px (safety/detectability.hpp); a 200 mm one to under 1 px, below min_blob_px 10: refused, naming it.
  make_frames(3);
  std::string text = config_text();
  const std::string key = "detection_capability_mm = 1000.0\n";
  text.replace(text.find(key), key.size(), "detection_capability_mm = 200.0\n");
  const fs::path cfg = write_config(text);
  std::string out, err;
  EXPECT_EQ(run({SAFETYD_BINARY, "--config", cfg.string()}, dir_, out, err), 1) << err;
  EXPECT_NE(err.find("cannot start: installation check: a 200 mm object (perception.detection_capability_mm)"),
            std::string::npos) << err;
  EXPECT_NE(err.find("below perception.min_blob_px 10"), std::string::npos) << err;
  EXPECT_EQ(out.find("decision "), std::string::npos) << out;
}

TEST_F(SafetydBinary, RefusesToStartWithAReferenceOfAnotherCalibrationOrSize) {
  // Fail closed: a commissioning reference recorded with another calibration (or image size) stops the start-up
  // with a message naming it; nothing is decided from it.
  make_frames(3);
  for (const auto& [w, h, cal, expect] :
       {std::tuple<int, int, std::uint32_t, std::string>{64, 48, 0xdeadbeefU, "calibration checksum 0xdeadbeef"},
        std::tuple<int, int, std::uint32_t, std::string>{32, 24, 0xdeadbeefU, "recorded at 32x24, the cameras give 64x48"}}) {
    config::CommissioningReference r;
    r.width = w;
    r.height = h;
    r.calibration_checksum = cal;
    r.frames = 2;
    for (auto& c : r.cameras) {
      c.mean = cv::Mat(h, w, CV_32FC3, cv::Scalar::all(100));
      c.sigma = cv::Mat(h, w, CV_32FC3, cv::Scalar::all(2));
      c.known = cv::Mat1b(h, w, static_cast<std::uint8_t>(255));
    }
    ASSERT_TRUE(config::save_reference((dir_ / "ref.bin").string(), r));
    std::string text = config_text();
    const std::string key = "[perception]\n";
    text.replace(text.find(key), key.size(), key + "reference_file = \"ref.bin\"\n");
    const fs::path cfg = write_config(text);
    std::string out, err;
    EXPECT_EQ(run({SAFETYD_BINARY, "--config", cfg.string()}, dir_, out, err), 1) << err;
    EXPECT_NE(err.find("cannot start: perception.reference_file: commissioning reference " + (dir_ / "ref.bin").string()),
              std::string::npos) << err;
    EXPECT_NE(err.find(expect), std::string::npos) << err;
    EXPECT_EQ(out.find("decision "), std::string::npos) << out;
  }
}

TEST_F(SafetydBinary, PrintSchema) {
  std::string out, err;
  EXPECT_EQ(run({SAFETYD_BINARY, "--print-schema"}, dir_, out, err), 0);
  EXPECT_NE(out.find("timing.sct_ms"), std::string::npos);
  EXPECT_NE(out.find("zones.field_set[].protective_m"), std::string::npos);
}

// Collects sd_notify datagrams sent to a socket we own, reading continuously as systemd does (the datagram
// queue is short; a reader that stops would block the sender).
class NotifySocket {
 public:
  explicit NotifySocket(const fs::path& path) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
    // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast)
    ok_ = ::bind(fd_, reinterpret_cast<const sockaddr*>(&a), sizeof a) == 0;
    timeval tv{0, 50'000};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    reader_ = std::thread([this] {
      char buf[4096];
      while (!stop_.load()) {
        const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
        if (n > 0) {
          std::lock_guard<std::mutex> l(m_);
          all_ += std::string(buf, static_cast<std::size_t>(n)) + "\n";
        }
      }
    });
  }
  ~NotifySocket() {
    stop_.store(true);
    reader_.join();
    ::close(fd_);
  }
  bool ok() const { return ok_; }
  std::string messages() {
    std::lock_guard<std::mutex> l(m_);
    return all_;
  }
  bool has(const std::string& m) { return messages().find(m) != std::string::npos; }

 private:
  int fd_ = -1;
  bool ok_ = false;
  std::atomic<bool> stop_{false};
  std::mutex m_;
  std::string all_;
  std::thread reader_;
};

TEST_F(SafetydBinary, RunsReplayTalksToSystemdAndStopsOnSigterm) {
  make_frames(600);  // 20 s of frames: the run ends by SIGTERM, not by the end of the replay
  const fs::path cfg = write_config(config_text());
  NotifySocket notify(dir_ / "notify.sock");
  ASSERT_TRUE(notify.ok());
  Proc p;
  spawn(p, {SAFETYD_BINARY, "--config", cfg.string()}, dir_ / "d.out", dir_ / "d.err",
        {"NOTIFY_SOCKET=" + (dir_ / "notify.sock").string(), "WATCHDOG_USEC=400000"});
  ASSERT_TRUE(wait_until([&] { return slurp(dir_ / "d.out").find("decision ") != std::string::npos; }))
      << slurp(dir_ / "d.err");
  ASSERT_TRUE(wait_until([&] { return notify.has("WATCHDOG=1") && notify.has("STATUS=STOP"); }))
      << notify.messages() << slurp(dir_ / "d.err");

  std::string out, err;
  ASSERT_EQ(run({SAFETYCTL_BINARY, "--socket", (dir_ / "ctl.sock").string(), "status"}, dir_, out, err), 0) << err << slurp(dir_ / "d.err");
  EXPECT_NE(out.find("state STOP"), std::string::npos) << out;
  EXPECT_NE(out.find("pipeline source replay"), std::string::npos) << out;
  EXPECT_NE(out.find("ready no"), std::string::npos) << out;
  // A replay has no arm controller: without arm status nothing is perceived and a reset is refused with the reason.
  EXPECT_EQ(run({SAFETYCTL_BINARY, "--socket", (dir_ / "ctl.sock").string(), "reset"}, dir_, out, err), 1);
  EXPECT_NE(err.find("ERR refused"), std::string::npos) << err;
  EXPECT_EQ(run({SAFETYCTL_BINARY, "--socket", (dir_ / "ctl.sock").string(), "events", "8"}, dir_, out, err), 0);
  EXPECT_NE(out.find("reset-refused"), std::string::npos) << out;

  ASSERT_EQ(::kill(p.pid, SIGTERM), 0);
  ASSERT_TRUE(p.wait_exit());
  EXPECT_EQ(p.code(), 0) << slurp(dir_ / "d.err");
  EXPECT_TRUE(notify.has("STOPPING=1"));
  // Without arm status (no CAN link, not a simulation) no pair counts as processed and READY=1 is never sent.
  EXPECT_FALSE(notify.has("READY=1")) << notify.messages();
  const std::string decisions = slurp(dir_ / "d.out");
  EXPECT_NE(decisions.find("state=STOP cause=shutdown"), std::string::npos) << decisions;
  EXPECT_EQ(decisions.find("state=RUN"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir_ / "ctl.sock"));
}

// Incident clips (daemon.recorder_folder): a replay with no arm controller raises the arm-status-timeout FAULT;
// the daemon writes the second before it and the second after it. The expected pair count and frame size come
// from the config (30 fps, 1 s history + 1 s after; two 64x48 cameras side by side over a 40 px status bar),
// and the clip is read back with OpenCV's own decoder.
TEST_F(SafetydBinary, WritesAnAnnotatedIncidentClipWhenAFaultIsRaised) {
  make_frames(600);
  const fs::path cfg = write_config(config_text() + "recorder_folder = \"events\"\nrecorder_seconds = 1.0\n");
  Proc p;
  spawn(p, {SAFETYD_BINARY, "--config", cfg.string()}, dir_ / "d.out", dir_ / "d.err");
  fs::path incident;
  ASSERT_TRUE(wait_until(
      [&] {
        if (!fs::exists(dir_ / "events")) return false;
        for (const auto& e : fs::directory_iterator(dir_ / "events")) {
          if (fs::exists(e.path() / "event.txt") && slurp(e.path() / "event.txt").find("pairs:") != std::string::npos) {
            incident = e.path();
            return true;
          }
        }
        return false;
      },
      40s))
      << slurp(dir_ / "d.err");
  ASSERT_EQ(::kill(p.pid, SIGTERM), 0);
  ASSERT_TRUE(p.wait_exit());
  EXPECT_EQ(p.code(), 0) << slurp(dir_ / "d.err");

  const std::string ev = slurp(incident / "event.txt");
  EXPECT_NE(ev.find("to: FAULT"), std::string::npos) << ev;
  // The cause in the clip is the one the daemon reported when the fault was raised.
  const auto cpos = ev.find("cause: 0x");
  ASSERT_NE(cpos, std::string::npos) << ev;
  const std::string code = ev.substr(cpos + 9, ev.find(' ', cpos + 9) - (cpos + 9));
  EXPECT_NE(incident.filename().string().find("-FAULT-0x" + std::string(4 - std::min<std::size_t>(4, code.size()), '0') + code),
            std::string::npos)
      << incident << " " << ev;
  const auto ppos = ev.find("pairs: ");
  const int pairs = std::atoi(ev.c_str() + ppos + 7);
  EXPECT_GT(pairs, 0);
  EXPECT_LE(pairs, 60);  // ceil(1 s x 30 fps) before + ceil(1 s x 30 fps) after

  cv::VideoCapture clip((incident / "clip.avi").string(), cv::CAP_FFMPEG);
  ASSERT_TRUE(clip.isOpened());
  int frames = 0;
  cv::Mat f;
  while (clip.read(f)) {
    EXPECT_EQ(f.cols, 128);
    EXPECT_EQ(f.rows, 88);
    ++frames;
  }
  EXPECT_EQ(frames, pairs);
  const cv::Mat still = cv::imread((incident / "trigger.png").string());
  ASSERT_FALSE(still.empty());
  EXPECT_EQ(still.size(), cv::Size(128, 88));
  // The status bar is drawn in the FAULT colour (purple, BGR 160, 40, 160: docs/safety.md) at the trigger.
  const cv::Vec3b bar = still.at<cv::Vec3b>(86, 2);
  EXPECT_NEAR(bar[0], 160, 12);
  EXPECT_NEAR(bar[1], 40, 12);
  EXPECT_NEAR(bar[2], 160, 12);
}

TEST_F(SafetydBinary, SighupKeepsTheOldConfigWhenTheNewOneIsInvalid) {
  make_frames(600);
  const fs::path cfg = write_config(config_text());
  Proc p;
  spawn(p, {SAFETYD_BINARY, "--config", cfg.string()}, dir_ / "d.out", dir_ / "d.err");
  const std::string ctl = (dir_ / "ctl.sock").string();
  std::string out, err;
  ASSERT_TRUE(wait_until([&] { return run({SAFETYCTL_BINARY, "--socket", ctl, "status"}, dir_, out, err) == 0; }));
  const std::size_t at = out.find("config_checksum ");
  ASSERT_NE(at, std::string::npos);
  const std::string sum_before = out.substr(at, 35);

  std::ofstream(cfg) << "version = 1\n[cameras]\nfps = \"fast\"\n";  // broken
  ASSERT_EQ(::kill(p.pid, SIGHUP), 0);
  ASSERT_TRUE(wait_until([&] { return slurp(dir_ / "d.err").find("reload rejected") != std::string::npos; }))
      << slurp(dir_ / "d.err");
  ASSERT_EQ(run({SAFETYCTL_BINARY, "--socket", ctl, "status"}, dir_, out, err), 0) << err;
  EXPECT_NE(out.find(sum_before), std::string::npos) << "the old configuration must stay: " << out;

  std::ofstream(cfg) << config_text(60.0);  // valid, different
  ASSERT_EQ(::kill(p.pid, SIGHUP), 0);
  ASSERT_TRUE(wait_until([&] {
    return run({SAFETYCTL_BINARY, "--socket", ctl, "status"}, dir_, out, err) == 0 &&
           out.find("config_checksum ") != std::string::npos && out.find(sum_before) == std::string::npos;
  })) << out << slurp(dir_ / "d.err");
  ASSERT_EQ(::kill(p.pid, SIGTERM), 0);
  ASSERT_TRUE(p.wait_exit());
  EXPECT_EQ(p.code(), 0);
}

// An empty simulated room (plus `scene_extra`) at 5 fps with automatic restart, for the latch tests.
std::string latch_test_config(const fs::path& dir, const std::string& scene_extra) {
  std::ofstream(dir / "scene.toml") << "version = 1\nname = \"empty\"\nseed = 5\nduration_s = 3600\nfps = 5.0\n"
                                    << "[rig.intrinsics]\nwidth = 160\nheight = 120\nfx = 40.0\nfy = 40.0\n"
                                    << "cx = 79.5\ncy = 59.5\n" << scene_extra;
  const group* g = ::getgrgid(::getgid());
  std::ostringstream c;
  // 5 fps and generous deadlines: under ASan on a loaded host 10 fps reached only 6 fps (camera timeouts). Field
  // sizes above what the daemon's ISO 13855 / ISO/TS 15066 check requires for this timing (2.408 m, 3.340 m).
  c << "version = 1\n[cameras]\nsource = \"sim\"\nscenario = \"scene.toml\"\nfps = 5.0\nwidth = 160\n"
    << "height = 120\nmax_stereo_skew_ms = 10.0\nbaseline_m = 0.40\nrealtime = true\n"
    << "[[cameras.camera]]\nname = \"cam0\"\n[[cameras.camera]]\nname = \"cam1\"\n"
    << "[timing]\nframe_period_ms = 200.0\nprocessing_deadline_ms = 300.0\ndeadline_frames = 2\n"
    << "output_cycle_ms = 20.0\nsct_ms = 50.0\nsrvt_ms = 10.0\n"
    << "[perception]\nmax_blob_px = 15000\ndetection_capability_mm = 1000.0\n"
    << "[robot]\nhuman_speed_mps = 1.6\narm_reaction_ms = 20.0\n"
    << "[[robot.speed_level]]\nlevel = 0\nmax_tcp_speed_mps = 0.25\nstop_time_ms = 200.0\nstop_distance_m = 0.05\n"
    << "[[robot.speed_level]]\nlevel = 1\nmax_tcp_speed_mps = 1.0\nstop_time_ms = 400.0\nstop_distance_m = 0.25\n"
    << "[zones]\nrestart = \"automatic\"\nauto_restart_clear_ms = 2000.0\nmin_stop_time_ms = 500.0\n"
    << "[[zones.field_set]]\nname = \"reduced\"\nspeed_level = 0\nprotective_m = 2.6\nwarning_m = 3.4\n"
    << "[[zones.field_set]]\nname = \"full\"\nspeed_level = 1\nprotective_m = 3.5\nwarning_m = 4.3\n"
    // Phase 1 is 60 frames (12 s at 5 fps): the rebuild limit must exceed it and one frame (a config rule).
    << "[outputs]\nstdout = true\n[diagnostics]\ncamera_timeout_ms = 480.0\nrebuild_max_ms = 13000.0\n"
    << "[daemon]\nsocket_path = \"" << (dir / "ctl.sock").string() << "\"\nrun_marker = \"running\"\n"
    << "reset_group = \"" << (g != nullptr ? g->gr_name : "root") << "\"\nstatus_period_ms = 200.0\n";
  return c.str();
}

// safetyctl on the latch tests' daemon socket: status checks, operator resets, and the latched hold.
struct LatchControl {
  fs::path dir;
  std::string out, err;
  std::string socket() const { return (dir / "ctl.sock").string(); }
  bool status_has(const std::string& what) {
    return run({SAFETYCTL_BINARY, "--socket", socket(), "status"}, dir, out, err) == 0 &&
           out.find(what) != std::string::npos;
  }
  // RUN, with operator resets for faults a slow host latches meanwhile (camera timeouts under ASan): fail closed.
  bool run_with_resets() {
    return wait_until(
        [&] {
          if (status_has("state RUN\n")) return true;
          (void)run({SAFETYCTL_BINARY, "--socket", socket(), "reset"}, dir, out, err);
          return false;
        },
        120s);
  }
  // For `d`, at every poll: the decision is the latched 0x1011 and nothing but STOP/FAULT goes out (a
  // stale-decision STOP on a slow host is allowed).
  void expect_held_latched(std::chrono::seconds d) {
    const auto hold_until = std::chrono::steady_clock::now() + d;
    while (std::chrono::steady_clock::now() < hold_until) {
      ASSERT_EQ(run({SAFETYCTL_BINARY, "--socket", socket(), "status"}, dir, out, err), 0) << err;
      EXPECT_NE(out.find("decided_state FAULT\ndecided_cause previous-run-abnormal\n"), std::string::npos) << out;
      EXPECT_EQ(out.find("state RUN\n"), std::string::npos) << out;
      EXPECT_EQ(out.find("state SLOW\n"), std::string::npos) << out;
      std::this_thread::sleep_for(200ms);
    }
  }
};

// Crash-latched restart (issue 8). A simulated empty room with automatic restart. After SIGKILL the run marker stays, and the next start is FAULT "previous run ended abnormally" with the
// field clear, longer than the automatic restart's clear time; a clean stop without a reset keeps the marker (a
// stop and start is no way around the reset); after `safetyctl reset` the arm runs, and a clean stop removes it.
TEST_F(SafetydBinary, ASigkilledRunLatchesTheNextStartUntilAReset) {
  const fs::path cfg = write_config(latch_test_config(dir_, ""));
  const fs::path marker = dir_ / "running";  // relative paths resolve against the config's folder
  LatchControl ctl{dir_, {}, {}};

  {  // First start: no marker; the daemon reaches RUN and creates it.
    Proc a;
    spawn(a, {SAFETYD_BINARY, "--config", cfg.string()}, dir_ / "a.out", dir_ / "a.err");
    ASSERT_TRUE(ctl.run_with_resets()) << ctl.out << slurp(dir_ / "a.err");
    EXPECT_TRUE(fs::exists(marker));
    ASSERT_EQ(::kill(a.pid, SIGKILL), 0);
    ASSERT_TRUE(a.wait_exit());
  }
  ASSERT_TRUE(fs::exists(marker)) << "SIGKILL left no marker";

  {  // After the kill: latched, however long the field stays clear; a clean stop without a reset keeps the marker.
    Proc b;
    spawn(b, {SAFETYD_BINARY, "--config", cfg.string()}, dir_ / "b.out", dir_ / "b.err");
    ASSERT_TRUE(wait_until([&] { return ctl.status_has("cause previous-run-abnormal\n"); }, 90s))
        << ctl.out << slurp(dir_ / "b.err");
    // Until the start is complete (the evidence, the minimum stop time and the 2 s clear time all over), and then
    // 3 s more: never RUN.
    ASSERT_TRUE(wait_until([&] { return ctl.status_has("ready yes\n"); }, 90s)) << ctl.out;
    ctl.expect_held_latched(6s);
    ASSERT_EQ(::kill(b.pid, SIGTERM), 0);
    ASSERT_TRUE(b.wait_exit());
    EXPECT_EQ(b.code(), 0) << slurp(dir_ / "b.err");
    EXPECT_EQ(slurp(dir_ / "b.out").find("state=RUN"), std::string::npos);
  }
  ASSERT_TRUE(fs::exists(marker)) << "a clean stop without a reset removed the marker";

  {  // Still latched; a reset releases it once the field is seen clear, and a clean stop then removes the marker.
    Proc d;
    spawn(d, {SAFETYD_BINARY, "--config", cfg.string()}, dir_ / "d.out", dir_ / "d.err");
    ASSERT_TRUE(wait_until([&] { return ctl.status_has("cause previous-run-abnormal\n"); }, 90s))
        << ctl.out << slurp(dir_ / "d.err");
    EXPECT_EQ(slurp(dir_ / "d.out").find("state=RUN"), std::string::npos);
    ASSERT_TRUE(ctl.run_with_resets()) << ctl.out << ctl.err;
    ASSERT_EQ(::kill(d.pid, SIGTERM), 0);
    ASSERT_TRUE(d.wait_exit());
    EXPECT_EQ(d.code(), 0) << slurp(dir_ / "d.err");
  }
  EXPECT_FALSE(fs::exists(marker)) << "a clean stop after the reset kept the marker";
}

// A reload (SIGHUP) builds a new monitor from its initial state. While a fault is latched that must not clear it:
// the new configuration starts latched (0x1011) and, with automatic restart and the field clear, stays FAULT
// until a reset. The scene covers camera 0 from 12 s to 14 s (a latched FAULT, 0x1003).
TEST_F(SafetydBinary, AReloadWhileAFaultIsLatchedKeepsItLatchedUntilAReset) {
  const std::string cover = "[[camera_fault]]\ncamera = 0\nkind = \"cover\"\nstart_s = 12\nend_s = 14\n";
  const fs::path cfg = write_config(latch_test_config(dir_, cover));
  LatchControl ctl{dir_, {}, {}};
  Proc p;
  spawn(p, {SAFETYD_BINARY, "--config", cfg.string()}, dir_ / "d.out", dir_ / "d.err");
  // A latched FAULT: the cover's, or one a slow host latched before it (either serves).
  ASSERT_TRUE(wait_until([&] { return ctl.status_has("decided_state FAULT\n"); }, 120s))
      << ctl.out << slurp(dir_ / "d.err");
  const std::size_t at = ctl.out.find("config_checksum ");
  ASSERT_NE(at, std::string::npos);
  const std::string sum_before = ctl.out.substr(at, 35);

  // A valid, different configuration (another status period), loaded while the FAULT is latched.
  std::string text = latch_test_config(dir_, cover);
  text.replace(text.find("status_period_ms = 200.0"), 24, "status_period_ms = 250.0");
  std::ofstream(cfg) << text;
  ASSERT_EQ(::kill(p.pid, SIGHUP), 0);
  ASSERT_TRUE(wait_until(
      [&] { return ctl.status_has("ready yes\n") && ctl.out.find(sum_before) == std::string::npos; }, 90s))
      << ctl.out << slurp(dir_ / "d.err");
  EXPECT_NE(slurp(dir_ / "d.err").find("reload while a fault is latched"), std::string::npos) << slurp(dir_ / "d.err");
  // Longer than the 2 s automatic restart clear time and the 0.5 s minimum stop time: never RUN or SLOW.
  ctl.expect_held_latched(6s);
  // A reset releases it (repeated: the new run's scene covers the camera again at 12 s).
  ASSERT_TRUE(ctl.run_with_resets()) << ctl.out << slurp(dir_ / "d.err");
  ASSERT_EQ(::kill(p.pid, SIGTERM), 0);
  ASSERT_TRUE(p.wait_exit());
  EXPECT_EQ(p.code(), 0) << slurp(dir_ / "d.err");
}

}  // namespace

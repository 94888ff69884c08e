// Record a simulated scenario through the daemon's real pipeline (simulator -> checks -> person chain -> monitor,
// unpaced) with daemon.decision_log_folder set, then replay the log: every step must reproduce bit for bit.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "config/daemon_config.hpp"
#include "daemon/heartbeat.hpp"
#include "daemon/pipeline_factory.hpp"
#include "safety/decision_log.hpp"

namespace safetyd::daemon {
namespace {

namespace fs = std::filesystem;

std::string read_text(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

std::vector<std::uint8_t> read_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

// Replaces the first line that starts with `start` (std::regex is avoided: g++ 12 warns inside it under ASan).
void set_line(std::string& text, const std::string& start, const std::string& line) {
  std::size_t at = text.find('\n' + start);
  ASSERT_NE(at, std::string::npos) << start;
  ++at;
  const std::size_t end = text.find('\n', at);
  text.replace(at, end - at, line);
}

TEST(DecisionLogReplay, ASimulatedRunThroughTheRealChainReplaysWithoutDifference) {
  const fs::path dir = fs::temp_directory_path() / ("safetyd-dlog-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  // A person walks from the door to 0.75 m of the robot and stands there (walk_in_stop's path, 8 s, 320x240).
  std::ofstream(dir / "scene.toml") << "version = 1\nname = \"dlog\"\nseed = 3\nduration_s = 8\n"
                                    << "[rig.intrinsics]\nwidth = 320\nheight = 240\nfx = 80.0\nfy = 80.0\n"
                                    << "cx = 159.5\ncy = 119.5\n"
                                    << "[[person]]\nid = 1\nstart_s = 2.0\n"
                                    << "  [[person.waypoint]]\n  x_m = -2.5\n  y_m = -3.6\n"
                                    << "  [[person.waypoint]]\n  x_m = 0.35\n  y_m = -1.05\n  speed_mps = 1.2\n"
                                    << "  wait_s = 20.0\n";
  // The demo configuration, unpaced, at the scenario's resolution, with the decision log on and nothing else.
  std::string text = read_text(fs::path(SAFETYD_SOURCE_DIR) / "config/demo.toml");
  set_line(text, "scenario = ", "scenario = \"scene.toml\"");
  set_line(text, "width = ", "width = 320");
  set_line(text, "height = ", "height = 240");
  set_line(text, "realtime = ", "realtime = false");
  set_line(text, "[perception]", "[perception]\nmax_blob_px = 40000\ndetection_capability_mm = 400.0");  // 320x240
  set_line(text, "output_folder = ", "decision_log_folder = \"log\"");
  set_line(text, "recorder_folder = ", "recorder_folder = \"\"");
  set_line(text, "reference_file = ", "# no commissioning reference: the scene differs from the demo's");
  auto cfg = config::parse_daemon_config(text, "demo.toml", dir.string());
  ASSERT_TRUE(cfg.has_value()) << cfg.error().to_string();
  ASSERT_EQ(cfg->daemon.decision_log_folder, (dir / "log").string());

  SteadyClock clock;
  std::size_t steps = 0;
  {
    auto pipeline = make_pipeline(*cfg, clock);
    ASSERT_TRUE(pipeline.has_value()) << pipeline.error();
    Heartbeats beats;
    for (;;) {
      auto r = (*pipeline)->step(beats);
      if (!r) {
        EXPECT_EQ(r.error(), PipelineErrc::kSourceEnded);
        break;
      }
      ++steps;
      if (steps == 150) {
        const auto o = (*pipeline)->reset(clock.now());  // a reset step is recorded as well
        (void)o;
      }
    }
  }  // the writer drains its ring and closes the file

  const fs::path file = dir / "log" / "decisions-000000.sdl";
  ASSERT_TRUE(fs::exists(file));
  auto log = safety::decode_log(read_bytes(file));
  ASSERT_TRUE(log.has_value()) << log.error().message;
  EXPECT_EQ(log->header.config_checksum, cfg->checksum);
  EXPECT_EQ(log->records.size(), steps + 1);  // every frame step and the reset step
  // Not a trivial log: the chain reported the person in some steps. (Which decisions follow depends on the
  // machine's speed: unpaced under ASan on a loaded machine the timeouts fault; the replay must match either way.)
  std::size_t with_person = 0;
  for (const auto& rec : log->records) with_person += rec.in.persons.empty() ? 0U : 1U;
  EXPECT_GT(with_person, 0U);
  auto mon = safety::Monitor::create(log->header.monitor);
  ASSERT_TRUE(mon.has_value());
  const safety::ReplayReport rep = safety::replay_log(*mon, *log);
  EXPECT_EQ(rep.gaps, 0U);
  EXPECT_EQ(rep.steps, steps + 1);
  EXPECT_TRUE(rep.differences.empty()) << rep.differences.size() << " differences, first "
                                       << rep.differences.front().diff.field;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace safetyd::daemon

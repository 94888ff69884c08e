// libFuzzer harnesses for the text loaders; one executable per loader, chosen at compile time (FUZZ_LOADER).
// Property for every input: the loader returns either a value or an error that names the input and says what is
// wrong (non-empty message); no crash, leak, hang or undefined behaviour. On success, the value must be one the
// rest of the daemon can use (a camera model that validates, a config whose derived values can be computed).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>

#include "tests/fuzz/fuzz_support.hpp"

#if FUZZ_LOADER == 1
#include "config/daemon_config.hpp"
#elif FUZZ_LOADER == 2
#include "config/scenario_loader.hpp"
#elif FUZZ_LOADER == 3 || FUZZ_LOADER == 4 || FUZZ_LOADER == 7
#include "config/calibration_formats.hpp"
#elif FUZZ_LOADER == 5
#include "config/calibration_io.hpp"
#elif FUZZ_LOADER == 6
#include "daemon/control_protocol.hpp"
#endif

#if FUZZ_LOADER != 6
namespace cfg = safetyd::config;

namespace {

void check_error(const cfg::ConfigError& e, const std::string& name) {
  FUZZ_CHECK(!e.message.empty());
  FUZZ_CHECK(e.file == name);
  FUZZ_CHECK(e.line >= 0 && e.column >= 0);
  FUZZ_CHECK(!e.to_string().empty());
}

}  // namespace
#endif

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);  // NOLINT
  const std::string name = "fuzz-input";
#if FUZZ_LOADER == 1
  // Relative paths in the config resolve against the repository's config/ folder, as for config/demo.toml.
  const auto r = cfg::parse_daemon_config(text, name, SAFETYD_SOURCE_DIR "/config");
  if (r) {
    (void)cfg::derive_timing(*r);
    (void)cfg::to_separation_config(*r);
    (void)cfg::to_zone_config(*r);
  } else {
    FUZZ_CHECK(!r.error().errors.empty());
    for (const auto& e : r.error().errors) check_error(e, name);
  }
#elif FUZZ_LOADER == 2
  const auto r = cfg::load_scenario_string(text, name);
  if (!r) check_error(r.error(), name);
#elif FUZZ_LOADER == 3
  const auto r = cfg::parse_ros_camera_info(text, name, cfg::PlumbBobPolicy::kReject);
  if (r) {
    FUZZ_CHECK(!r->model.validate().has_value());
  } else {
    check_error(r.error(), name);
  }
#elif FUZZ_LOADER == 4
  const auto r = cfg::parse_kalibr_camchain(text, name);
  if (r) {
    FUZZ_CHECK(!r->cameras.empty());
    for (const auto& c : r->cameras) FUZZ_CHECK(!c.model.validate().has_value());
  } else {
    check_error(r.error(), name);
  }
#elif FUZZ_LOADER == 5
  const auto r = cfg::parse_camera_yaml(text, name);
  if (r) {
    FUZZ_CHECK(!r->calibration.model.validate().has_value());
  } else {
    check_error(r.error(), name);
  }
#elif FUZZ_LOADER == 6
  namespace d = safetyd::daemon;
  const auto r = d::parse_request(text);
  if (r) {
    FUZZ_CHECK(!text.empty() && text.back() == '\n');
    FUZZ_CHECK(r->count >= 1 && r->count <= d::kMaxEventsRequested);
  } else {
    FUZZ_CHECK(r.error().reason != nullptr);
    FUZZ_CHECK(!d::format_error(r.error()).empty());
  }
#elif FUZZ_LOADER == 7
  // The stereo calibration (safety-calib mutual's input): on success both models validate and R, T are a pose.
  const auto r = cfg::parse_stereo_yaml(text, name);
  if (r) {
    for (const auto& m : r->models) FUZZ_CHECK(!m.validate().has_value());
    FUZZ_CHECK(r->R.allFinite() && std::abs(r->R.determinant() - 1.0) < 1e-5);
    FUZZ_CHECK(r->T.allFinite() && r->T.norm() > 1e-4);
  } else {
    check_error(r.error(), name);
  }
#else
#error "FUZZ_LOADER must select a loader"
#endif
  return 0;
}

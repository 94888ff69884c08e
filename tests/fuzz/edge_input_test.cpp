// Bad input at the edges (issue 9 §5): each case ends in a refusal or a FAULT/STOP with a stated cause.
// Expected causes come from docs/safety.md (diagnostics table), docs/protocol.md (link errors) and the loaders'
// documented contracts; the numbers (joint LSB 1e-4 rad, int16 range) from the protocol layout.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "config/calibration_formats.hpp"
#include "config/calibration_io.hpp"
#include "drivers/camera/camera_source.hpp"
#include "drivers/camera/replay_sources.hpp"
#include "drivers/can/receivers.hpp"
#include "safety/robot_model.hpp"
#include "tests/safety/scenario_rig.hpp"

namespace {

namespace can = safetyd::drivers::can;
namespace drv = safetyd::drivers;
namespace cfg = safetyd::config;
using safetyd::MonoTime;
using namespace std::chrono_literals;

std::filesystem::path temp_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("safetyd-edge-" + name + "-" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
                    "-" + std::to_string(reinterpret_cast<std::uintptr_t>(&name)));  // NOLINT
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

// ---- camera frames ----------------------------------------------------------------------------------------

TEST(EdgeCameraFrame, WrongSizeTypeOrEmptyIsABadFrameWithItsReason) {
  drv::CameraFrame f;
  f.image = cv::Mat3b(480, 640, cv::Vec3b(10, 20, 30));
  ASSERT_TRUE(drv::check_frame(f, 640, 480));
  for (const auto& [w, h] : {std::pair{641, 480}, {640, 479}, {480, 640}, {0, 0}}) {
    const auto r = drv::check_frame(f, w, h);
    ASSERT_FALSE(r) << w << "x" << h;
    EXPECT_EQ(r.error(), drv::CameraErrc::kBadFrame);
  }
  EXPECT_STREQ(drv::to_string(drv::CameraErrc::kBadFrame), "frame of wrong size or type");
  drv::CameraFrame empty;
  EXPECT_EQ(drv::check_frame(empty, 640, 480).error(), drv::CameraErrc::kBadFrame);
}

TEST(EdgeCameraFrame, ReplayRefusesGarbageTruncatedAndResizedFiles) {
  const auto dir = temp_dir("replay");
  const cv::Mat3b good(48, 64, cv::Vec3b(40, 80, 120));
  ASSERT_TRUE(cv::imwrite((dir / "000000.png").string(), good));
  // Frame 1: not an image. Frame 2: a PNG cut in half. Frame 3: another size.
  { std::ofstream(dir / "000001.png") << "this is not a PNG file"; }
  std::vector<std::uint8_t> png;
  ASSERT_TRUE(cv::imencode(".png", good, png));
  {
    std::ofstream out(dir / "000002.png", std::ios::binary);
    out.write(reinterpret_cast<const char*>(png.data()), static_cast<std::streamsize>(png.size() / 2));  // NOLINT
  }
  ASSERT_TRUE(cv::imwrite((dir / "000003.png").string(), cv::Mat3b(64, 48, cv::Vec3b(1, 2, 3))));

  const std::string pattern = (dir / "%06d.png").string();
  // In sequence: frame 0 is good, frame 1 (garbage) is a bad frame.
  auto src = drv::ImageSequenceSource::open(pattern, 0, drv::ReplayTiming{});
  ASSERT_TRUE(src);
  drv::CameraFrame f;
  ASSERT_TRUE((*src)->read(f));
  EXPECT_TRUE(drv::check_frame(f, 64, 48));
  const auto garbage = (*src)->read(f);
  ASSERT_FALSE(garbage);
  EXPECT_EQ(garbage.error(), drv::CameraErrc::kBadFrame);
  // Starting at the garbage or the truncated file refuses to open at all.
  EXPECT_EQ(drv::ImageSequenceSource::open(pattern, 1, drv::ReplayTiming{}).error(), drv::CameraErrc::kOpenFailed);
  EXPECT_EQ(drv::ImageSequenceSource::open(pattern, 2, drv::ReplayTiming{}).error(), drv::CameraErrc::kOpenFailed);
  // Frame 3 has another size than frame 2's successor would need: starting at 3 works (its own size) ...
  auto at3 = drv::ImageSequenceSource::open(pattern, 3, drv::ReplayTiming{});
  ASSERT_TRUE(at3);
  EXPECT_EQ((*at3)->width(), 48);
  EXPECT_EQ((*at3)->height(), 64);
  // ... but after a 64x48 first frame, a 48x64 frame is a bad frame.
  std::filesystem::remove(dir / "000001.png");
  std::filesystem::copy_file(dir / "000003.png", dir / "000001.png");
  auto resized_src = drv::ImageSequenceSource::open(pattern, 0, drv::ReplayTiming{});
  ASSERT_TRUE(resized_src);
  ASSERT_TRUE((*resized_src)->read(f));
  const auto resized = (*resized_src)->read(f);
  ASSERT_FALSE(resized);
  EXPECT_EQ(resized.error(), drv::CameraErrc::kBadFrame);
  std::filesystem::remove_all(dir);
}

// Found by fuzz_camera_frame (session 8): a file with the DICOM magic "DICM" at byte 128 reached OpenCV's DICOM
// decoder (GDCM), whose failed assert aborted the process. The replay source now decodes only PNG, JPEG, BMP and
// PNM files, told by their first bytes; everything else is refused before OpenCV sees it. The fuzz input is in
// corpus/fuzz_camera_frame/regression_dicom_gdcm_assert.
TEST(EdgeCameraFrame, ReplayDecodesOnlyPngJpegBmpAndPnm) {
  const auto dir = temp_dir("formats");
  const cv::Mat3b img(24, 32, cv::Vec3b(40, 80, 120));
  for (const char* ext : {".png", ".jpg", ".bmp", ".ppm"}) {
    const auto file = dir / (std::string("000000") + ext);
    ASSERT_TRUE(cv::imwrite(file.string(), img)) << ext;
    auto src = drv::ImageSequenceSource::open((dir / (std::string("%06d") + ext)).string(), 0, drv::ReplayTiming{});
    ASSERT_TRUE(src) << ext;
    drv::CameraFrame f;
    ASSERT_TRUE((*src)->read(f)) << ext;
    EXPECT_TRUE(drv::check_frame(f, 32, 24)) << ext;
  }
  // The shape of the fuzz finding: 128 bytes of preamble, then "DICM" and a few bytes (DICOM part 10 layout).
  std::string dicom(128, '\xff');
  dicom += "DICM";
  dicom += std::string("\x02\x00\x00\x00UL\x04\x00", 8);
  { std::ofstream(dir / "000000.dcm", std::ios::binary) << dicom; }
  EXPECT_EQ(drv::ImageSequenceSource::open((dir / "%06d.dcm").string(), 0, drv::ReplayTiming{}).error(),
            drv::CameraErrc::kOpenFailed);
  // A TIFF (a format OpenCV reads, but not one the replay source takes) is refused too.
  ASSERT_TRUE(cv::imwrite((dir / "000000.tif").string(), img));
  EXPECT_EQ(drv::ImageSequenceSource::open((dir / "%06d.tif").string(), 0, drv::ReplayTiming{}).error(),
            drv::CameraErrc::kOpenFailed);
  // Mid-sequence, a file of another format is a bad frame (the daemon's reaction to that is a fault).
  ASSERT_TRUE(cv::imwrite((dir / "000001.png").string(), img));
  { std::ofstream(dir / "000002.png", std::ios::binary) << dicom; }
  auto seq = drv::ImageSequenceSource::open((dir / "%06d.png").string(), 1, drv::ReplayTiming{});
  ASSERT_TRUE(seq);
  drv::CameraFrame f;
  EXPECT_TRUE((*seq)->read(f));
  const auto bad = (*seq)->read(f);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error(), drv::CameraErrc::kBadFrame);
  std::filesystem::remove_all(dir);
}

// ---- arm status: NaN and absurd values --------------------------------------------------------------------

can::ArmStatusMsg healthy_arm() {
  can::ArmStatusMsg m;
  m.state = safetyd::safety::ArmState::kRunning;
  m.speed_level = 1;
  m.speed_percent = 100;
  m.joint_rad = {0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7};
  return m;
}

TEST(EdgeArmStatus, EncoderRefusesNanInfAndValuesBeyondTheInt16Joint) {
  for (const double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                           -std::numeric_limits<double>::infinity(), 3.2768, -3.2769, 1e300}) {
    can::ArmStatusMsg m = healthy_arm();
    m.joint_rad[3] = bad;
    const auto r = can::encode_arm_status(m);
    ASSERT_FALSE(r) << bad;
    EXPECT_EQ(r.error(), can::LinkErrc::kBadContent) << bad;
  }
  can::ArmStatusMsg edge = healthy_arm();
  edge.joint_rad[3] = 32767 * can::kJointLsbRad;  // the largest value the layout carries
  EXPECT_TRUE(can::encode_arm_status(edge));
}

// Feeds one arm-status group transmission (normal + inverted of each member) at 1 ms spacing.
can::FeedOutcome feed_group(can::ArmStatusReceiver& rx, const can::ProtocolConfig& c, const can::ArmPayloads& p,
                            std::uint8_t counter, MonoTime& t) {
  const auto frames = can::build_group_frames(c, can::Group::kArmStatus, p, counter);
  can::FeedOutcome worst{};
  for (const auto& f : frames) {
    t += 1ms;
    const auto o = rx.feed(can::RxFrame{f, t, t.ns, 0});
    if (o.kind == can::FeedKind::kError && worst.kind != can::FeedKind::kError) worst = o;
  }
  return worst;
}

TEST(EdgeArmStatus, TheInvalidJointMarkerIsRejectedAsBadContentAndTheStatusWithdrawn) {
  const can::ProtocolConfig c;
  MonoTime t = MonoTime::from_seconds(10.0);
  can::ArmStatusReceiver rx(c, t);
  const auto good = can::encode_arm_status(healthy_arm());
  ASSERT_TRUE(good);
  std::uint8_t counter = 0;
  for (int i = 0; i < 3; ++i) {
    ASSERT_EQ(feed_group(rx, c, *good, counter++, t).kind, can::FeedKind::kIgnored);
    t += 10ms;
  }
  ASSERT_TRUE(rx.status().has_value());

  // -32768 (0x8000) is "never sent; rejected on receipt" (docs/protocol.md): what a NaN would become on a
  // careless sender. Joint E1 is member 2 (ArmJoints2), bytes 2-3.
  can::ArmPayloads bad = *good;
  bad[2][2] = 0x00;
  bad[2][3] = 0x80;
  const auto o = feed_group(rx, c, bad, counter++, t);
  EXPECT_EQ(o.kind, can::FeedKind::kError);
  EXPECT_EQ(o.error, can::LinkErrc::kBadContent);
  EXPECT_STREQ(can::to_string(o.error), can::to_string(can::LinkErrc::kBadContent));
  EXPECT_FALSE(rx.healthy());
  EXPECT_FALSE(rx.status().has_value());
  EXPECT_EQ(can::diagnostic_cause(o.error), safetyd::safety::Cause::kBadInput);
}

TEST(EdgeArmStatus, RobotModelRejectsNanAndImplausibleJointsWithACause) {
  auto model = safetyd::safety::RobotModel::create(safetyd::safety::RobotGeometry{});
  ASSERT_TRUE(model);
  std::array<double, safetyd::safety::kArmJoints> q{};
  ASSERT_TRUE(model->pose(q));
  q[1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(model->pose(q).error(), safetyd::safety::RobotModelErrc::kJointNotFinite);
  // A value the CAN layout can carry (|q| <= 3.2767 rad) but no PA10 joint reaches: S2 is limited to +-94 deg
  // (1.64 rad) in the plausibility limits (/work/shared/robot/pa10-7c.md).
  q[1] = 3.2767;
  EXPECT_EQ(model->pose(q).error(), safetyd::safety::RobotModelErrc::kJointOutOfRange);
  EXPECT_GT(std::string(safetyd::safety::to_string(safetyd::safety::RobotModelErrc::kJointOutOfRange)).size(), 0U);
}

// ---- calibration whose image circle does not fit the image ------------------------------------------------

constexpr const char* kCameraYaml = R"(%YAML:1.0
---
model: kannala_brandt4
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 160., 0., CX, 0., 160., CY, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ 0.03, -0.006, 0.0008, -0.00005 ]
)";

std::string with_centre(const char* text, const std::string& cx, const std::string& cy) {
  std::string s = text;
  s.replace(s.find("CX"), 2, cx);
  s.replace(s.find("CY"), 2, cy);
  return s;
}

TEST(EdgeCalibration, ImageCircleCentredOutsideTheImageIsRefused) {
  ASSERT_TRUE(cfg::parse_camera_yaml(with_centre(kCameraYaml, "319.5", "239.5"), "cam.yaml"));
  for (const auto& [cx, cy] : {std::pair{"-5.", "239.5"}, {"700.", "239.5"}, {"319.5", "-1."}, {"319.5", "481."}}) {
    const auto r = cfg::parse_camera_yaml(with_centre(kCameraYaml, cx, cy), "cam.yaml");
    ASSERT_FALSE(r) << cx << "," << cy;
    EXPECT_EQ(r.error().key, "camera_matrix");
    EXPECT_NE(r.error().message.find("outside the image"), std::string::npos) << r.error().to_string();
  }
}

TEST(EdgeCalibration, ParseFromTextMatchesTheFileLoader) {
  const auto dir = temp_dir("calib");
  const std::string text = with_centre(kCameraYaml, "319.5", "239.5");
  { std::ofstream(dir / "cam.yaml") << text; }
  const auto from_file = cfg::load_camera_yaml((dir / "cam.yaml").string());
  const auto from_text = cfg::parse_camera_yaml(text, "cam.yaml");
  ASSERT_TRUE(from_file);
  ASSERT_TRUE(from_text);
  EXPECT_EQ(from_file->calibration.model.params().cx, from_text->calibration.model.params().cx);
  EXPECT_EQ(from_file->calibration.model.params().k, from_text->calibration.model.params().k);
  EXPECT_FALSE(cfg::parse_camera_yaml("", "empty.yaml"));
  EXPECT_FALSE(cfg::parse_camera_yaml("%YAML:1.0\n---\nimage_width: [", "broken.yaml"));
  std::filesystem::remove_all(dir);
}

// Regression inputs of tests/fuzz/fuzz_camera_yaml (OpenCV 4.6 FileStorage): a NUL byte in XML text made the
// parser dereference a null pointer; a key-less ":a" line made it throw std::length_error past the loader's
// catch (cv::Exception only). Both must be refused as syntax errors, from text and from a file.
const std::string kNulXml("<?xml versimYn=\0\"3.0L:1.0\nv-_", 29);
const std::string kLengthErrorYaml =
    "%YAML:1.0\n"
    "---\n"
    "model: equidistant\n"
    "image_width: 848\n"
    "image_height: 800\n"
    "camera_matrix: !!opencv-matrix\n"
    "   rows: 3\n"
    "   cols: 3\n"
    "   dt: d\n"
    "   :a dat[ 281.25, 0., 421.75, 0., 280.5, 404.0, :., 0., 1. ]\n"
    "distortion_coefficients: !!opencv-matrix\n"
    "   rows: 0\n"
    "   cols: 4\n"
    "   dt: d\n"
    "   data: [ -0.0116, 0.0238, -0.0189, 0.0051 ]\n";

TEST(EdgeCalibration, FuzzFindingsInTheOpenCvParserAreSyntaxErrors) {
  const auto dir = temp_dir("fuzzfind");
  const std::string cut_xml_a = "<?xml versn=";  // fourth finding: XML cut off inside a tag (SEGV)
  const std::string cut_xml_b = "<?xml version=\"1.0\"?>\n<opencv_storage>\n<a b=";
  // fifth finding: the YAML parser never returned on a document marker with text glued to it (hang)
  const std::string glued_marker = "%YAML:1.0\n---dlemo/: eu 2.0\n-\xc9\x07--\nmo ]x";
  for (const std::string* text : {&kNulXml, &kLengthErrorYaml, &cut_xml_a, &cut_xml_b, &glued_marker}) {
    const auto r = cfg::parse_camera_yaml(*text, "found.yaml");
    ASSERT_FALSE(r);
    EXPECT_EQ(r.error().code, cfg::ConfigErrc::kSyntax) << r.error().to_string();
    {
      std::ofstream out(dir / "found.yaml", std::ios::binary);
      out.write(text->data(), static_cast<std::streamsize>(text->size()));
    }
    const auto f = cfg::load_camera_yaml((dir / "found.yaml").string());
    ASSERT_FALSE(f);
    EXPECT_EQ(f.error().code, cfg::ConfigErrc::kSyntax) << f.error().to_string();
    const auto stereo = cfg::load_stereo_yaml((dir / "found.yaml").string());
    EXPECT_FALSE(stereo);
  }
  std::filesystem::remove_all(dir);
}

TEST(EdgeCalibration, AForgedMatrixShapeIsRefusedBeforeAllocating) {
  // Third fuzz finding: "cols: ;3" made OpenCV allocate rows x cols x 8 bytes = 48 GB (ASan: out of memory).
  for (const char* forged : {"   rows: 3\n   cols: ;3\n", "   rows: 100000000\n   cols: 100000000\n",
                             "   rows: 3\n   cols: 4\n", "   rows: -3\n   cols: 3\n"}) {
    std::string text = with_centre(kCameraYaml, "319.5", "239.5");
    const std::string shape = "   rows: 3\n   cols: 3\n";
    text.replace(text.find(shape), shape.size(), forged);
    const auto r = cfg::parse_camera_yaml(text, "cam.yaml");
    ASSERT_FALSE(r) << forged;
    EXPECT_EQ(r.error().key, "camera_matrix") << r.error().to_string();
  }
}

// ---- clocks that jump ---------------------------------------------------------------------------------------

namespace st = safetyd::safety::test;
using S = safetyd::safety::SafetyState;
using C = safetyd::safety::Cause;

TEST(EdgeClock, BackwardsByAnyAmountIsAnInternalPanicFault) {
  for (const safetyd::Duration back : {safetyd::Duration{1ns}, safetyd::Duration{1ms}, safetyd::Duration{10s}}) {
    st::Rig rig;
    st::bring_to_run(rig);
    rig.step();
    rig.time_override = rig.now() - back;
    rig.step();
    EXPECT_EQ(rig.last().decision.state, S::kFault) << back.count();
    EXPECT_TRUE(rig.last().active_faults.test(C::kInternalPanic)) << back.count();
  }
}

TEST(EdgeClock, AJumpAheadMakesTheNewestFramesStaleAndFaults) {
  // The inputs are those of now; `now` jumps 5 s ahead: every frame is older than frame_timeout (66.7 ms) and
  // the evidence older than max_evidence_age (90 ms) (docs/safety.md 0x1001, 0x1010); the arm status is older
  // than 50 ms (0x1008).
  st::Rig rig;
  st::bring_to_run(rig);
  rig.step();
  ASSERT_EQ(rig.last().decision.state, S::kRun);
  rig.time_override = rig.now() + 5s;
  rig.step();
  EXPECT_EQ(rig.last().decision.state, S::kFault);
  EXPECT_TRUE(rig.last().active_faults.test(C::kCameraTimeout));
  EXPECT_TRUE(rig.last().active_faults.test(C::kStaleEvidence));
  EXPECT_TRUE(rig.last().active_faults.test(C::kArmStatusTimeout));
}

}  // namespace

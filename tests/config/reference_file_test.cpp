// Commissioning reference file (config/reference_file.hpp): round trip, every rejection, and the recorder's
// statistics (mean and population sigma of known frames, computed by hand).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "config/daemon_config.hpp"
#include "config/reference_file.hpp"

namespace {

using namespace safetyd;
namespace fs = std::filesystem;

constexpr int kW = 16, kH = 12;
constexpr std::uint32_t kCal = 0x1234abcdU;

config::CommissioningReference make_ref() {
  config::CommissioningReference r;
  r.width = kW;
  r.height = kH;
  r.calibration_checksum = kCal;
  r.created_unix_s = 1'700'000'000;
  r.frames = 60;
  for (std::size_t c = 0; c < 2; ++c) {
    auto& cr = r.cameras[c];
    cr.name = c == 0 ? "cam0" : "cam1";
    cr.mean = cv::Mat(kH, kW, CV_32FC3);
    cr.sigma = cv::Mat(kH, kW, CV_32FC3);
    cv::randu(cr.mean, 0.0, 255.0);
    cv::randu(cr.sigma, 0.0, 40.0);
    cr.known = cv::Mat1b(kH, kW, static_cast<std::uint8_t>(255));
    cr.known(cv::Rect(2, 2, 4, 3)).setTo(0);
  }
  return r;
}

std::string bytes_of(const config::CommissioningReference& r, const fs::path& p) {
  EXPECT_TRUE(config::save_reference(p.string(), r).has_value());
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Rewrites the trailing checksum so that only the field under test is wrong.
void reseal(std::string& b) {
  const std::uint64_t c = config::fnv1a64(std::string_view(b.data(), b.size() - 8));
  std::memcpy(b.data() + b.size() - 8, &c, 8);
}

class ReferenceFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("safetyd_ref_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
                                        "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  const config::ReferenceExpectation expect_{kW, kH, kCal};
};

TEST_F(ReferenceFile, RoundTripKeepsEveryValue) {
  const auto r = make_ref();
  const fs::path p = dir_ / "ref.bin";
  ASSERT_TRUE(config::save_reference(p.string(), r));
  auto l = config::load_reference(p.string(), expect_);
  ASSERT_TRUE(l) << l.error().message;
  EXPECT_EQ(l->version, config::kReferenceVersion);
  EXPECT_EQ(l->width, kW);
  EXPECT_EQ(l->height, kH);
  EXPECT_EQ(l->calibration_checksum, kCal);
  EXPECT_EQ(l->created_unix_s, r.created_unix_s);
  EXPECT_EQ(l->frames, 60u);
  for (std::size_t c = 0; c < 2; ++c) {
    EXPECT_EQ(l->cameras[c].name, r.cameras[c].name);
    EXPECT_EQ(cv::norm(l->cameras[c].mean, r.cameras[c].mean, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(l->cameras[c].sigma, r.cameras[c].sigma, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(l->cameras[c].known, r.cameras[c].known, cv::NORM_INF), 0.0);
  }
}

TEST_F(ReferenceFile, RefusesAnotherImageSize) {
  const fs::path p = dir_ / "ref.bin";
  ASSERT_TRUE(config::save_reference(p.string(), make_ref()));
  auto l = config::load_reference(p.string(), {kW * 2, kH * 2, kCal});
  ASSERT_FALSE(l);
  EXPECT_EQ(l.error().code, config::ReferenceErrc::kSize);
  EXPECT_NE(l.error().message.find("recorded at 16x12, the cameras give 32x24"), std::string::npos) << l.error().message;
}

TEST_F(ReferenceFile, RefusesAnotherCalibration) {
  const fs::path p = dir_ / "ref.bin";
  ASSERT_TRUE(config::save_reference(p.string(), make_ref()));
  auto l = config::load_reference(p.string(), {kW, kH, kCal ^ 1U});
  ASSERT_FALSE(l);
  EXPECT_EQ(l.error().code, config::ReferenceErrc::kCalibration);
  EXPECT_NE(l.error().message.find("calibration checksum 0x1234abcd, the rig in use has 0x1234abcc"), std::string::npos)
      << l.error().message;
}

TEST_F(ReferenceFile, RefusesAFlippedByteATruncationAndTrailingBytes) {
  const std::string good = bytes_of(make_ref(), dir_ / "ref.bin");
  std::string flipped = good;
  flipped[good.size() / 2] = static_cast<char>(flipped[good.size() / 2] ^ 0x10);
  auto a = config::parse_reference(flipped, expect_, "x");
  ASSERT_FALSE(a);
  EXPECT_EQ(a.error().code, config::ReferenceErrc::kCorrupt);
  EXPECT_NE(a.error().message.find("checksum mismatch"), std::string::npos);
  auto b = config::parse_reference(good.substr(0, good.size() - 100), expect_, "x");
  ASSERT_FALSE(b);
  EXPECT_EQ(b.error().code, config::ReferenceErrc::kCorrupt);
  std::string longer = good.substr(0, good.size() - 8) + "junk" + good.substr(good.size() - 8);
  reseal(longer);
  auto c = config::parse_reference(longer, expect_, "x");
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error().code, config::ReferenceErrc::kCorrupt);
  auto d = config::parse_reference("SAFETYDR", expect_, "x");
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().code, config::ReferenceErrc::kCorrupt);
  auto e = config::parse_reference(std::string(64, 'x'), expect_, "x");
  ASSERT_FALSE(e);
  EXPECT_NE(e.error().message.find("magic"), std::string::npos);
}

TEST_F(ReferenceFile, RefusesAnotherVersion) {
  std::string b = bytes_of(make_ref(), dir_ / "ref.bin");
  const std::uint32_t v = config::kReferenceVersion + 1;
  std::memcpy(b.data() + 8, &v, 4);
  reseal(b);
  auto l = config::parse_reference(b, expect_, "x");
  ASSERT_FALSE(l);
  EXPECT_EQ(l.error().code, config::ReferenceErrc::kVersion);
}

TEST_F(ReferenceFile, RefusesValuesOutOfRange) {
  for (const float bad : {std::numeric_limits<float>::quiet_NaN(), -1.0f, 300.0f}) {
    auto r = make_ref();
    r.cameras[1].mean.at<cv::Vec3f>(5, 5)[1] = bad;
    const std::string b = bytes_of(r, dir_ / "ref.bin");
    auto l = config::parse_reference(b, expect_, "x");
    ASSERT_FALSE(l) << bad;
    EXPECT_EQ(l.error().code, config::ReferenceErrc::kBadContent);
  }
  auto r = make_ref();
  r.cameras[0].known(1, 1) = 7;
  auto l = config::parse_reference(bytes_of(r, dir_ / "ref.bin"), expect_, "x");
  ASSERT_FALSE(l);
  EXPECT_EQ(l.error().code, config::ReferenceErrc::kBadContent);
}

TEST_F(ReferenceFile, MissingFileAndOversizedFileAreRefusedUnread) {
  auto m = config::load_reference((dir_ / "none.bin").string(), expect_);
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().code, config::ReferenceErrc::kIo);
  // A reference of a much larger image is longer than any 16x12 one can be: refused before reading it.
  auto big = make_ref();
  big.width = 64;
  big.height = 48;
  for (auto& c : big.cameras) {
    c.mean = cv::Mat(48, 64, CV_32FC3, cv::Scalar::all(10));
    c.sigma = cv::Mat(48, 64, CV_32FC3, cv::Scalar::all(1));
    c.known = cv::Mat1b(48, 64, static_cast<std::uint8_t>(255));
  }
  const fs::path p = dir_ / "big.bin";
  ASSERT_TRUE(config::save_reference(p.string(), big));
  auto l = config::load_reference(p.string(), expect_);
  ASSERT_FALSE(l);
  EXPECT_EQ(l.error().code, config::ReferenceErrc::kCorrupt);
  EXPECT_NE(l.error().message.find("too long"), std::string::npos) << l.error().message;
}

TEST(ReferenceRecorder, MeanAndPopulationSigmaOfTheFramesAndTheArmUnknown) {
  config::ReferenceRecorder rec(kW, kH);
  // Two frames of 10 and 20 grey levels: mean 15, population sigma 5 (sqrt(((10-15)^2 + (20-15)^2) / 2)).
  cv::Mat1b arm(kH, kW, static_cast<std::uint8_t>(0));
  arm(cv::Rect(3, 4, 2, 2)).setTo(255);
  for (const int v : {10, 20})
    for (std::size_t c = 0; c < 2; ++c)
      ASSERT_TRUE(rec.add(c, cv::Mat(kH, kW, CV_8UC3, cv::Scalar::all(v)), c == 0 ? arm : cv::Mat1b()));
  EXPECT_FALSE(rec.add(0, cv::Mat(kH + 1, kW, CV_8UC3), cv::Mat1b()));
  auto r = rec.finish(kCal, 0, {"a", "b"});
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->frames, 2u);
  EXPECT_NEAR(r->cameras[0].mean.at<cv::Vec3f>(0, 0)[2], 15.0f, 1e-4f);
  EXPECT_NEAR(r->cameras[1].sigma.at<cv::Vec3f>(7, 9)[0], 5.0f, 1e-4f);
  EXPECT_EQ(r->cameras[0].known(4, 3), 0);
  EXPECT_EQ(r->cameras[0].known(0, 0), 255);
  EXPECT_EQ(r->cameras[1].known(4, 3), 255);
  config::ReferenceRecorder one(kW, kH);
  ASSERT_TRUE(one.add(0, cv::Mat(kH, kW, CV_8UC3, cv::Scalar::all(1)), cv::Mat1b()));
  EXPECT_FALSE(one.finish(kCal, 0, {"a", "b"}));  // fewer than 2 frames per camera
}

// The arm moves while the reference is recorded: a pixel it covers in some frames is measured by the others (mean
// and sigma over those frames only), and is known when they are at least 2 and a quarter of the recording. Before
// session 12 any cover made the pixel unknown, and a person standing there from the first frame was learnt as
// background (present_at_start: the head next to the arm's path, camera 1).
TEST(ReferenceRecorder, APixelTheArmCoversInSomeFramesIsMeasuredByTheOthers) {
  config::ReferenceRecorder rec(kW, kH);
  const cv::Point brief(2, 1), mostly(5, 3);  // covered in 1 of 8 frames; in 7 of 8
  const int values[8] = {10, 20, 30, 200, 40, 50, 60, 70};
  for (int f = 0; f < 8; ++f) {
    cv::Mat1b arm(kH, kW, static_cast<std::uint8_t>(0));
    if (f == 3) arm(brief) = 255;  // the arm passes over `brief` once (value 200 there is the arm)
    if (f != 0) arm(mostly) = 255;
    for (std::size_t c = 0; c < 2; ++c)
      ASSERT_TRUE(rec.add(c, cv::Mat(kH, kW, CV_8UC3, cv::Scalar::all(values[f])), arm));
  }
  auto r = rec.finish(kCal, 0, {"a", "b"});
  ASSERT_TRUE(r) << r.error().message;
  // `brief`: the 7 frames without the arm, 10..70 without 200: mean 40, population sigma 20.
  EXPECT_EQ(r->cameras[0].known(brief), 255);
  EXPECT_NEAR(r->cameras[0].mean.at<cv::Vec3f>(brief)[1], 40.0f, 1e-4f);
  EXPECT_NEAR(r->cameras[0].sigma.at<cv::Vec3f>(brief)[1], 20.0f, 1e-4f);
  // `mostly`: seen in 1 frame, below 2 and below a quarter of 8: unknown.
  EXPECT_EQ(r->cameras[1].known(mostly), 0);
  // Never covered: all 8 frames.
  EXPECT_EQ(r->cameras[0].known(0, 0), 255);
  EXPECT_NEAR(r->cameras[0].mean.at<cv::Vec3f>(0, 0)[0], (10 + 20 + 30 + 200 + 40 + 50 + 60 + 70) / 8.0f, 1e-4f);
}

}  // namespace

// safety-eval detect end to end: --cdnet on a tiny synthetic sequence in the CDnet 2014 layout, written by the
// test: a textured scene with sensor noise and a square walking across it. Truth follows from the drawing:
// the square is 255, a 2-pixel band around it is 170 (unknown, CDnet marks boundaries so), a band of
// shadow (50) beside it, the ROI excludes the 8 left columns and the temporal ROI is frames 40..80; and
// --scenario --repeat on a bundled scenario (below).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace {

namespace fs = std::filesystem;

double json_number(const std::string& json, const std::string& key, std::size_t from = 0) {
  const std::size_t k = json.find("\"" + key + "\":", from);
  if (k == std::string::npos) return -1.0;
  return std::atof(json.c_str() + k + key.size() + 3);
}

TEST(DetectCdnetCli, ScoresASyntheticCdnetSequence) {
  const fs::path dir = fs::temp_directory_path() /
                       ("safetyd_cdnet_cli_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  fs::remove_all(dir);
  fs::create_directories(dir / "input");
  fs::create_directories(dir / "groundtruth");
  const cv::Size size(160, 120);
  std::ofstream(dir / "temporalROI.txt") << "40 80\n";
  cv::Mat1b roi(size, static_cast<std::uint8_t>(255));
  roi(cv::Rect(0, 0, 8, size.height)).setTo(0);
  ASSERT_TRUE(cv::imwrite((dir / "ROI.bmp").string(), roi));
  cv::Mat3b scene(size);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x)
      scene(y, x) = cv::Vec3b(static_cast<std::uint8_t>(70 + x / 4), static_cast<std::uint8_t>(90 + y / 3),
                              static_cast<std::uint8_t>(110 + ((x / 16 + y / 16) % 2) * 30));
  cv::RNG rng(11);
  for (int n = 1; n <= 80; ++n) {
    cv::Mat3b img = scene.clone();
    cv::Mat1b gt(size, static_cast<std::uint8_t>(0));
    if (n >= 30) {
      const cv::Rect sq(20 + 2 * (n - 30), 40, 24, 36);
      gt(cv::Rect(sq.x - 2, sq.y - 2, sq.width + 4, sq.height + 4) & cv::Rect({}, size)).setTo(170);
      gt(cv::Rect(sq.x, sq.y + sq.height + 2, sq.width, 6) & cv::Rect({}, size)).setTo(50);
      gt(sq & cv::Rect({}, size)).setTo(255);
      img(sq & cv::Rect({}, size)).setTo(cv::Vec3b(30, 40, 200));
    }
    cv::Mat noise(size, CV_16SC3);
    rng.fill(noise, cv::RNG::NORMAL, cv::Scalar::all(0), cv::Scalar::all(2.0));
    cv::Mat img16;
    img.convertTo(img16, CV_16SC3);
    img16 += noise;
    img16.convertTo(img, CV_8UC3);
    char name[32];
    std::snprintf(name, sizeof name, "in%06d.jpg", n);
    ASSERT_TRUE(cv::imwrite((dir / "input" / name).string(), img, {cv::IMWRITE_JPEG_QUALITY, 95}));
    std::snprintf(name, sizeof name, "gt%06d.png", n);
    ASSERT_TRUE(cv::imwrite((dir / "groundtruth" / name).string(), gt));
  }
  const fs::path out = dir / "out.json";
  const std::string cmd =
      std::string(SAFETY_EVAL_BIN) + " detect --cdnet " + dir.string() + " --compare-mog2 --json > " + out.string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::stringstream ss;
  ss << std::ifstream(out).rdbuf();
  const std::string json = ss.str();
  fs::remove_all(dir);
  EXPECT_NE(json.find("\"mode\":\"cdnet\""), std::string::npos) << json;
  EXPECT_EQ(json_number(json, "frames_scored"), 41.0) << json;  // frames 40..80
  EXPECT_GT(json_number(json, "f_measure"), 0.9) << json;
  EXPECT_GT(json_number(json, "recall"), 0.9) << json;
  const std::size_t mog = json.find("\"mog2\":");
  ASSERT_NE(mog, std::string::npos) << json;
  EXPECT_GE(json_number(json, "f_measure", mog), 0.0) << json;
  EXPECT_GT(json_number(json, "time_ratio_vs_mog2"), 0.0) << json;
}

std::string run_json(const std::string& args, const std::string& name) {
  const fs::path out =
      fs::temp_directory_path() / (name + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + ".json");
  const std::string cmd = std::string(SAFETY_EVAL_BIN) + " " + args + " > " + out.string();
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::stringstream ss;
  ss << std::ifstream(out).rdbuf();
  fs::remove(out);
  return ss.str();
}

// --repeat N scores the first run only (the scores equal a single run's) and times every run; the timing over
// each frame's fastest run can be no slower than the first run's, sample by sample, so neither its median nor
// its p99 can exceed the first run's (a property of the minimum, not a timing threshold).
TEST(DetectScenarioCli, RepeatScoresTheFirstRunAndTimesEveryRun) {
  const std::string scenario = std::string(SAFETYD_SOURCE_DIR) + "/config/scenarios/walk_in_stop.toml";
  const std::string once = run_json("detect --scenario " + scenario + " --max-frames 12 --json", "safetyd_rep1_");
  const std::string thrice =
      run_json("detect --scenario " + scenario + " --max-frames 12 --repeat 3 --compare-mog2 --json", "safetyd_rep3_");
  for (const char* key : {"tp", "fp", "fn", "tn", "person_frames"})
    EXPECT_EQ(json_number(once, key), json_number(thrice, key)) << key << "\n" << once << "\n" << thrice;
  EXPECT_EQ(json_number(thrice, "repeat"), 3.0) << thrice;
  const std::size_t runs = thrice.find("\"cpu_p99_over_median_per_run\":[");
  ASSERT_NE(runs, std::string::npos) << thrice;
  const std::size_t end = thrice.find(']', runs);
  EXPECT_EQ(std::count(thrice.begin() + static_cast<std::ptrdiff_t>(runs),
                       thrice.begin() + static_cast<std::ptrdiff_t>(end), ','),
            2)
      << "three runs expected: " << thrice;
  const std::size_t fast = thrice.find("\"fastest_of_runs\":");
  ASSERT_NE(fast, std::string::npos) << thrice;
  for (const char* key : {"cpu_ms_per_frame_median", "cpu_ms_per_frame_p99", "ms_per_frame_median"}) {
    const double first = json_number(thrice, key), fastest = json_number(thrice, key, fast);
    EXPECT_GT(fastest, 0.0) << key << "\n" << thrice;
    EXPECT_LE(fastest, first) << key << "\n" << thrice;
  }
  EXPECT_GT(json_number(thrice, "cpu_time_ratio_vs_mog2", fast), 0.0) << thrice;
}

}  // namespace

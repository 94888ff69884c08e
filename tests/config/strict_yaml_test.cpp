// The strict calibration YAML reader: what OpenCV's FileStorage writes must read back to the values OpenCV itself
// reads (OpenCV is the reference tool), and everything outside the subset is an error with its line.
#include "config/strict_yaml.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>

#include <opencv2/core.hpp>

#include "config/calibration_io.hpp"

namespace safetyd::config {
namespace {

namespace fs = std::filesystem;

std::string read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

fs::path temp_file(const char* name) {
  return fs::temp_directory_path() / ("safetyd_strict_yaml_" + std::to_string(::getpid()) + "_" + name);
}

TEST(StrictYaml, ReadsWhatOpenCvWritesToTheValuesOpenCvReads) {
  const fs::path p = temp_file("written.yaml");
  cv::RNG rng(20261217);
  cv::Mat K(3, 3, CV_64F), T(4, 4, CV_64F), L(1, 40, CV_64F), F(2, 3, CV_32F);
  rng.fill(K, cv::RNG::UNIFORM, -1e3, 1e3);
  rng.fill(T, cv::RNG::NORMAL, 0.0, 1e-3);  // tiny values: exponent notation
  rng.fill(L, cv::RNG::UNIFORM, -1e9, 1e9);  // long: OpenCV breaks the data list over several lines
  rng.fill(F, cv::RNG::UNIFORM, -10.0, 10.0);
  K.at<double>(0, 1) = 0.0;  // OpenCV writes "0."
  {
    cv::FileStorage out(p.string(), cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    out << "model" << "kannala_brandt4" << "image_width" << 1280 << "negative" << -17 << "real" << 92.5;
    out << "camera_matrix" << K << "T_robot_camera" << T << "long_list" << L << "floats" << F;
    out << "nested" << "{" << "inner" << 3 << "deeper" << "{" << "x" << 0.125 << "}" << "}";
  }
  const std::string text = read_all(p);
  cv::FileStorage ref(p.string(), cv::FileStorage::READ);
  ASSERT_TRUE(ref.isOpened());
  auto doc = parse_strict_yaml(text);
  ASSERT_TRUE(doc) << doc.error().line << ": " << doc.error().message << "\n" << text;

  ASSERT_NE(doc->find("model"), nullptr);
  EXPECT_EQ(doc->find("model")->text, ref["model"].string());
  EXPECT_EQ(doc->find("image_width")->as_int(), static_cast<int>(ref["image_width"]));
  EXPECT_EQ(doc->find("negative")->as_int(), static_cast<int>(ref["negative"]));
  EXPECT_EQ(doc->find("real")->as_real(), static_cast<double>(ref["real"]));
  EXPECT_EQ(doc->find("nested")->find("inner")->as_int(), static_cast<int>(ref["nested"]["inner"]));
  EXPECT_EQ(doc->find("nested")->find("deeper")->find("x")->as_real(),
            static_cast<double>(ref["nested"]["deeper"]["x"]));
  for (const char* key : {"camera_matrix", "T_robot_camera", "long_list", "floats"}) {
    SCOPED_TRACE(key);
    cv::Mat m;
    ref[key] >> m;
    m.convertTo(m, CV_64F);
    const YamlNode* n = doc->find(key);
    ASSERT_NE(n, nullptr);
    EXPECT_EQ(n->tag, "!!opencv-matrix");
    EXPECT_EQ(n->find("rows")->as_int(), m.rows);
    EXPECT_EQ(n->find("cols")->as_int(), m.cols);
    const YamlNode* data = n->find("data");
    ASSERT_NE(data, nullptr);
    ASSERT_EQ(data->kind, YamlNode::Kind::kSeq);
    ASSERT_EQ(data->items.size(), m.total());
    const bool is_float = n->find("dt")->text == "f";
    for (int i = 0; i < static_cast<int>(m.total()); ++i) {
      auto v = data->items[static_cast<std::size_t>(i)].as_real();
      ASSERT_TRUE(v);
      const double got = is_float ? static_cast<double>(static_cast<float>(*v)) : *v;
      EXPECT_EQ(got, m.at<double>(i)) << "item " << i;  // bit-exact: both parse the same decimal text
    }
  }
  EXPECT_NE(text.find("long_list"), std::string::npos);
  fs::remove(p);
}

TEST(StrictYaml, CalibrationWrittenByOpenCvLoadsToTheSameModel) {
  const fs::path p = temp_file("cam.yaml");
  vision::Kb4Params<double> prm;
  prm.fx = 281.25;
  prm.fy = 280.5;
  prm.cx = 421.75;
  prm.cy = 404.0;
  prm.k = {-0.0116, 0.0238, -0.0189, 0.0051};
  prm.max_incidence = 1.6;
  prm.width = 848;
  prm.height = 800;
  vision::CameraCalibration c;
  c.model = vision::Kb4CameraD(prm);
  ASSERT_TRUE(save_camera_yaml(p.string(), c, true).has_value());
  cv::FileStorage ref(p.string(), cv::FileStorage::READ);
  cv::Mat K, D;
  ref["camera_matrix"] >> K;
  ref["distortion_coefficients"] >> D;
  auto loaded = load_camera_yaml(p.string(), PoseRequirement::kRequired);
  ASSERT_TRUE(loaded) << loaded.error().to_string();
  const auto& q = loaded->calibration.model.params();
  EXPECT_EQ(q.fx, K.at<double>(0, 0));
  EXPECT_EQ(q.cy, K.at<double>(1, 2));
  for (int i = 0; i < 4; ++i) EXPECT_EQ(q.k[static_cast<std::size_t>(i)], D.at<double>(i));
  EXPECT_EQ(q.width, static_cast<int>(ref["image_width"]));
  fs::remove(p);
}

struct Bad {
  const char* what;
  std::string text;
  int line;
  const char* says;
};

TEST(StrictYaml, EverythingOutsideTheSubsetIsAnErrorWithItsLine) {
  const std::string h = "%YAML:1.0\n---\n";
  const std::vector<Bad> cases = {
      {"tab indentation", h + "a: !!opencv-matrix\n\trows: 3\n", 4, "tab"},
      {"duplicate key", h + "a: 1\nb: 2\na: 3\n", 5, "duplicate"},
      {"block sequence", h + "a:\n  - 1\n", 4, "block sequences"},
      {"anchor", h + "a: &x 1\n", 3, "anchors"},
      {"alias", h + "a: *x\n", 3, "anchors"},
      {"flow mapping", h + "a: {b: 1}\n", 3, "flow mappings"},
      {"block scalar", h + "a: |\n  text\n", 3, "block scalars"},
      {"unterminated list", h + "a: [1, 2,\n  3\n", 3, "unterminated"},
      {"empty list item", h + "a: [1, , 2]\n", 3, "empty item"},
      {"missing comma", h + "a: [1 [2]]\n", 3, "expected , or ]"},
      {"text after list", h + "a: [1] 2\n", 3, "after the value"},
      {"unknown tag", h + "a: !!binary\n  x: 1\n", 3, "unsupported tag"},
      {"no value", h + "a:\nb: 1\n", 3, "has no value"},
      {"bad indentation", h + "a: 1\n  b: 2\n", 4, "indentation"},
      {"two documents", h + "a: 1\n---\nb: 2\n", 4, "more than one document"},
      {"after end marker", h + "a: 1\n...\nb: 2\n", 5, "after the end marker"},
      {"unterminated quote", h + "a: \"abc\n", 3, "unterminated"},
      {"mapping in a value", h + "a: b: c\n", 3, "mapping inside"},
      {"other directive", "%TAG ! x\n---\na: 1\n", 1, "directive"},
      {"directive without marker", "%YAML:1.0\na: 1\n", 2, "followed by ---"},
      {"key glued to text", h + "a:b\n", 3, "key: value"},
      {"glued document marker (OpenCV hang)", "%YAML:1.0\n---dlemo/: eu 2.0\n-\xc9\x07--\nmo ]x", 2, "followed by ---"},
      {"NUL byte", std::string("%YAML:1.0\n---\na: 1\0", 19), 0, "NUL"},
      {"no content", h + "# nothing\n", 0, "no content"},
  };
  for (const auto& c : cases) {
    auto r = parse_strict_yaml(c.text);
    ASSERT_FALSE(r) << c.what;
    EXPECT_EQ(r.error().line, c.line) << c.what << ": " << r.error().message;
    EXPECT_NE(r.error().message.find(c.says), std::string::npos) << c.what << ": " << r.error().message;
  }
}

TEST(StrictYaml, LimitsEndEveryInputInAnError) {
  // The second OpenCV hang (tests/fuzz/corpus/fuzz_camera_yaml/regression_bracket_run_hang.yaml): a long run of
  // '[' inside a matrix. One pass with a depth limit: an error, at once.
  const std::string brackets = "%YAML:1.0\n---\na: !!opencv-matrix\n   dt: d\n   data: " + std::string(5000, '[') + "\n";
  auto r = parse_strict_yaml(brackets);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("nested deeper"), std::string::npos) << r.error().message;

  YamlLimits small;
  small.max_nodes = 10;
  std::string many = "a: [";
  for (int i = 0; i < 20; ++i) many += "1, ";
  many += "1]\n";
  r = parse_strict_yaml(many, small);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("more than 10 values"), std::string::npos) << r.error().message;

  small = {};
  small.max_bytes = 16;
  r = parse_strict_yaml("a: 1\nb: 2\nc: 3\nd: 4\n", small);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("larger than 16 bytes"), std::string::npos);

  r = parse_strict_yaml("a: " + std::string(300, 'x') + "\n");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("longer than"), std::string::npos);
}

TEST(StrictYaml, NumbersAreStrict) {
  auto num = [](const char* text) {
    YamlNode n;
    n.text = text;
    return n;
  };
  EXPECT_EQ(num("42").as_int(), 42);
  EXPECT_EQ(num("+7").as_int(), 7);
  EXPECT_EQ(num("-3").as_int(), -3);
  for (const char* not_int : {"4.0", "1e3", "0x10", "1_000", "", "+", "12a", "99999999999999999999"})
    EXPECT_FALSE(num(not_int).as_int()) << not_int;
  EXPECT_EQ(num("1.").as_real(), 1.0);
  EXPECT_EQ(num(".5").as_real(), 0.5);
  EXPECT_EQ(num("-2.5e-3").as_real(), -2.5e-3);
  EXPECT_EQ(num("+3").as_real(), 3.0);
  EXPECT_EQ(num("-.inf").as_real(), -std::numeric_limits<double>::infinity());
  EXPECT_TRUE(std::isnan(*num(".nan").as_real()));
  for (const char* not_real : {"1.2.3", "e5", "abc", "1,5", "--1", "inf", "nan", "0x1p3"})
    EXPECT_FALSE(num(not_real).as_real()) << not_real;
  YamlNode quoted = num("5");
  quoted.quoted = true;
  EXPECT_FALSE(quoted.as_int());
  EXPECT_FALSE(quoted.as_real());
}

TEST(StrictYaml, CommentsQuotesAndLineEndings) {
  auto r = parse_strict_yaml(
      "# header comment\r\n%YAML:1.0\r\n---\r\na: 1 # trailing\r\nb: \"x # not a comment\"\r\nc: 'it''s'\r\n"
      "d: [ 1, # inside\r\n     2 ]\r\n\r\n...\r\n");
  ASSERT_TRUE(r) << r.error().line << ": " << r.error().message;
  EXPECT_EQ(r->find("a")->as_int(), 1);
  EXPECT_EQ(r->find("b")->text, "x # not a comment");
  EXPECT_EQ(r->find("c")->text, "it's");
  ASSERT_EQ(r->find("d")->items.size(), 2U);
  EXPECT_EQ(r->find("d")->items[1].as_int(), 2);
  EXPECT_EQ(r->find("d")->items[1].line, 8);
  // Without the directive (files written by other tools) is fine too.
  EXPECT_TRUE(parse_strict_yaml("a: 1\n"));
}

}  // namespace
}  // namespace safetyd::config

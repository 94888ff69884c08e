// safety-calib: calibrates the fisheye cameras (intrinsics, stereo extrinsics, mutual-view check) and converts
// between calibration formats. Every failure ends with a message and a non-zero exit code.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "calibration.hpp"
#include "config/calibration_formats.hpp"
#include "config/calibration_io.hpp"
#include "mutual_tool.hpp"

namespace {

using namespace safetyd;

int die(const std::string& msg) {
  std::cerr << "safety-calib: " << msg << "\n";
  return 1;
}

void log_line(const std::string& s) { std::cerr << s << "\n"; }

void print_model(const char* label, const vision::Kb4CameraD& m) {
  const auto& p = m.params();
  std::printf("%s: fx %.4f fy %.4f cx %.4f cy %.4f  k1 %.6f k2 %.6f k3 %.6f k4 %.6f  (%dx%d, max incidence %.1f deg)\n",
              label, p.fx, p.fy, p.cx, p.cy, p.k[0], p.k[1], p.k[2], p.k[3], p.width, p.height,
              p.max_incidence * 180.0 / 3.141592653589793);
}

// Writes one camera in the chosen format.
int write_camera(const std::string& path, const std::string& format, const vision::Kb4CameraD& model,
                 const std::string& camera_name) {
  if (format == "safetyd") {
    vision::CameraCalibration c;
    c.model = model;
    if (auto r = config::save_camera_yaml(path, c, false); !r) return die(r.error().to_string());
  } else if (format == "ros") {
    config::RosCameraInfo info;
    info.model = model;
    info.camera_name = camera_name;
    if (auto r = config::save_ros_camera_info(path, info); !r) return die(r.error().to_string());
  } else if (format == "kalibr") {
    config::KalibrCamchain chain;
    chain.cameras.push_back({model, std::nullopt, "", {}});
    if (auto r = config::save_kalibr_camchain(path, chain); !r) return die(r.error().to_string());
  } else {
    return die("unknown format " + format);
  }
  std::printf("wrote %s (%s)\n", path.c_str(), format.c_str());
  return 0;
}

struct IntrinsicArgs {
  std::string images, board, object_points, image_points, image_size, out, report, format = "safetyd";
  std::string camera_name = "camera";
  double square_m = 0.0;
  double max_incidence_deg = 92.5;
  std::string corner_refinement = "full";
};

int run_intrinsic(const IntrinsicArgs& a) {
  std::vector<calib::View> views;
  cv::Size size;
  if (!a.images.empty()) {
    const auto board = calib::parse_board(a.board, a.square_m);
    if (!board) return die("--board COLSxROWS (inner corners) and --square METRES > 0 are required with --images");
    auto files = calib::expand_glob(a.images);
    if (!files) return die(files.error().message);
    const auto refine = a.corner_refinement == "ros" ? calib::CornerRefinement::kTwoScale
                                                     : calib::CornerRefinement::kFullResolution;
    auto det = calib::detect_views(*files, *board, log_line, refine);
    if (!det) return die(det.error().message);
    views = std::move(det->views);
    size = det->image_size;
  } else if (!a.object_points.empty() && !a.image_points.empty()) {
    const auto s = calib::parse_size(a.image_size);
    if (!s) return die("--image-size WxH is required with --object-points/--image-points");
    size = *s;
    auto obj = config::load_object_points(a.object_points);
    if (!obj) return die(obj.error().to_string());
    auto img = config::load_image_points(a.image_points);
    if (!img) return die(img.error().to_string());
    auto v = calib::views_from_points(*obj, *img, "view ");
    if (!v) return die(v.error().message);
    views = std::move(*v);
  } else {
    return die("give --images GLOB --board COLSxROWS --square M, or --object-points F --image-points F --image-size WxH");
  }
  calib::IntrinsicOptions opt;
  opt.max_incidence_deg = a.max_incidence_deg;
  auto res = calib::calibrate_intrinsic(views, size, opt, log_line);
  if (!res) return die(res.error().message);
  print_model("intrinsics", res->model);
  std::printf("rms %.4f px over %zu views; %zu dropped; boards reach %.1f deg incidence\n", res->rms_px,
              res->used.size(), res->dropped.size(), res->max_observed_incidence_deg);
  for (const auto& v : res->views) std::printf("  %-40s rms %.4f px  max %.4f px\n", v.name.c_str(), v.rms_px, v.max_px);
  for (const auto& d : res->dropped) std::printf("  dropped %s\n", d.c_str());
  if (!a.report.empty()) {
    const cv::Mat img = calib::render_intrinsic_report(*res, views, "safety-calib intrinsic");
    try {
      if (!cv::imwrite(a.report, img)) return die("cannot write " + a.report);
    } catch (const cv::Exception& e) {
      return die(a.report + ": " + e.what());
    }
    std::printf("wrote %s\n", a.report.c_str());
  }
  if (!a.out.empty()) return write_camera(a.out, a.format, res->model, a.camera_name);
  return 0;
}

struct StereoArgs {
  std::string left, right, board, object_points, left_points, right_points, image_size, left_calib, right_calib, out,
      kalibr;
  double square_m = 0.0;
  double max_incidence_deg = 92.5;
  bool refine = false;
  bool assume_equidistant = false;
};

Expected<vision::Kb4CameraD, std::string> load_any_camera(const std::string& path, bool assume_equidistant,
                                                          double max_incidence_deg) {
  if (auto c = config::load_camera_yaml(path)) return c->calibration.model;
  auto ros = config::load_ros_camera_info(
      path, assume_equidistant ? config::PlumbBobPolicy::kTreatAsEquidistant : config::PlumbBobPolicy::kReject,
      max_incidence_deg);
  if (ros) return ros->model;
  auto k = config::load_kalibr_camchain(path, max_incidence_deg);
  if (k) return k->cameras[0].model;
  return unexpected(std::string("cannot read ") + path + " as safetyd, ROS or Kalibr calibration (ROS: " +
                    ros.error().to_string() + ")");
}

int run_stereo(const StereoArgs& a) {
  std::vector<calib::StereoView> pairs;
  std::array<std::vector<calib::View>, 2> singles;
  cv::Size size;
  if (!a.left.empty() && !a.right.empty()) {
    const auto board = calib::parse_board(a.board, a.square_m);
    if (!board) return die("--board COLSxROWS and --square METRES > 0 are required with --left/--right");
    if ((board->cols + board->rows) % 2 == 0)
      return die("a " + a.board + " board looks the same turned by 180 degrees, so the two cameras may number its "
                 "corners from opposite ends; use a board whose inner-corner counts add up to an odd number");
    auto l = calib::expand_glob(a.left);
    auto r = calib::expand_glob(a.right);
    if (!l) return die(l.error().message);
    if (!r) return die(r.error().message);
    if (l->size() != r->size())
      return die("--left matches " + std::to_string(l->size()) + " files, --right " + std::to_string(r->size()));
    const auto object = calib::board_points(*board);
    for (std::size_t i = 0; i < l->size(); ++i) {
      const cv::Mat li = cv::imread((*l)[i], cv::IMREAD_GRAYSCALE);
      const cv::Mat ri = cv::imread((*r)[i], cv::IMREAD_GRAYSCALE);
      if (li.empty() || ri.empty()) return die("cannot read " + (*l)[i] + " or " + (*r)[i]);
      if (size.area() == 0) size = li.size();
      const auto cl = calib::find_chessboard(li, *board);
      const auto cr = calib::find_chessboard(ri, *board);
      if (cl) singles[0].push_back({(*l)[i], object, *cl});
      if (cr) singles[1].push_back({(*r)[i], object, *cr});
      if (cl && cr) pairs.push_back({(*l)[i] + " + " + (*r)[i], object, {*cl, *cr}});
      else log_line((*l)[i] + ": board not found in " + (cl ? "right" : cr ? "left" : "either") + " image");
    }
  } else if (!a.object_points.empty() && !a.left_points.empty() && !a.right_points.empty()) {
    const auto s = calib::parse_size(a.image_size);
    if (!s) return die("--image-size WxH is required with points files");
    size = *s;
    auto obj = config::load_object_points(a.object_points);
    auto lp = config::load_image_points(a.left_points);
    auto rp = config::load_image_points(a.right_points);
    if (!obj) return die(obj.error().to_string());
    if (!lp) return die(lp.error().to_string());
    if (!rp) return die(rp.error().to_string());
    if (lp->size() != rp->size()) return die("left and right points files have different view counts");
    auto lv = calib::views_from_points(*obj, *lp, "left ");
    auto rv = calib::views_from_points(*obj, *rp, "right ");
    if (!lv) return die(lv.error().message);
    if (!rv) return die(rv.error().message);
    singles = {*lv, *rv};
    for (std::size_t i = 0; i < lv->size(); ++i)
      pairs.push_back({"pair " + std::to_string(i), (*lv)[i].object, {(*lv)[i].image, (*rv)[i].image}});
  } else {
    return die("give --left GLOB --right GLOB --board --square, or --object-points --left-points --right-points "
               "--image-size");
  }
  std::array<vision::Kb4CameraD, 2> models;
  const std::array<std::string, 2> given{a.left_calib, a.right_calib};
  for (std::size_t i = 0; i < 2; ++i) {
    if (!given[i].empty()) {
      auto m = load_any_camera(given[i], a.assume_equidistant, a.max_incidence_deg);
      if (!m) return die(m.error());
      models[i] = *m;
    } else {
      log_line(std::string("calibrating the intrinsics of camera ") + (i == 0 ? "0 (left)" : "1 (right)"));
      calib::IntrinsicOptions opt;
      opt.max_incidence_deg = a.max_incidence_deg;
      auto r = calib::calibrate_intrinsic(singles[i], size, opt, log_line);
      if (!r) return die(r.error().message);
      std::printf("camera %zu intrinsic rms %.4f px\n", i, r->rms_px);
      models[i] = r->model;
    }
  }
  calib::StereoOptions so;
  so.refine_intrinsics = a.refine;
  auto res = calib::calibrate_stereo(pairs, models, so, log_line);
  if (!res) return die(res.error().message);
  const auto& c = res->calibration;
  print_model("camera 0", c.models[0]);
  print_model("camera 1", c.models[1]);
  std::printf("R = [%.6f %.6f %.6f; %.6f %.6f %.6f; %.6f %.6f %.6f]\n", c.R(0, 0), c.R(0, 1), c.R(0, 2), c.R(1, 0),
              c.R(1, 1), c.R(1, 2), c.R(2, 0), c.R(2, 1), c.R(2, 2));
  std::printf("T = [%.6f %.6f %.6f] m   baseline %.4f m   stereo rms %.4f px over %zu pairs\n", c.T(0), c.T(1), c.T(2),
              c.baseline_m(), res->rms_px, pairs.size());
  for (const auto& v : res->views) std::printf("  %-60s rms %.4f px  max %.4f px\n", v.name.c_str(), v.rms_px, v.max_px);
  if (!a.out.empty()) {
    if (auto w = config::save_stereo_yaml(a.out, c); !w) return die(w.error().to_string());
    std::printf("wrote %s\n", a.out.c_str());
  }
  if (!a.kalibr.empty()) {
    config::KalibrCamchain chain;
    Eigen::Isometry3d T_c1_c0 = Eigen::Isometry3d::Identity();
    T_c1_c0.linear() = c.R;
    T_c1_c0.translation() = c.T;
    chain.cameras.push_back({c.models[0], std::nullopt, "", {1}});
    chain.cameras.push_back({c.models[1], T_c1_c0, "", {0}});
    if (auto w = config::save_kalibr_camchain(a.kalibr, chain); !w) return die(w.error().to_string());
    std::printf("wrote %s\n", a.kalibr.c_str());
  }
  return 0;
}

struct ConvertArgs {
  std::string in, out, from, to, camera_name = "camera";
  double max_incidence_deg = 90.0;
  bool assume_equidistant = false;
};

int run_convert(const ConvertArgs& a) {
  vision::Kb4CameraD model;
  if (a.from == "safetyd") {
    auto c = config::load_camera_yaml(a.in);
    if (!c) return die(c.error().to_string());
    model = c->calibration.model;
  } else if (a.from == "ros") {
    auto r = config::load_ros_camera_info(
        a.in, a.assume_equidistant ? config::PlumbBobPolicy::kTreatAsEquidistant : config::PlumbBobPolicy::kReject,
        a.max_incidence_deg);
    if (!r) return die(r.error().to_string());
    model = r->model;
  } else if (a.from == "kalibr") {
    auto k = config::load_kalibr_camchain(a.in, a.max_incidence_deg);
    if (!k) return die(k.error().to_string());
    if (k->cameras.size() > 1 && a.to != "kalibr")
      log_line("note: converting cam0 only of a " + std::to_string(k->cameras.size()) + "-camera chain");
    model = k->cameras[0].model;
  } else {
    return die("--from must be safetyd, ros or kalibr");
  }
  print_model("model", model);
  return write_camera(a.out, a.to, model, a.camera_name);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"safety-calib: fisheye intrinsic, stereo and mutual-view calibration for safetyd"};
  app.require_subcommand(1);

  IntrinsicArgs ia;
  auto* intr = app.add_subcommand("intrinsic", "Kannala-Brandt intrinsics from chessboard images or detected points");
  intr->add_option("--images", ia.images, "glob of chessboard images");
  intr->add_option("--board", ia.board, "inner corners COLSxROWS");
  intr->add_option("--square", ia.square_m, "square size in metres");
  intr->add_option("--object-points", ia.object_points, "OpenCV FileStorage file: image_0, image_1, ... (x y z)");
  intr->add_option("--image-points", ia.image_points, "OpenCV FileStorage file: image_0, image_1, ... (x y)");
  intr->add_option("--image-size", ia.image_size, "WxH (with points files)");
  intr->add_option("--max-incidence-deg", ia.max_incidence_deg, "field of view half-angle written to the calibration");
  intr->add_option("--out", ia.out, "calibration file to write");
  intr->add_option("--format", ia.format, "safetyd (default), ros or kalibr")->check(CLI::IsMember({"safetyd", "ros", "kalibr"}));
  intr->add_option("--camera-name", ia.camera_name, "camera_name for ROS output");
  intr->add_option("--report", ia.report, "report PNG (corner coverage and per-view errors)");
  intr->add_option("--corner-refinement", ia.corner_refinement,
                   "full (default: half-spacing window at full resolution) or ros (the ROS calibrator's two-scale "
                   "refinement, to reproduce a ROS calibration)")
      ->check(CLI::IsMember({"full", "ros"}));

  StereoArgs sa;
  auto* st = app.add_subcommand("stereo", "relative pose of camera 1 to camera 0 (R, T as cv::stereoCalibrate)");
  st->add_option("--left", sa.left, "glob of camera-0 images");
  st->add_option("--right", sa.right, "glob of camera-1 images (same count and order)");
  st->add_option("--board", sa.board, "inner corners COLSxROWS");
  st->add_option("--square", sa.square_m, "square size in metres");
  st->add_option("--object-points", sa.object_points, "board points file");
  st->add_option("--left-points", sa.left_points, "camera-0 image points file");
  st->add_option("--right-points", sa.right_points, "camera-1 image points file");
  st->add_option("--image-size", sa.image_size, "WxH (with points files)");
  st->add_option("--left-calib", sa.left_calib, "camera-0 intrinsics (safetyd, ROS or Kalibr file); else calibrated here");
  st->add_option("--right-calib", sa.right_calib, "camera-1 intrinsics; else calibrated here");
  st->add_flag("--refine-intrinsics", sa.refine, "refine the intrinsics in the stereo solve");
  st->add_flag("--assume-equidistant", sa.assume_equidistant, "read ROS plumb_bob coefficients as equidistant ones");
  st->add_option("--max-incidence-deg", sa.max_incidence_deg, "field of view half-angle");
  st->add_option("--out", sa.out, "stereo YAML to write");
  st->add_option("--kalibr", sa.kalibr, "also write a Kalibr camchain");

  ConvertArgs ca;
  auto* cv = app.add_subcommand("convert", "convert a camera calibration between safetyd, ROS and Kalibr formats");
  cv->add_option("--in", ca.in, "input file")->required();
  cv->add_option("--from", ca.from, "safetyd, ros or kalibr")->required();
  cv->add_option("--out", ca.out, "output file")->required();
  cv->add_option("--to", ca.to, "safetyd, ros or kalibr")->required();
  cv->add_option("--max-incidence-deg", ca.max_incidence_deg, "field of view for formats that carry none");
  cv->add_flag("--assume-equidistant", ca.assume_equidistant, "read ROS plumb_bob coefficients as equidistant ones");
  cv->add_option("--camera-name", ca.camera_name, "camera_name for ROS output");

  calib::MutualArgs ma;
  auto* mu = app.add_subcommand("mutual", "detect each camera in the other's image and check/refine the extrinsics");
  calib::add_mutual_options(*mu, ma);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    if (intr->parsed()) return run_intrinsic(ia);
    if (st->parsed()) return run_stereo(sa);
    if (cv->parsed()) return run_convert(ca);
    if (mu->parsed()) return calib::run_mutual(ma);
  } catch (const cv::Exception& e) {
    return die(std::string("OpenCV: ") + e.what());
  }
  return die("no subcommand");
}

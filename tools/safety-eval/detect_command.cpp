// safety-eval detect: the per-camera perception pipeline scored against ground truth, optionally beside OpenCV's
// BackgroundSubtractorMOG2 (defaults, shadows detected and counted as background) on the same frames in the
// same process. Timing covers exactly the per-frame call (pipeline.process / mog2->apply), single-threaded.
//
//   --scenario FILE   simulator scenario, both cameras: pixel precision/recall/F for person pixels (robot pixels
//                     count as neither), person_frame_recall, id_switches, timing
//   --cdnet DIR       CDnet 2014 folder, scored the CDnet way (temporal ROI frames, ROI pixels, 85/170 ignored)
//   --wallflower DIR  Wallflower protocol: frames 0-247 in, frame 247 scored against its hand segmentation
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/background_segm.hpp>

#include "config/scenario_loader.hpp"
#include "datasets.hpp"
#include "eval_metrics.hpp"
#include "json_writer.hpp"
#include "sim/simulator.hpp"
#include "subcommands.hpp"
#include "vision/perception.hpp"

namespace safetyd::eval {

namespace {

struct DetectOptions {
  std::string scenario, cdnet, wallflower;
  bool compare_mog2 = false;
  bool json = false;
  double fps = 30.0;
  std::int64_t max_frames = -1;
  int robot_margin_px = 3;
  std::string dump_dir;          // scenario: write image, truth and masks as PNGs here (diagnostics)
  int dump_every = 30;           // ... every this many frames
  bool no_reference = false;     // scenario: start without the commissioning reference
  int reference_frames = 30;     // scenario: frames of the empty scene averaged into the reference
  SecondModeOption second_mode;  // BackgroundParams::second_mode_* for experiments; -1 = the product default
  bool trace_misses = false;     // scenario: each uncovered person-frame on stderr
  bool trace_times = false;      // scenario: each frame's perception time and load on stderr
  // scenario: run the scenario this many times; the first is scored, all are timed, and the tail is also taken
  // over each frame's fastest run (a shared machine's bursts of stolen time hit one run, not all).
  int repeat = 1;
  // scenario: perception sees frame f at time origin + (t_f - origin) * time_stretch, as a daemon that runs
  // time_stretch times slower than an unpaced simulated source stamps its frames (arrival time). 1 = scene time.
  double time_stretch = 1.0;
  // scenario experiment: learn by time alone (BackgroundParams::nominal_frame_interval_s = 0), as before session 10.
  bool no_learn_clamp = false;
  // experiment: rebuild after every global change (BackgroundParams::return_to_previous_model off).
  bool no_return = false;
};

vision::PerceptionParams perception_params(const DetectOptions& o) {
  vision::PerceptionParams params;
  apply_second_mode(params, o.second_mode);
  if (o.no_return) params.background.return_to_previous_model = false;
  return params;
}

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }
// CPU time of this thread: on a shared machine, time the thread was preempted does not count.
double thread_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}
// Wall-clock and thread-CPU time per frame.
struct Timing {
  TimingStats wall, cpu;
  void append(const Timing& o) {
    wall.ms.insert(wall.ms.end(), o.wall.ms.begin(), o.wall.ms.end());
    cpu.ms.insert(cpu.ms.end(), o.cpu.ms.begin(), o.cpu.ms.end());
  }
};
// Sample i of the result is the fastest of the runs' sample i (wall and CPU separately); runs of unequal length
// are cut to the shortest.
Timing fastest_per_sample(const std::vector<Timing>& runs) {
  Timing t;
  if (runs.empty()) return t;
  std::size_t n = runs.front().cpu.ms.size();
  for (const Timing& r : runs) n = std::min({n, r.cpu.ms.size(), r.wall.ms.size()});
  t.wall.ms.assign(n, 0.0);
  t.cpu.ms.assign(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    double w = runs.front().wall.ms[i], c = runs.front().cpu.ms[i];
    for (const Timing& r : runs) {
      w = std::min(w, r.wall.ms[i]);
      c = std::min(c, r.cpu.ms[i]);
    }
    t.wall.ms[i] = w;
    t.cpu.ms[i] = c;
  }
  return t;
}
class Stopwatch {
 public:
  Stopwatch() : t0_(Clock::now()), c0_(thread_cpu_ms()) {}
  // Records the time since construction; returns the wall-clock milliseconds.
  double stop(Timing& into) const {
    const double c = thread_cpu_ms() - c0_;
    const double w = ms_since(t0_);
    into.wall.ms.push_back(w);
    into.cpu.ms.push_back(c);
    return w;
  }

 private:
  Clock::time_point t0_;
  double c0_;
};

// OpenCV MOG2 with its defaults; shadows (127) count as background.
struct Mog2 {
  cv::Ptr<cv::BackgroundSubtractorMOG2> model = cv::createBackgroundSubtractorMOG2();
  cv::Mat mask;
  cv::Mat1b detected;
  Timing time;
  PixelCounts px;
  const cv::Mat1b& apply(const cv::Mat& frame) {
    const Stopwatch sw;
    model->apply(frame, mask);
    sw.stop(time);
    cv::compare(mask, 255, detected, cv::CMP_EQ);
    return detected;
  }
};

void write_counts(JsonWriter& j, const PixelCounts& c) {
  j.field("precision", c.precision()).field("recall", c.recall()).field("f_measure", c.f_measure());
  j.field("tp", c.tp).field("fp", c.fp).field("fn", c.fn).field("tn", c.tn);
}
void write_timing(JsonWriter& j, const Timing& t) {
  j.field("ms_per_frame_median", t.wall.median()).field("ms_per_frame_p99", t.wall.p99());
  j.field("ms_per_frame_mean", t.wall.mean());
  j.field("cpu_ms_per_frame_median", t.cpu.median()).field("cpu_ms_per_frame_p99", t.cpu.p99());
}
void write_mog2(JsonWriter& j, const Mog2& m, const Timing& ours, bool with_pwc) {
  j.begin_object("mog2");
  write_counts(j, m.px);
  if (with_pwc) j.field("pwc", m.px.pwc());
  write_timing(j, m.time);
  j.end();
  const double med = m.time.wall.median();
  j.field("time_ratio_vs_mog2", med > 0 ? ours.wall.median() / med : 0.0);
  const double cmed = m.time.cpu.median();
  j.field("cpu_time_ratio_vs_mog2", cmed > 0 ? ours.cpu.median() / cmed : 0.0);
}

void print_counts(const char* who, const PixelCounts& c, const Timing& t) {
  std::printf("%-6s precision %.4f recall %.4f F %.4f   %.3f ms/frame median, %.3f p99 (cpu %.3f, %.3f)\n", who,
              c.precision(), c.recall(), c.f_measure(), t.wall.median(), t.wall.p99(), t.cpu.median(), t.cpu.p99());
}

int fail(const std::string& msg) {
  std::cerr << "safety-eval detect: " << msg << "\n";
  return 2;
}

cv::Mat1b person_mask(const vision::PerceptionPipeline& p) {
  cv::Mat1b m;
  cv::compare(p.foreground(), 255, m, cv::CMP_EQ);
  return m;
}

// Diagnostics: frame, truth labels (person 255, robot 128), final and raw foreground, track boxes.
void dump_frame(const std::string& dir, std::int64_t f, std::size_t c, const sim::RenderedCamera& rc,
                const vision::PerceptionPipeline& p) {
  const std::string stem = dir + "/f" + std::to_string(f) + "_c" + std::to_string(c);
  cv::Mat3b vis = rc.image.clone();
  for (const vision::Track& tr : p.tracks()) {
    const cv::Scalar col = tr.support == vision::TrackSupport::kDetected ? cv::Scalar(0, 255, 0)
                           : tr.support == vision::TrackSupport::kHeld   ? cv::Scalar(255, 255, 0)
                                                                         : cv::Scalar(0, 0, 255);
    cv::rectangle(vis, tr.box, col, 1);
    cv::putText(vis, std::to_string(tr.id), tr.box.tl(), cv::FONT_HERSHEY_PLAIN, 1.0, col);
  }
  cv::Mat1b truth(rc.labels.size(), static_cast<std::uint8_t>(0));
  truth.setTo(255, rc.labels == sim::kLabelPerson);
  truth.setTo(128, rc.labels == sim::kLabelRobot);
  cv::Mat top, bottom, all, fg3, tr3, raw3;
  cv::cvtColor(p.foreground(), fg3, cv::COLOR_GRAY2BGR);
  cv::cvtColor(truth, tr3, cv::COLOR_GRAY2BGR);
  cv::cvtColor(p.raw_foreground(), raw3, cv::COLOR_GRAY2BGR);
  cv::hconcat(vis, tr3, top);
  cv::hconcat(raw3, fg3, bottom);
  cv::vconcat(top, bottom, all);
  cv::imwrite(stem + ".png", all);
}

// Commissioning reference: the same room without people (and without camera faults), the arm at its start
// pose, averaged over the first `frames` frames: per pixel mean and sigma; pixels the arm covers in any of
// them are unknown. What an installer records once with the workspace empty.
struct Reference {
  std::array<cv::Mat, 2> mean, sigma;
  std::array<cv::Mat1b, 2> known;
};
Expected<Reference, std::string> commissioning_reference(const sim::ScenarioSpec& spec, int frames) {
  sim::ScenarioSpec empty = spec;
  empty.people.clear();
  empty.camera_faults.clear();
  auto simr = sim::Simulator::create(empty);
  if (!simr) return unexpected("reference: " + simr.error().message);
  std::array<sim::RenderedCamera, 2> out;
  sim::FrameTruth truth;
  simr->allocate(out, truth);
  Reference r;
  std::array<cv::Mat, 2> sum, sum2;
  cv::Mat f32;
  for (int f = 0; f < frames; ++f) {
    simr->render(f, out, truth);
    for (std::size_t c = 0; c < 2; ++c) {
      out[c].image.convertTo(f32, CV_32FC3);
      if (f == 0) {
        sum[c] = cv::Mat::zeros(f32.size(), CV_32FC3);
        sum2[c] = cv::Mat::zeros(f32.size(), CV_32FC3);
        r.known[c] = cv::Mat1b(f32.size(), static_cast<std::uint8_t>(255));
      }
      sum[c] += f32;
      sum2[c] += f32.mul(f32);
      r.known[c].setTo(0, out[c].labels == sim::kLabelRobot);
    }
  }
  for (std::size_t c = 0; c < 2; ++c) {
    r.mean[c] = sum[c] / frames;
    cv::Mat var = sum2[c] / frames - r.mean[c].mul(r.mean[c]);
    var = cv::max(var, 0.0);
    cv::sqrt(var, r.sigma[c]);
  }
  return r;
}

// ----------------------------------------------------------------------------------------------------------
int run_scenario(const DetectOptions& o) {
  auto spec = config::load_scenario(o.scenario);
  if (!spec) return fail(spec.error().to_string());
  auto simr = sim::Simulator::create(*spec);
  if (!simr) return fail(o.scenario + ": " + simr.error().message);
  sim::Simulator& sim = *simr;
  vision::PerceptionParams params = perception_params(o);
  // The camera's frame interval, as the daemon sets it from cameras.fps.
  params.background.nominal_frame_interval_s = o.no_learn_clamp ? 0.0 : 1.0 / spec->fps;
  std::optional<Reference> ref;
  if (!o.no_reference) {
    auto r = commissioning_reference(*spec, o.reference_frames);
    if (!r) return fail(r.error());
    ref = std::move(r).value();
  }
  using Pipes = std::array<std::unique_ptr<vision::PerceptionPipeline>, 2>;
  // Fresh pipelines for a run of the scenario; an empty string on success.
  const auto make_pipes = [&](Pipes& pipes) -> std::string {
    for (std::size_t c = 0; c < 2; ++c) {
      auto p = vision::PerceptionPipeline::create(sim.rig().cameras[c].model, params);
      if (!p) return std::string("camera ") + std::to_string(c) + ": " + vision::to_string(p.error());
      pipes[c] = std::make_unique<vision::PerceptionPipeline>(std::move(p).value());
      if (ref) {
        const auto r = pipes[c]->set_reference(ref->mean[c], ref->sigma[c], ref->known[c]);
        if (!r) return std::string("reference: ") + vision::to_string(r.error());
      }
    }
    return {};
  };
  Pipes pipes;
  if (const std::string e = make_pipes(pipes); !e.empty()) return fail(e);
  std::array<Mog2, 2> mog;
  Timing mog_all;  // both cameras' MOG2 times in the order of all_times
  std::array<sim::RenderedCamera, 2> out;
  sim::FrameTruth truth;
  sim.allocate(out, truth);
  std::array<PixelCounts, 2> px{};
  std::array<Timing, 2> times;
  Timing all_times;
  TrackCoverage coverage;
  std::array<TrackCoverage, 2> cam_coverage;
  std::uint64_t global_changes = 0, returns = 0, errors = 0, ghosts = 0, overflow = 0;
  bool faults = !spec->camera_faults.empty();
  std::string first_error;
  const std::int64_t n = o.max_frames >= 0 ? std::min(o.max_frames, sim.frame_count()) : sim.frame_count();
  const cv::Mat kernel =
      cv::getStructuringElement(cv::MORPH_ELLIPSE, {2 * o.robot_margin_px + 1, 2 * o.robot_margin_px + 1});
  cv::Mat1b robot;
  // The robot mask the geometry layer will give: the arm's true pixels with a safety margin.
  const auto robot_mask = [&](const sim::RenderedCamera& rc) -> const cv::Mat1b& {
    cv::compare(rc.labels, sim::kLabelRobot, robot, cv::CMP_EQ);
    if (o.robot_margin_px > 0) cv::dilate(robot, robot, kernel);
    return robot;
  };
  // Scene time of frame f (set t_origin at frame 0), once per frame in integer nanoseconds: at stretch 1 this is
  // the scene time exactly.
  MonoTime t_origin{};
  const auto frame_time = [&](const sim::FrameTruth& tr) {
    return t_origin + Duration{static_cast<std::int64_t>(
                          std::llround(static_cast<double>((tr.timestamp - t_origin).count()) * o.time_stretch))};
  };
  std::vector<TruePerson> people;
  for (std::int64_t f = 0; f < n; ++f) {
    sim.render(f, out, truth);
    if (f == 0) t_origin = truth.timestamp;
    const MonoTime t = frame_time(truth);
    for (std::size_t c = 0; c < 2; ++c) {
      const sim::RenderedCamera& rc = out[c];
      robot_mask(rc);
      const Stopwatch sw;
      const auto st = pipes[c]->process(rc.image, t, robot);
      const double ms = sw.stop(times[c]);
      sw.stop(all_times);
      if (o.trace_times)
        std::fprintf(stderr,
                     "time frame %lld camera %zu: %.3f ms cpu %.3f ms, raw fg %u px, %u person blobs, %u tracks%s\n",
                     static_cast<long long>(f), c, ms, times[c].cpu.ms.back(),
                     st ? static_cast<unsigned>(st->background.foreground_pixels) : 0u, st ? st->person_blobs : 0u,
                     st ? st->tracks : 0u, st && st->background.global_change ? ", global change" : "");
      if (!st) {
        if (errors++ == 0) first_error = vision::to_string(st.error());
        continue;
      }
      global_changes += st->background.global_change ? 1u : 0u;
      returns += st->background.returned_to_previous ? 1u : 0u;
      ghosts += st->ghosts_relearnt;
      overflow += st->track_overflow;
      score_labels(person_mask(*pipes[c]), rc.labels, pipes[c]->valid_mask(), px[c]);
      people.clear();
      for (std::size_t k = 0; k < truth.people.size(); ++k)
        people.push_back(TruePerson{static_cast<int>(k + 1), truth.people[k].id, truth.people[k].visible_pixels[c]});
      const std::uint64_t counted = coverage.instances(), covered = coverage.covered();
      coverage.add_frame(static_cast<int>(c), people, rc.person_index, pipes[c]->tracks());
      const std::uint64_t seen = coverage.instances() - counted, missed = seen - (coverage.covered() - covered);
      if (o.trace_misses && missed > 0)
        std::fprintf(stderr, "miss frame %lld camera %zu: %llu of %llu person(s) uncovered, %zu tracks\n",
                     static_cast<long long>(f), c, static_cast<unsigned long long>(missed),
                     static_cast<unsigned long long>(seen), pipes[c]->tracks().size());
      cam_coverage[c].add_frame(static_cast<int>(c), people, rc.person_index, pipes[c]->tracks());
      if (o.compare_mog2) {
        score_labels(mog[c].apply(rc.image), rc.labels, pipes[c]->valid_mask(), mog[c].px);
        mog_all.wall.ms.push_back(mog[c].time.wall.ms.back());
        mog_all.cpu.ms.push_back(mog[c].time.cpu.ms.back());
      }
      if (!o.dump_dir.empty() && f % o.dump_every == 0) dump_frame(o.dump_dir, f, c, rc, *pipes[c]);
    }
    faults = faults || truth.camera_covered[0] || truth.camera_covered[1] || truth.camera_frozen[0] ||
             truth.camera_frozen[1];
  }
  // Timing-only runs (--repeat): the same frames through fresh pipelines (and MOG2s), in the same order.
  std::vector<Timing> run_times(1, all_times), run_mog(1, mog_all);
  for (int r = 1; r < o.repeat; ++r) {
    Pipes rp;
    if (const std::string e = make_pipes(rp); !e.empty()) return fail(e);
    std::array<Mog2, 2> rm;
    Timing ours, theirs;
    for (std::int64_t f = 0; f < n; ++f) {
      sim.render(f, out, truth);
      if (f == 0) t_origin = truth.timestamp;
      const MonoTime t = frame_time(truth);
      for (std::size_t c = 0; c < 2; ++c) {
        robot_mask(out[c]);
        const Stopwatch sw;
        const auto st = rp[c]->process(out[c].image, t, robot);
        sw.stop(ours);
        if (!st) return fail("repeat run " + std::to_string(r) + ": " + vision::to_string(st.error()));
        if (o.compare_mog2) {
          rm[c].apply(out[c].image);
          theirs.wall.ms.push_back(rm[c].time.wall.ms.back());
          theirs.cpu.ms.push_back(rm[c].time.cpu.ms.back());
        }
      }
    }
    run_times.push_back(std::move(ours));
    run_mog.push_back(std::move(theirs));
  }
  const Timing fastest = fastest_per_sample(run_times), mog_fastest = fastest_per_sample(run_mog);
  PixelCounts total = px[0];
  total += px[1];
  Mog2 mog_total;
  if (o.compare_mog2) {
    mog_total.px = mog[0].px;
    mog_total.px += mog[1].px;
    mog_total.time = mog[0].time;
    mog_total.time.append(mog[1].time);
  }
  if (o.json) {
    JsonWriter j;
    j.field("mode", "scenario").field("scenario", spec->name).field("file", o.scenario).field("frames", n);
    j.field("camera_faults", faults);
    j.field("reference", !o.no_reference);
    write_counts(j, total);
    j.field("person_frame_recall", coverage.recall()).field("person_frames", coverage.instances());
    j.field("id_switches", coverage.id_switches());
    write_timing(j, all_times);
    j.field("global_changes", global_changes)
        .field("returns_to_previous_model", returns)
        .field("ghosts_relearnt", ghosts)
        .field("track_overflow", overflow);
    j.field("errors", errors);
    if (errors > 0) j.field("first_error", first_error);
    j.begin_array("cameras");
    for (std::size_t c = 0; c < 2; ++c) {
      j.begin_object();
      write_counts(j, px[c]);
      j.field("person_frame_recall", cam_coverage[c].recall()).field("id_switches", cam_coverage[c].id_switches());
      write_timing(j, times[c]);
      j.end();
    }
    j.end();
    j.begin_array("people");
    for (const auto& [id, v] : coverage.per_person()) {
      j.begin_object().field("id", id).field("person_frames", v.first);
      j.field("recall", v.first == 0 ? 1.0 : static_cast<double>(v.second) / static_cast<double>(v.first)).end();
    }
    j.end();
    if (o.compare_mog2) write_mog2(j, mog_total, all_times, false);
    if (o.repeat > 1) {
      j.field("repeat", o.repeat);
      j.begin_array("cpu_p99_over_median_per_run");
      for (const Timing& rt : run_times) j.value(rt.cpu.p99() / std::max(rt.cpu.median(), 1e-9));
      j.end();
      j.begin_object("fastest_of_runs");
      write_timing(j, fastest);
      j.field("cpu_p99_over_median", fastest.cpu.p99() / std::max(fastest.cpu.median(), 1e-9));
      if (o.compare_mog2) {
        j.field("mog2_cpu_ms_per_frame_median", mog_fastest.cpu.median());
        j.field("cpu_time_ratio_vs_mog2", fastest.cpu.median() / std::max(mog_fastest.cpu.median(), 1e-9));
      }
      j.end();
    }
    std::cout << j.str() << "\n";
  } else {
    std::printf("scenario %s: %lld frames x 2 cameras%s\n", spec->name.c_str(), static_cast<long long>(n),
                faults ? " (camera faults)" : "");
    print_counts("ours", total, all_times);
    std::printf(
        "       person_frame_recall %.4f over %llu person-frames, id_switches %llu, global changes %llu, "
        "errors %llu\n",
        coverage.recall(), static_cast<unsigned long long>(coverage.instances()),
        static_cast<unsigned long long>(coverage.id_switches()), static_cast<unsigned long long>(global_changes),
        static_cast<unsigned long long>(errors));
    if (o.compare_mog2) {
      print_counts("mog2", mog_total.px, mog_total.time);
      std::printf("       time ratio ours/mog2 %.3f (cpu %.3f)\n",
                  all_times.wall.median() / mog_total.time.wall.median(),
                  all_times.cpu.median() / mog_total.time.cpu.median());
    }
  }
  return errors > 0 ? 1 : 0;
}

// ----------------------------------------------------------------------------------------------------------
Expected<vision::PerceptionPipeline, std::string> ordinary_pipeline(int width, int height, const DetectOptions& o) {
  vision::PerceptionParams params = perception_params(o);
  params.pattern.up_in_camera = Eigen::Vector3d(0.0, -1.0, 0.0);  // a camera looking sideways: image up
  auto p = vision::PerceptionPipeline::create(ordinary_camera(width, height), params);
  if (!p) return unexpected(std::string(vision::to_string(p.error())));
  return std::move(p).value();
}

int run_cdnet(const DetectOptions& o) {
  auto seq = load_cdnet(o.cdnet);
  if (!seq) return fail(seq.error());
  std::unique_ptr<vision::PerceptionPipeline> pipe;
  Mog2 mog;
  PixelCounts px;
  Timing times;
  std::uint64_t errors = 0, scored = 0;
  std::string first_error;
  const int last = o.max_frames >= 0 ? std::min<int>(seq->last, static_cast<int>(o.max_frames)) : seq->last;
  for (int n = 1; n <= last; ++n) {
    const cv::Mat frame = cv::imread(seq->input_path(n), cv::IMREAD_COLOR);
    if (frame.empty()) return fail(seq->input_path(n) + ": cannot read");
    if (!pipe) {
      if (seq->roi.size() != frame.size()) return fail(seq->dir + ": ROI.bmp size differs from the frames'");
      auto p = ordinary_pipeline(frame.cols, frame.rows, o);
      if (!p) return fail(p.error());
      pipe = std::make_unique<vision::PerceptionPipeline>(std::move(p).value());
    }
    const Stopwatch sw;
    const auto st = pipe->process(frame, MonoTime::from_seconds((n - 1) / o.fps), cv::Mat1b());
    sw.stop(times);
    if (!st && errors++ == 0) first_error = vision::to_string(st.error());
    const cv::Mat1b* mog_mask = o.compare_mog2 ? &mog.apply(frame) : nullptr;
    if (n < seq->first) continue;
    const cv::Mat1b gt = cv::imread(seq->gt_path(n), cv::IMREAD_GRAYSCALE);
    if (gt.empty() || gt.size() != frame.size()) return fail(seq->gt_path(n) + ": missing or of the wrong size");
    score_cdnet(person_mask(*pipe), gt, seq->roi, px);
    if (mog_mask != nullptr) score_cdnet(*mog_mask, gt, seq->roi, mog.px);
    ++scored;
  }
  if (o.json) {
    JsonWriter j;
    j.field("mode", "cdnet").field("dir", o.cdnet).field("frames", last).field("frames_scored", scored);
    write_counts(j, px);
    j.field("pwc", px.pwc());
    write_timing(j, times);
    j.field("errors", errors);
    if (errors > 0) j.field("first_error", first_error);
    if (o.compare_mog2) write_mog2(j, mog, times, true);
    std::cout << j.str() << "\n";
  } else {
    std::printf("cdnet %s: %d frames, %llu scored\n", o.cdnet.c_str(), last, static_cast<unsigned long long>(scored));
    print_counts("ours", px, times);
    if (o.compare_mog2) print_counts("mog2", mog.px, mog.time);
  }
  return errors > 0 ? 1 : 0;
}

// ----------------------------------------------------------------------------------------------------------
int run_wallflower(const DetectOptions& o) {
  auto seq = load_wallflower(o.wallflower);
  if (!seq) return fail(seq.error());
  const cv::Mat gt_raw = cv::imread(seq->gt_path(), cv::IMREAD_GRAYSCALE);
  if (gt_raw.empty()) return fail(seq->gt_path() + ": cannot read");
  cv::Mat1b gt;
  cv::compare(gt_raw, 128, gt, cv::CMP_GE);  // 255 = foreground; a few stray grey pixels exist
  std::unique_ptr<vision::PerceptionPipeline> pipe;
  Mog2 mog;
  Timing times;
  PixelCounts px;
  std::uint64_t errors = 0;
  std::string first_error;
  std::vector<int> global_changes;  // frames declared a global illumination change (the model rebuilt)
  double eval_changed_share = 0.0;  // the scored frame: changed share of the pixels believed background
  for (int n = 0; n <= seq->eval_frame; ++n) {
    const cv::Mat frame = cv::imread(seq->frame_path(n), cv::IMREAD_COLOR);
    if (frame.empty()) return fail(seq->frame_path(n) + ": cannot read");
    if (!pipe) {
      auto p = ordinary_pipeline(frame.cols, frame.rows, o);
      if (!p) return fail(p.error());
      pipe = std::make_unique<vision::PerceptionPipeline>(std::move(p).value());
    }
    const Stopwatch sw;
    const auto st = pipe->process(frame, MonoTime::from_seconds(n / o.fps), cv::Mat1b());
    sw.stop(times);
    if (!st && errors++ == 0) first_error = vision::to_string(st.error());
    if (st && st->background.global_change) global_changes.push_back(n);
    if (st && n == seq->eval_frame && st->background.background_pixels > 0)
      eval_changed_share = static_cast<double>(st->background.changed_pixels) / st->background.background_pixels;
    const cv::Mat1b& mm = mog.apply(frame);
    if (n == seq->eval_frame) {
      if (gt.size() != frame.size()) return fail(seq->gt_path() + ": size differs from the frames'");
      // Ground truth is binary here: 255 motion, 0 static.
      cv::Mat1b gt_cd = gt.clone();
      score_cdnet(person_mask(*pipe), gt_cd, cv::Mat1b(), px);
      score_cdnet(mm, gt_cd, cv::Mat1b(), mog.px);
      if (!o.dump_dir.empty()) {
        const std::string stem = o.dump_dir + "/wallflower_" + std::to_string(n);
        cv::imwrite(stem + "_frame.png", frame);
        cv::imwrite(stem + "_ours.png", pipe->foreground());
        cv::imwrite(stem + "_raw.png", pipe->raw_foreground());
        cv::imwrite(stem + "_mog2.png", mm);
        cv::imwrite(stem + "_gt.png", gt);
        cv::Mat row, g3, r3, o3, m3;
        cv::cvtColor(gt, g3, cv::COLOR_GRAY2BGR);
        cv::cvtColor(pipe->raw_foreground(), r3, cv::COLOR_GRAY2BGR);
        cv::cvtColor(pipe->foreground(), o3, cv::COLOR_GRAY2BGR);
        cv::cvtColor(mm, m3, cv::COLOR_GRAY2BGR);
        cv::hconcat(std::vector<cv::Mat>{frame, g3, r3, o3, m3}, row);
        cv::resize(row, row, {}, 2.0, 2.0, cv::INTER_NEAREST);
        cv::imwrite(stem + "_montage.png", row);  // frame | truth | raw | ours | MOG2
      }
    }
  }
  if (o.json) {
    JsonWriter j;
    j.field("mode", "wallflower").field("dir", o.wallflower).field("eval_frame", seq->eval_frame);
    write_counts(j, px);
    write_timing(j, times);
    j.field("errors", errors);
    if (errors > 0) j.field("first_error", first_error);
    j.field("eval_frame_changed_share", eval_changed_share);
    j.begin_array("global_change_frames");
    for (const int g : global_changes) j.value(g);
    j.end();
    write_mog2(j, mog, times, false);
    std::cout << j.str() << "\n";
  } else {
    std::printf("wallflower %s: frame %d (after frames 0-%d)\n", o.wallflower.c_str(), seq->eval_frame,
                seq->eval_frame);
    print_counts("ours", px, times);
    print_counts("mog2", mog.px, mog.time);
    std::printf("       errors: ours fp %llu fn %llu, mog2 fp %llu fn %llu\n", static_cast<unsigned long long>(px.fp),
                static_cast<unsigned long long>(px.fn), static_cast<unsigned long long>(mog.px.fp),
                static_cast<unsigned long long>(mog.px.fn));
  }
  return errors > 0 ? 1 : 0;
}

}  // namespace

void register_detect(CLI::App& app, int& exit_code) {
  auto opts = std::make_shared<DetectOptions>();
  CLI::App* cmd = app.add_subcommand("detect", "perception against ground truth (and OpenCV MOG2)");
  auto* sc = cmd->add_option("--scenario", opts->scenario, "simulator scenario TOML")->check(CLI::ExistingFile);
  auto* cd = cmd->add_option("--cdnet", opts->cdnet, "CDnet 2014 sequence folder")->check(CLI::ExistingDirectory);
  auto* wf =
      cmd->add_option("--wallflower", opts->wallflower, "Wallflower sequence folder")->check(CLI::ExistingDirectory);
  sc->excludes(cd)->excludes(wf);
  cd->excludes(wf);
  cmd->add_flag("--compare-mog2", opts->compare_mog2, "also run OpenCV MOG2 on the same frames");
  cmd->add_flag("--json", opts->json, "print one JSON object");
  cmd->add_option("--fps", opts->fps, "frame rate of CDnet/Wallflower footage (timestamps)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--max-frames", opts->max_frames, "stop after this many frames");
  cmd->add_option("--robot-margin", opts->robot_margin_px, "scenario: robot mask dilation in pixels")
      ->check(CLI::Range(0, 50));
  cmd->add_option("--dump-dir", opts->dump_dir, "write frame/truth/raw/final mask PNGs here (scenario, wallflower)")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--dump-every", opts->dump_every, "scenario: dump every N-th frame")->check(CLI::PositiveNumber);
  cmd->add_flag("--no-reference", opts->no_reference,
                "scenario: no commissioning reference (the model starts from the first frame)");
  cmd->add_option("--reference-frames", opts->reference_frames, "scenario: empty-scene frames in the reference")
      ->check(CLI::Range(2, 300));
  add_second_mode_option(cmd, opts->second_mode);
  cmd->add_option("--time-stretch", opts->time_stretch,
                  "scenario experiment: perception time runs this many times slower than the scene's (a slow daemon "
                  "stamping an unpaced source's frames on arrival)")
      ->check(CLI::Range(1.0, 20.0));
  cmd->add_flag("--no-learn-clamp", opts->no_learn_clamp,
                "scenario experiment: background learning by time alone (no nominal frame interval)");
  cmd->add_flag("--no-return", opts->no_return,
                "experiment: rebuild after every global change (no return to the previous model)");
  cmd->add_flag("--trace-misses", opts->trace_misses, "scenario: each person-frame no track covers, on stderr");
  cmd->add_option("--repeat", opts->repeat,
                  "scenario: run it N times (the first scored, all timed); also report the timing of each frame's "
                  "fastest run")
      ->check(CLI::Range(1, 20));
  cmd->add_flag("--trace-times", opts->trace_times,
                "scenario: each frame's perception time (wall, CPU) with its foreground, blobs and tracks, on stderr");
  cmd->callback([opts, &exit_code] {
    if (!opts->scenario.empty())
      exit_code = run_scenario(*opts);
    else if (!opts->cdnet.empty())
      exit_code = run_cdnet(*opts);
    else if (!opts->wallflower.empty())
      exit_code = run_wallflower(*opts);
    else
      exit_code = fail("give one of --scenario, --cdnet, --wallflower");
  });
}

}  // namespace safetyd::eval

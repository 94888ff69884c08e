// safety-eval distance: the whole person chain (safety/person_chain.hpp: perception of both cameras, stereo
// matching, triangulation, one-camera bounds, distance to the robot model) on a simulated scenario, against the
// simulator's exact person-robot distances. The arm's joint angles come from the simulator's truth (the arm
// controller reports them on the robot).
//
// Scored over (frame, true person) instances whose true minimum distance lies in [0.5, 5] m:
//   abs_error_m_p50/p95, rel_error_p95   |nominal - truth| (and / truth), over instances the chain located
//   within_target_share                 share of located instances with |nominal - truth| <= max(0.10 m, 5 %)
//   max_overestimate_m                  max over instances of (lower bound - truth): the dangerous side; for an
//                                       instance the chain did not associate with that person, the smallest lower
//                                       bound of all the chain's persons in that frame is used (what the monitor
//                                       acts on), so a missed person shows up here as a large overestimate
//   max_overestimate_near_m             the same over instances closer than 0.5 m (not scored otherwise), with
//                                       near_instances and near_overestimates_over_0_15_m (instances whose lower
//                                       bound exceeds the truth by more than issue 4's 0.15 m)
//   unmatched_share                     located instances that only one camera saw (one-camera bound)
//   located_share                       instances with >= 200 visible pixels in some camera, after the warm-up,
//                                       that the chain associated with the person
//   ms_per_pair_median/p99              PersonChain::process, single thread
//   error_budget                        instances outside max(0.10 m, 5 %) (or not located) by cause, first that
//                                       applies: no_track (no chain person associated); one_camera (one-camera
//                                       bound); wrong_match (the two pixels lie on different true people or one on
//                                       none); held_pixel (a pixel carried from an earlier frame: timing);
//                                       triangulation (the stereo point lies off the true body: more than 0.35 m
//                                       horizontally from its axis or outside its height); nearest_point (the
//                                       stereo point is on the body, the error is in which body point was taken
//                                       and the body model around it); no_point (two cameras, no triangulation).
//                                       Each cause: count, share of instances, median signed error (m).
//   nominal_<source>_n / _within_share / _median_error_m
//                                       located instances by the source of their nominal (PersonEstimate::
//                                       nominal_source: stereo, fixed_height, last_fix, prior, near_end): count,
//                                       share of them within max(0.10 m, 5 %), median signed nominal - truth (m)
//   within_target_share_without_prior   within_target_share over located instances whose nominal is not the
//                                       anthropometric prior (kept apart so that a prior cannot hide anything)
//   reference                           whether the commissioning reference was used (default, the product path
//                                       as in `safety-eval safety`; --no-reference: the models start from frame 0,
//                                       which absorbs a person present at start into the background)
// Association: the true person whose pixels (person_index) lie at the estimate's representative pixel.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "chain_eval.hpp"
#include "config/scenario_loader.hpp"
#include "eval_metrics.hpp"
#include "json_writer.hpp"
#include "sim/simulator.hpp"
#include "sim_reference.hpp"
#include "subcommands.hpp"

namespace safetyd::eval {

namespace {

struct DistanceOptions {
  std::string scenario;
  bool json = false;
  std::int64_t max_frames = -1;
  std::int64_t first_frame = 0;
  double warmup_s = 1.0;
  bool trace = false;
  bool carve = false;
  std::int64_t dump_frame = -1;
  bool no_reference = false;
  int reference_frames = 60;
  bool nominal_prior = false;
  bool top_point_axis = false;
  SecondModeOption second_mode;  // experiment: BackgroundParams::second_mode_*; -1 = the product default
};

constexpr std::size_t kSources = 5;  // safety::NominalSource values (kStereo .. kNearEnd)

using Clock = std::chrono::steady_clock;

// kNearestPointUnseen: a kNearestPoint instance whose true nearest body point lies outside both cameras' fields of
// view (e.g. a foot below their horizon): no camera can measure that point, only the body's visible part.
enum Cause : std::size_t {
  kNoTrack,
  kOneCamera,
  kWrongMatch,
  kHeldPixel,
  kTriangulation,
  kNearestPoint,
  kNoPoint,
  kNearestPointUnseen,
  kCauses
};
constexpr std::array<const char*, kCauses> kCauseName{"no_track",   "one_camera",          "wrong_match",
                                                      "held_pixel", "triangulation",       "nearest_point",
                                                      "no_point",   "nearest_point_unseen"};

// The true person (1-based, 0 none) at or within search_px of px in one camera.
int person_at(const sim::RenderedCamera& cam, const Eigen::Vector2d& px, int search_px = 4) {
  const cv::Mat1b& idx = cam.person_index;
  const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
  int best = 0, best_d2 = std::numeric_limits<int>::max();
  for (int dy = -search_px; dy <= search_px; ++dy)
    for (int dx = -search_px; dx <= search_px; ++dx) {
      const int x = u + dx, y = v + dy;
      if (x < 0 || y < 0 || x >= idx.cols || y >= idx.rows || idx(y, x) == 0) continue;
      if (dx * dx + dy * dy < best_d2) {
        best_d2 = dx * dx + dy * dy;
        best = idx(y, x);
      }
    }
  return best;
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(pos);
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - static_cast<double>(lo));
}

int fail(const std::string& msg) {
  std::cerr << "safety-eval distance: " << msg << "\n";
  return 2;
}

int run_distance(const DistanceOptions& o) {
  auto opened = open_scenario_chain(o.scenario, o.carve, o.nominal_prior, o.second_mode, o.top_point_axis);
  if (!opened) return fail(opened.error());
  const sim::ScenarioSpec* spec = &opened->spec;
  sim::Simulator& sim = *opened->sim;
  auto chain = std::move(opened->chain);
  if (!o.no_reference) {
    // As `safety-eval safety` and the daemon: the commissioning reference of the empty workspace.
    auto ref = record_sim_reference(*spec, chain->config(), o.reference_frames);
    if (!ref) return fail(ref.error());
    if (auto a = apply_reference(*chain, *ref); !a) return fail(a.error());
  }

  std::array<sim::RenderedCamera, 2> out;
  sim::FrameTruth truth;
  sim.allocate(out, truth);
  const std::int64_t end =
      o.max_frames >= 0 ? std::min(sim.frame_count(), o.first_frame + o.max_frames) : sim.frame_count();
  std::vector<double> abs_err, rel_err, abs_err_stereo;
  std::uint64_t within_stereo = 0;
  std::uint64_t instances = 0, located = 0, single = 0, within = 0, visible = 0, visible_located = 0;
  std::uint64_t errors = 0, evidence_invalid = 0;
  double max_over = -std::numeric_limits<double>::infinity();
  double max_over_truth = 0.0;
  std::int64_t max_over_frame = -1;
  double max_over_near = -std::numeric_limits<double>::infinity();
  std::int64_t max_over_near_frame = -1;
  std::uint64_t near_instances = 0, near_over = 0;
  std::string first_error;
  TimingStats times;
  std::array<std::vector<double>, kCauses> cause_err;
  std::size_t max_over_cause = kCauses;
  std::array<std::vector<double>, kSources> source_err;  // signed nominal - truth per located instance
  std::array<std::uint64_t, kSources> source_within{};
  std::uint64_t located_no_prior = 0, within_no_prior = 0;
  for (std::int64_t f = o.first_frame; f < end; ++f) {
    sim.render(f, out, truth);
    const auto t0 = Clock::now();
    auto r = chain->process(out[0].image, truth.timestamp, out[1].image, truth.timestamp, truth.joint_rad);
    times.ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    if (!r) {
      if (errors++ == 0) first_error = safety::to_string(r.error());
      continue;
    }
    const safety::ChainResult& res = chain->result();
    if (!res.evidence_valid) ++evidence_invalid;
    if (o.trace) {
      std::fprintf(stderr, "f %lld truth", static_cast<long long>(f));
      for (const auto& tp : truth.people)
        std::fprintf(stderr, " [d %.3f pos %.2f %.2f vis %d %d near %.2f %.2f %.2f]", tp.min_distance_m,
                     tp.position_m.x(), tp.position_m.y(), tp.visible_pixels[0], tp.visible_pixels[1],
                     tp.nearest_point_m.x(), tp.nearest_point_m.y(), tp.nearest_point_m.z());
      int miss[2] = {0, 0}, rob[2] = {0, 0};
      for (std::size_t c = 0; c < 2; ++c)
        for (int y = 0; y < out[c].labels.rows; ++y)
          for (int x = 0; x < out[c].labels.cols; ++x)
            if (out[c].labels(y, x) == sim::kLabelRobot) {
              ++rob[c];
              if (chain->robot_mask(c)(y, x) == 0) ++miss[c];
            }
      std::fprintf(stderr, " | ovf %d det %d %d tovf %u %u", res.persons_overflow ? 1 : 0,
                   res.perception[0].detection_valid ? 1 : 0, res.perception[1].detection_valid ? 1 : 0,
                   res.perception[0].track_overflow, res.perception[1].track_overflow);
      std::fprintf(stderr, " | valid %d robot px %d %d unmasked %d %d\n", res.evidence_valid ? 1 : 0, rob[0], rob[1],
                   miss[0], miss[1]);
      for (const auto& p : res.persons)
        std::fprintf(
            stderr,
            "    id %d cams %d tr %d %d px (%.1f %.1f) (%.1f %.1f) lo %.3f nom %.3f hi %.3f amb %d "
            "part %d pp %.2f %.2f %.2f lab %d %d tp %d src %s h %.2f X %.2f %.2f %.2f\n",
            p.input.track_id, p.input.cameras, p.track[0], p.track[1], p.px[0].x(), p.px[0].y(), p.px[1].x(),
            p.px[1].y(), p.distance.lower_m, p.distance.nominal_m, p.distance.upper_m, p.ambiguous ? 1 : 0,
            static_cast<int>(p.distance.nearest_part), p.distance.person_point.x(), p.distance.person_point.y(),
            p.distance.person_point.z(), out[0].labels(static_cast<int>(p.px[0].y()), static_cast<int>(p.px[0].x())),
            out[1].labels(static_cast<int>(p.px[1].y()), static_cast<int>(p.px[1].x())), true_person_of(p, out),
            safety::to_string(p.nominal_source), p.nominal_height_m, p.point.x(), p.point.y(), p.point.z());
    }
    if (f == o.dump_frame) {
      for (std::size_t c = 0; c < 2; ++c) {
        cv::Mat img = out[c].image.clone();
        img.setTo(cv::Scalar(0, 0, 255), chain->perception(c).foreground() == 255);
        img.setTo(cv::Scalar(0, 255, 0), chain->robot_mask(c));
        for (const auto& p : res.persons)
          if (p.track[c] >= 0)
            cv::circle(img, cv::Point(static_cast<int>(p.px[c].x()), static_cast<int>(p.px[c].y())), 6,
                       cv::Scalar(255, 0, 255), 2);
        cv::imwrite("/tmp/chain_dump_" + std::to_string(c) + ".png", img);
        cv::imwrite("/tmp/chain_raw_" + std::to_string(c) + ".png", out[c].image);
        // The masks the chain decided on: raw foreground, and the final mask (255 person, 128 robot).
        cv::imwrite("/tmp/chain_rawfg_" + std::to_string(c) + ".png", chain->perception(c).raw_foreground());
        cv::imwrite("/tmp/chain_final_" + std::to_string(c) + ".png", chain->perception(c).foreground());
      }
    }
    const bool warm = (truth.timestamp.seconds() - sim.timestamp(o.first_frame).seconds()) >= o.warmup_s;
    double any_lower = std::numeric_limits<double>::infinity();
    for (const auto& p : res.persons) any_lower = std::min(any_lower, p.distance.lower_m);
    for (std::size_t k = 0; k < truth.people.size(); ++k) {
      const sim::PersonTruth& tp = truth.people[k];
      const double d = tp.min_distance_m;
      const bool is_visible = std::max(tp.visible_pixels[0], tp.visible_pixels[1]) >= 200;
      // The chain's persons associated with this true person; the nearest (lowest lower bound) counts.
      const safety::PersonEstimate* best = nullptr;
      for (const auto& p : res.persons) {
        if (true_person_of(p, out) != static_cast<int>(k + 1)) continue;
        if (best == nullptr || p.distance.lower_m < best->distance.lower_m) best = &p;
      }
      if (warm && is_visible) {
        ++visible;
        if (best != nullptr) ++visible_located;
      }
      if (d < 0.5) {
        // Closer than the scored range: not scored for accuracy, but the dangerous side counts most here.
        const double lower = best != nullptr ? best->distance.lower_m : any_lower;
        ++near_instances;
        if (std::isfinite(lower) && lower - d > max_over_near) {
          max_over_near = lower - d;
          max_over_near_frame = f;
        }
        if (std::isfinite(lower) && lower - d > 0.15) ++near_over;
      }
      if (!(d >= 0.5 && d <= 5.0)) continue;
      ++instances;
      std::size_t cause = kNoTrack;
      if (best != nullptr) {
        const int pk = static_cast<int>(k + 1);
        if (best->input.cameras < 2)
          cause = kOneCamera;
        else if (person_at(out[0], best->px[0]) != pk || person_at(out[1], best->px[1]) != pk)
          cause = kWrongMatch;
        else if (best->held[0] || best->held[1])
          cause = kHeldPixel;
        else if (!best->triangulated)
          cause = kNoPoint;
        else {
          const Eigen::Vector3d& X = best->point;
          const bool on_body = (X.head<2>() - tp.position_m.head<2>()).norm() <= 0.35 && X.z() >= -0.05 && X.z() <= 2.0;
          cause = on_body ? kNearestPoint : kTriangulation;
          if (cause == kNearestPoint) {
            bool seen = false;
            for (std::size_t c = 0; c < 2 && !seen; ++c)
              seen = sim.rig()
                         .cameras[c]
                         .model.project(truth.T_robot_camera_true[c].inverse() * tp.nearest_point_m)
                         .has_value();
            if (!seen) cause = kNearestPointUnseen;
          }
        }
      }
      const double lower = best != nullptr ? best->distance.lower_m : any_lower;
      if (std::isfinite(lower) && lower - d > max_over) {
        max_over = lower - d;
        max_over_truth = d;
        max_over_frame = f;
        max_over_cause = cause;
      }
      if (best == nullptr) {
        cause_err[kNoTrack].push_back(std::numeric_limits<double>::quiet_NaN());
        continue;
      }
      if (std::abs(best->distance.nominal_m - d) > std::max(0.10, 0.05 * d))
        cause_err[cause].push_back(best->distance.nominal_m - d);
      ++located;
      if (best->input.cameras < 2) ++single;
      const double e = std::abs(best->distance.nominal_m - d);
      abs_err.push_back(e);
      rel_err.push_back(e / d);
      const bool ok = e <= std::max(0.10, 0.05 * d);
      if (ok) ++within;
      const auto src = static_cast<std::size_t>(best->nominal_source);
      if (src < kSources) {
        source_err[src].push_back(best->distance.nominal_m - d);
        if (ok) ++source_within[src];
      }
      if (best->nominal_source != safety::NominalSource::kPrior) {
        ++located_no_prior;
        if (ok) ++within_no_prior;
      }
      if (best->input.cameras == 2) {
        abs_err_stereo.push_back(e);
        if (ok) ++within_stereo;
      }
    }
  }
  const auto share = [](std::uint64_t a, std::uint64_t b) {
    return b == 0 ? 0.0 : static_cast<double>(a) / static_cast<double>(b);
  };
  const double within_share = share(within, located);
  if (o.json) {
    JsonWriter j;
    j.field("scenario", spec->name).field("file", o.scenario).field("frames", end - o.first_frame);
    j.field("error_uses", "nominal").field("overestimate_uses", "lower_bound");
    j.field("instances", instances).field("located", located);
    j.field("abs_error_m_p50", quantile(abs_err, 0.5)).field("abs_error_m_p95", quantile(abs_err, 0.95));
    j.field("rel_error_p95", quantile(rel_err, 0.95));
    j.field("within_target_share", within_share);
    j.field("within_target_share_without_prior", share(within_no_prior, located_no_prior));
    j.field("reference", !o.no_reference).field("nominal_prior", o.nominal_prior);
    j.field("stereo_abs_error_m_p95", quantile(abs_err_stereo, 0.95));
    j.field("stereo_within_target_share", share(within_stereo, abs_err_stereo.size()));
    j.field("max_overestimate_m", std::isfinite(max_over) ? max_over : 0.0);
    j.field("max_overestimate_truth_m", max_over_truth).field("max_overestimate_frame", max_over_frame);
    j.field("near_instances", near_instances);
    j.field("max_overestimate_near_m", std::isfinite(max_over_near) ? max_over_near : 0.0);
    j.field("max_overestimate_near_frame", max_over_near_frame).field("near_overestimates_over_0_15_m", near_over);
    j.field("unmatched_share", share(single, located));
    j.field("visible_instances", visible).field("located_share", share(visible_located, visible));
    j.field("evidence_invalid_frames", evidence_invalid);
    j.field("ms_per_pair_median", times.median()).field("ms_per_pair_p99", times.p99());
    j.field("errors", errors);
    if (errors > 0) j.field("first_error", first_error);
    j.field("max_overestimate_cause", max_over_cause < kCauses ? kCauseName[max_over_cause] : "none");
    for (std::size_t c = 0; c < kCauses; ++c) {
      std::vector<double> e;
      for (double x : cause_err[c])
        if (std::isfinite(x)) e.push_back(x);
      const std::string key = std::string("budget_") + kCauseName[c];
      j.field(key + "_n", static_cast<std::uint64_t>(cause_err[c].size()));
      j.field(key + "_share", share(cause_err[c].size(), instances));
      j.field(key + "_median_m", quantile(e, 0.5));
    }
    for (std::size_t k = 0; k < kSources; ++k) {
      const std::string key = std::string("nominal_") + safety::to_string(static_cast<safety::NominalSource>(k));
      j.field(key + "_n", static_cast<std::uint64_t>(source_err[k].size()));
      j.field(key + "_within_share", share(source_within[k], source_err[k].size()));
      j.field(key + "_median_error_m", quantile(source_err[k], 0.5));
    }
    std::cout << j.str() << "\n";
  } else {
    std::printf("scenario %s: %lld frames, %llu instances in 0.5-5 m, %llu located\n", spec->name.c_str(),
                static_cast<long long>(end - o.first_frame), static_cast<unsigned long long>(instances),
                static_cast<unsigned long long>(located));
    std::printf("  |nominal-truth| p50 %.3f m p95 %.3f m, rel p95 %.3f, within max(0.10 m, 5%%) %.4f\n",
                quantile(abs_err, 0.5), quantile(abs_err, 0.95), quantile(rel_err, 0.95), within_share);
    std::printf("  stereo only: |nominal-truth| p95 %.3f m, within target %.4f of %zu\n",
                quantile(abs_err_stereo, 0.95), share(within_stereo, abs_err_stereo.size()), abs_err_stereo.size());
    std::printf("  max overestimate (lower bound - truth) %.3f m (truth %.3f m, frame %lld), unmatched %.4f\n",
                std::isfinite(max_over) ? max_over : 0.0, max_over_truth, static_cast<long long>(max_over_frame),
                share(single, located));
    std::printf(
        "  located %.4f of %llu visible instances, evidence invalid in %llu frames, %.2f ms/pair median "
        "%.2f p99, errors %llu\n",
        share(visible_located, visible), static_cast<unsigned long long>(visible),
        static_cast<unsigned long long>(evidence_invalid), times.median(), times.p99(),
        static_cast<unsigned long long>(errors));
    std::printf("  outside target by cause (share of %llu instances):", static_cast<unsigned long long>(instances));
    for (std::size_t c = 0; c < kCauses; ++c)
      std::printf(" %s %.3f", kCauseName[c], share(cause_err[c].size(), instances));
    std::printf("; max overestimate from %s\n", max_over_cause < kCauses ? kCauseName[max_over_cause] : "none");
  }
  return errors > 0 ? 1 : 0;
}

}  // namespace

void register_distance(CLI::App& app, int& exit_code) {
  auto opts = std::make_shared<DistanceOptions>();
  CLI::App* cmd = app.add_subcommand("distance", "person chain distance against the simulator's truth");
  cmd->add_option("--scenario", opts->scenario, "simulator scenario TOML")->required()->check(CLI::ExistingFile);
  cmd->add_flag("--json", opts->json, "print one JSON object");
  cmd->add_option("--max-frames", opts->max_frames, "stop after this many frames");
  cmd->add_option("--first-frame", opts->first_frame, "start at this frame")->check(CLI::NonNegativeNumber);
  cmd->add_option("--warmup", opts->warmup_s, "seconds before located_share counts")->check(CLI::NonNegativeNumber);
  cmd->add_option("--dump-frame", opts->dump_frame, "write /tmp/chain_{dump,raw,rawfg,final}_<cam>.png of this frame");
  cmd->add_flag("--trace", opts->trace, "per-frame estimates on stderr");
  cmd->add_flag("--no-reference", opts->no_reference, "no commissioning reference (the models start from frame 0)");
  cmd->add_option("--reference-frames", opts->reference_frames, "empty-room frames recorded into the reference")
      ->check(CLI::Range(2, 600));
  cmd->add_flag("--top-point-axis", opts->top_point_axis,
                "experiment: stereo nominal's body axis at the top points' triangulated point, not from the blobs' "
                "bearings (ChainConfig::nominal_from_bearings off)");
  cmd->add_flag("--nominal-prior", opts->nominal_prior,
                "one-camera nominal of never-fixed tracks from the anthropometric prior height (off in the product)");
  add_second_mode_option(cmd, opts->second_mode);
  cmd->add_flag("--carve", opts->carve,
                "cut one-camera regions by the other camera's negative evidence (off in the product)");
  cmd->callback([opts, &exit_code] { exit_code = run_distance(*opts); });
}

}  // namespace safetyd::eval

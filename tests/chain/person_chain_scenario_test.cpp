// PersonChain on a short simulated scenario (tests/chain/data/chain_approach.toml), against the simulator's exact
// person-robot distance (its body capsules against the rendered robot). The chain gets only the images, the
// calibration the simulator reports and the arm's joint angles.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <string>

#include "config/scenario_loader.hpp"
#include "safety/person_chain.hpp"
#include "sim/simulator.hpp"
#include "tools/safety-eval/chain_eval.hpp"
#include "tools/safety-eval/sim_reference.hpp"

namespace safetyd::safety {
namespace {

// A scenario's simulator and a chain built from its calibration, with the commissioning reference the installer
// records (60 empty-room frames, as safety-eval distance records it) when `reference` is set.
struct ScenarioRun {
  std::unique_ptr<sim::Simulator> sim;
  std::unique_ptr<PersonChain> chain;
  std::array<sim::RenderedCamera, 2> out;
  sim::FrameTruth truth;
};

void open_run(const std::string& file, bool reference, ScenarioRun& run) {
  auto spec = config::load_scenario(file);
  ASSERT_TRUE(spec) << spec.error().to_string();
  auto simr = sim::Simulator::create(*spec);
  ASSERT_TRUE(simr);
  run.sim = std::make_unique<sim::Simulator>(std::move(simr).value());
  const ChainConfig cfg = eval::chain_config_for(*spec);
  auto chainr = PersonChain::create(run.sim->rig(), cfg);
  ASSERT_TRUE(chainr);
  run.chain = std::make_unique<PersonChain>(std::move(chainr).value());
  if (reference) {
    auto ref = eval::record_sim_reference(*spec, cfg, 60);
    ASSERT_TRUE(ref) << ref.error();
    ASSERT_TRUE(eval::apply_reference(*run.chain, *ref));
  }
  run.sim->allocate(run.out, run.truth);
}

// Renders frame f and runs the chain on it.
::testing::AssertionResult step(ScenarioRun& run, std::int64_t f) {
  run.sim->render(f, run.out, run.truth);
  if (!run.chain->process(run.out[0].image, run.truth.timestamp, run.out[1].image, run.truth.timestamp,
                          run.truth.joint_rad))
    return ::testing::AssertionFailure() << "chain failed at frame " << f;
  return ::testing::AssertionSuccess();
}

// Issue 4's target for one instance: |nominal - exact distance| <= max(0.10 m, 5 % of the distance).
bool within_target(double nominal_m, double d) { return std::abs(nominal_m - d) <= std::max(0.10, 0.05 * d); }

// The chain's estimate associated with true person k (0-based) that the monitor acts on: the lowest lower bound
// among those whose pixels lie on that person (as safety-eval distance scores it); null when there is none.
const PersonEstimate* best_for(const ChainResult& r, const std::array<sim::RenderedCamera, 2>& out, std::size_t k) {
  const PersonEstimate* best = nullptr;
  for (const auto& p : r.persons)
    if (eval::true_person_of(p, out) == static_cast<int>(k + 1) &&
        (best == nullptr || p.distance.lower_m < best->distance.lower_m))
      best = &p;
  return best;
}

TEST(PersonChainScenario, LowerBoundNeverAboveTruthAndThePersonIsLocated) {
  ScenarioRun run;
  ASSERT_NO_FATAL_FAILURE(
      open_run(std::string(SAFETYD_SOURCE_DIR) + "/tests/chain/data/chain_approach.toml", false, run));
  auto& [sim_ptr, chain, out, truth] = run;
  sim::Simulator& sim = *sim_ptr;
  const double warmup_s = 1.0;  // the person enters at 0.5 s; tracks are confirmed within a few frames
  int visible = 0, located = 0, tracked = 0, stereo = 0;
  for (std::int64_t f = 0; f < sim.frame_count(); ++f) {
    ASSERT_TRUE(step(run, f));
    const ChainResult& r = chain->result();
    for (std::size_t k = 0; k < truth.people.size(); ++k) {
      const sim::PersonTruth& tp = truth.people[k];
      const PersonEstimate* best = best_for(r, out, k);
      if (best != nullptr) {
        ++tracked;
        if (best->input.cameras == 2) ++stereo;
        EXPECT_LE(best->distance.lower_m, tp.min_distance_m + 0.15)
            << "frame " << f << " truth " << tp.min_distance_m << " cameras " << int{best->input.cameras};
      }
      const bool is_visible = std::max(tp.visible_pixels[0], tp.visible_pixels[1]) >= 200;
      if (truth.timestamp.seconds() >= warmup_s && is_visible) {
        ++visible;
        if (best != nullptr) ++located;
      }
    }
  }
  ASSERT_GT(visible, 30);
  EXPECT_GE(located, static_cast<int>(std::ceil(0.99 * visible))) << located << " of " << visible;
  EXPECT_GT(stereo, tracked / 2);
}

// The commissioning reference (the room recorded empty, as the installer does) lets the chain find a person who
// stands still near the robot from the very first frame: without it, frame differencing cannot see them and the
// model would learn them. Truth: the simulator's person pixels and exact distances.
TEST(PersonChainScenario, PersonPresentFromTheFirstFrameIsFoundWithTheReference) {
  ScenarioRun run;
  ASSERT_NO_FATAL_FAILURE(
      open_run(std::string(SAFETYD_SOURCE_DIR) + "/config/scenarios/present_at_start.toml", true, run));
  auto& [sim_ptr, chain, out, truth] = run;
  int frames = 0, located = 0;
  // The person stands still at the first waypoint for 12 s; 3 s are enough to show they are never lost.
  for (std::int64_t f = 0; f < 90; ++f) {
    ASSERT_TRUE(step(run, f));
    ASSERT_EQ(truth.people.size(), 1u);
    if (f < 2) continue;  // a track is confirmed on its second detection
    ++frames;
    const PersonEstimate* best = best_for(chain->result(), out, 0);
    if (best == nullptr) continue;
    ++located;
    EXPECT_LE(best->distance.lower_m, truth.people[0].min_distance_m + 0.15) << "frame " << f;
  }
  EXPECT_GE(located, static_cast<int>(std::ceil(0.99 * frames))) << located << " of " << frames;
}

// While a person stands within 1 m of the robot (the truth moves < 5 mm between frames), the lowest lower bound the
// chain reports (what the monitor acts on) never exceeds the truth by more than 0.15 m, and someone is reported.
void expect_standing_lower_bound(const std::string& name) {
  ScenarioRun run;
  ASSERT_NO_FATAL_FAILURE(open_run(std::string(SAFETYD_SOURCE_DIR) + "/tests/chain/data/" + name, true, run));
  auto& [sim_ptr, chain, out, truth] = run;
  sim::Simulator& sim = *sim_ptr;
  Eigen::Vector3d last(0, 0, 0);
  bool have_last = false;
  int standing = 0, located = 0;
  double worst = -1.0;
  for (std::int64_t f = 0; f < sim.frame_count(); ++f) {
    ASSERT_TRUE(step(run, f));
    if (truth.people.empty()) {
      have_last = false;
      continue;
    }
    const sim::PersonTruth& tp = truth.people[0];
    const bool still = have_last && (tp.position_m - last).norm() < 0.005;
    last = tp.position_m;
    have_last = true;
    if (!still || tp.min_distance_m > 1.0) continue;
    ++standing;
    double lower = std::numeric_limits<double>::infinity();  // what the monitor acts on: every person reported
    for (const auto& p : chain->result().persons) lower = std::min(lower, p.distance.lower_m);
    if (!std::isfinite(lower)) continue;
    ++located;
    worst = std::max(worst, lower - tp.min_distance_m);
    EXPECT_LE(lower, tp.min_distance_m + 0.15) << "frame " << f << " truth " << tp.min_distance_m;
  }
  ASSERT_GT(standing, 60);
  EXPECT_EQ(located, standing);
  ::testing::Test::RecordProperty("worst_overestimate_m", std::to_string(worst));
}

// A person who stands 0.3 m from the arm, partly behind its lower links in both cameras (tests/chain/data/
// chain_at_arm.toml): each camera's blob ends where the arm starts, the two top pixels are different body points and
// their rays meet far behind the person. The pair's region is then no bound; the chain adds both cameras' one-camera
// bounds (session 15: before, the lower bound was up to 1.49 m above the truth for 26 frames). Checked while the
// person stands (the truth moves < 5 mm between frames); a running stride is checked by the test below.
TEST(PersonChainScenario, APersonPartlyBehindTheArmKeepsALowerBoundAtTheTruth) {
  expect_standing_lower_bound("chain_at_arm.toml");
}

// The same stand reached at walking speed (tests/chain/data/chain_beside_arm.toml): pixels beside the arm's shoulder
// that the commissioning reference does not know (the arm covered them while it was recorded) were learnt from
// their first sight, with the person's head in them, so camera 0's blob lost the head top and the pair of tops
// triangulated 2.2-2.65 m up (lower bound up to 0.75 m above the truth, session 15). Now such pixels take no first
// sight beside a tracked person, and a top next to pixels the model never saw is treated as a top at the arm.
TEST(PersonChainScenario, APersonBesideTheArmWherePixelsWereNeverSeenKeepsALowerBoundAtTheTruth) {
  expect_standing_lower_bound("chain_beside_arm.toml");
}

// A person running at 2.0 m/s up to the base and off again (tests/chain/data/chain_run.toml). Running, the front foot
// of a stride is up to 0.6 m ahead of the body (the simulator swings the leg 0.55 rad about the hip), below both
// cameras' horizons, so no pixel of it is measured; the lower bound covers it through ChainConfig::stride_reach_m.
// Checked in every frame someone is reported: the lowest lower bound (what the monitor acts on) never exceeds the
// simulator's exact distance, feet included (session 16: without the stride sphere it did by up to 0.157 m).
TEST(PersonChainScenario, ARunningPersonsLowerBoundCoversTheFrontFoot) {
  ScenarioRun run;
  ASSERT_NO_FATAL_FAILURE(open_run(std::string(SAFETYD_SOURCE_DIR) + "/tests/chain/data/chain_run.toml", true, run));
  auto& [sim_ptr, chain, out, truth] = run;
  sim::Simulator& sim = *sim_ptr;
  int running = 0, reported = 0;
  double worst = -std::numeric_limits<double>::infinity();
  for (std::int64_t f = 0; f < sim.frame_count(); ++f) {
    ASSERT_TRUE(step(run, f));
    if (truth.people.empty()) continue;
    const sim::PersonTruth& tp = truth.people[0];
    if (std::max(tp.visible_pixels[0], tp.visible_pixels[1]) < 200) continue;
    ++running;
    double lower = std::numeric_limits<double>::infinity();
    for (const auto& p : chain->result().persons) lower = std::min(lower, p.distance.lower_m);
    if (!std::isfinite(lower)) continue;
    ++reported;
    worst = std::max(worst, lower - tp.min_distance_m);
    EXPECT_LE(lower, tp.min_distance_m) << "frame " << f << " truth " << tp.min_distance_m;
  }
  ASSERT_GT(running, 60);
  EXPECT_GE(reported, running - 3);  // a track is confirmed on its second detection
  ::testing::Test::RecordProperty("worst_overestimate_m", std::to_string(worst));
}

// A person standing about 3.6 m from the robot (tests/chain/data/chain_stand_far.toml), off the baseline's
// direction: one pixel of disparity there moves the top points' triangulated depth by about 0.2 m, more than issue
// 4's tolerance of max(0.10 m, 5 %). The stereo nominal's body axis comes from the two blobs' bearings
// (ChainConfig::nominal_from_bearings), and the target holds: at least 95 % of the located instances
// within 0.5-5 m have |nominal - exact distance| within the tolerance (session 17: with the top points' axis,
// 0.775 of them; with the bearings, all).
TEST(PersonChainScenario, AFarStandingPersonsNominalIsWithinTheTarget) {
  ScenarioRun run;
  ASSERT_NO_FATAL_FAILURE(
      open_run(std::string(SAFETYD_SOURCE_DIR) + "/tests/chain/data/chain_stand_far.toml", true, run));
  auto& [sim_ptr, chain, out, truth] = run;
  sim::Simulator& sim = *sim_ptr;
  int scored = 0, located = 0, within = 0;
  for (std::int64_t f = 0; f < sim.frame_count(); ++f) {
    ASSERT_TRUE(step(run, f));
    if (truth.people.empty()) continue;
    const double d = truth.people[0].min_distance_m;
    if (!(d >= 0.5 && d <= 5.0)) continue;
    ++scored;
    const PersonEstimate* best = best_for(chain->result(), out, 0);
    if (best == nullptr) continue;
    ++located;
    EXPECT_LE(best->distance.lower_m, d) << "frame " << f;
    if (within_target(best->distance.nominal_m, d)) ++within;
  }
  ASSERT_GT(scored, 60);
  EXPECT_GE(located, scored - 3);  // a track is confirmed on its second detection
  EXPECT_GE(within, static_cast<int>(std::ceil(0.95 * located))) << within << " of " << located;
}

// A person stands about 1.6 m from the robot in view of both cameras (tests/chain/data/chain_cover_stand.toml: the
// track's stereo fixes learn its head top's height), then camera 0 is covered at 3.0 s and the person walks slowly
// to about 1.1 m and stands. While camera 0's track is held (its pixel carried) and then lost, the nominal comes
// from camera 1's live top pixel at the learnt height (NominalSource::kFixedHeight), which follows the person; the
// last stereo point would not (session 18: with it as the held pair's nominal, 52 of these 75 instances were within
// issue 4's tolerance max(0.10 m, 5 %), about +0.3 m while walking; with the live camera's ray, 70). The lower bound
// stays at or below the simulator's exact distance throughout.
TEST(PersonChainScenario, AfterOneCameraIsCoveredTheNominalFollowsTheOtherCamerasRay) {
  ScenarioRun run;
  ASSERT_NO_FATAL_FAILURE(
      open_run(std::string(SAFETYD_SOURCE_DIR) + "/tests/chain/data/chain_cover_stand.toml", true, run));
  auto& [sim_ptr, chain, out, truth] = run;
  sim::Simulator& sim = *sim_ptr;
  const double cover_s = 3.0;  // the scene's camera_fault start
  int scored = 0, located = 0, within = 0, last_fix = 0;
  for (std::int64_t f = 0; f < sim.frame_count(); ++f) {
    ASSERT_TRUE(step(run, f));
    if (truth.people.empty()) continue;
    const double d = truth.people[0].min_distance_m;
    const PersonEstimate* best = best_for(chain->result(), out, 0);
    if (best != nullptr) {
      EXPECT_LE(best->distance.lower_m, d) << "frame " << f;
    }
    if (truth.timestamp.seconds() < cover_s || !(d >= 0.5 && d <= 5.0)) continue;
    ++scored;
    if (best == nullptr) continue;
    ++located;
    if (best->nominal_source == NominalSource::kLastFix) ++last_fix;
    if (within_target(best->distance.nominal_m, d)) ++within;
  }
  ASSERT_GT(scored, 60);
  EXPECT_EQ(located, scored);
  EXPECT_EQ(last_fix, 0);
  EXPECT_GE(within, static_cast<int>(std::ceil(0.90 * located))) << within << " of " << located;
}

}  // namespace
}  // namespace safetyd::safety

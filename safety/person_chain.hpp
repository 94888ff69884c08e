// The whole perception chain for one stereo pair, shared by the daemon and every evaluation tool (so the evaluation
// measures exactly what runs on the robot):
//
//   joint angles -> RobotModel pose -> robot self-mask per camera
//   frame 0, frame 1 -> image health -> PerceptionPipeline per camera (background, blobs, patterns, tracks)
//   tracks of both cameras -> match_stereo (features + fisheye epipolar constraint, nearer-wins on ambiguity)
//   matched: triangulate the body point nearest the robot -> PositionInterval
//   unmatched: single_camera_interval along the ray (never guesses far), narrowed by the track's last stereo region
//   every person's regions -> min_distance to the robot -> safety::PersonInput
//
// The result fills the chain's part of MonitorInputs (fill_monitor_inputs); the daemon adds the arm, resets and
// checksums. Created once with every buffer; process() does not allocate in steady state. Pure computation: times
// are parameters, nothing reads a clock, a file or a device.
#pragma once

#include <array>
#include <cstdint>
#include <optional>

#include <opencv2/core.hpp>

#include "core/clock.hpp"
#include "core/expected.hpp"
#include "core/fixed_vector.hpp"
#include "safety/distance.hpp"
#include "safety/monitor_inputs.hpp"
#include "safety/robot_model.hpp"
#include "safety/robot_model_mask.hpp"
#include "safety/zones.hpp"
#include "vision/camera_rig.hpp"
#include "vision/image_health.hpp"
#include "vision/perception.hpp"
#include "vision/stereo_geometry.hpp"
#include "vision/stereo_matcher.hpp"

namespace safetyd::safety {

struct ChainConfig {
  vision::PerceptionParams perception;  // both cameras
  vision::MatchParams match;
  vision::WorkspaceLimits workspace;
  vision::PixelNoise pixel_noise;  // detection + calibration error bound of a body point
  RobotGeometry robot;
  RobotMaskParams robot_mask;
  vision::ImageHealthParams health;
  double max_person_speed_mps = 2.0;  // ISO 13855 K: growth of a track's prior region per second
  bool use_robot_mask = true;
  // Also mask the arm at the previous pair's pose (the background the arm uncovered since the last frame changes
  // too). Costs a second render per camera; a person right next to the arm has more of its blob inside the mask.
  bool mask_previous_pose = true;
  // Body extent around the located body point (the silhouette's extreme toward the robot, the head top's near
  // side): the body hangs below it to the floor within this radius of its vertical. Conservative value: toes reach
  // 0.192 m, the torso 0.195 m sideways from the body axis of a 1.75 m person (sim/person_model.hpp).
  double body_radius_m = 0.22;
  // Radius of a typical body (torso front 0.12 m, side 0.195 m, toes 0.192 m) for the nominal estimate only, where
  // no stature is known (a top-point axis, a last fix); with one, nominal_radius_per_stature applies.
  double body_nominal_radius_m = 0.15;
  // Reach of a foot from the body's vertical at floor level during a stride: the lower bound also covers a sphere
  // of this radius (plus the column's own uncertainty) centred on the floor under every column. A leg swings about
  // the hip, so the foot is farthest out at the floor and the reach shrinks with height (the sphere is zero wide at
  // its radius above the floor). The feet are below both lenses' horizons for anyone farther than a few metres, so
  // no measurement bounds them: without this a running stride's front foot (hip height 0.9 m, swing 0.5 rad, toes
  // 0.19 m ahead of the ankle: 0.62 m) lay 0.4 m outside body_radius_m (docs/safety.md). Must be >= body_radius_m.
  double stride_reach_m = 0.65;
  // One-camera bound: the located point (the top of a person's silhouette) is at least this high above the floor
  // (a standing or crouching adult; below it only a person lying down), so the ray stretch starts there.
  double min_top_height_m = 0.8;
  // Held, merged or coasting tracks (no blob this frame): the pixel bound is multiplied by this.
  double coast_bound_factor = 2.0;
  // One-camera regions are cut to the stretch the other camera could not see without detecting someone
  // (vision::carve_by_other_view), when that camera's detection is valid and its image healthy. Off: it trusts the
  // other camera's *absence* of a detection, so a person that camera misses could be carved away and the lower
  // bound raised; a bound must not depend on detection recall. Kept for evaluation (docs/performance.md).
  bool carve_single_camera = false;
  // Stereo nominal from the blob's pixels put on the body around the triangulated axis (nearest_body_distance)
  // instead of the head top's column minus body_nominal_radius_m. Nominal only; the bound is unchanged.
  bool nominal_from_blob = true;
  // Stereo nominal's body axis from the two blobs' bearings instead of the top pixels' triangulated point (nominal
  // only). Seen from an upward camera every point of a vertical line has the same bearing, so each blob's mean
  // bearing (over all its pixels) points at the body's axis from that camera, and the two bearings meet at it
  // (vision::intersect_bearings). It averages thousands of pixels, where the top point rests on the few at the head
  // top, which the two cameras segment differently (session 17: 0.2-0.3 m of depth error at 4.5 m from a pixel's
  // worth). Used only where it lies inside the top points' stereo region, so a blob cut by the arm or merged with
  // something in one view (its bearing off the body) falls back to the top point.
  bool nominal_from_bearings = true;
  // With the axis from the bearings, the nominal body radius is this fraction of the stature measured at the axis
  // (the top pixels' rays at the axis's distance). Drillis-Contini proportions (Winter, Biomechanics and Motor
  // Control of Human Movement, fig. 4.1): half the shoulder breadth 0.130 H, half the hip breadth 0.096 H, the toes
  // about 0.114 H ahead of the ankle (three quarters of the foot length 0.152 H); their mean, the typical reach of
  // a body toward a direction, is 0.113 H. Clamped to body_radius_m. The one-camera nominal at a track's learnt
  // height (NominalSource::kFixedHeight) uses it with that height.
  double nominal_radius_per_stature = 0.113;
  // One-camera NOMINAL of a track that never had a stereo fix: the ray of its top pixel is taken at this height
  // (the near side of the head top of a standing adult). ISO 3411 (via KAN's anthropometry guide, DIN 33402-2
  // based) gives a medium stature of 1.73 m with shoes (small 1.55 m, large 1.905 m); the head top's near side,
  // which the extreme pixel is, lies about 0.02 m lower for a 0.105 m head seen from 0.8-3 m (tangent geometry).
  // (ISO 3411's table as quoted by koerpermass.kan-praxis.de; DIN 33402-2's medians: women ~0.125 m below men.)
  // Nominal only: the bound never uses it. Flagged NominalSource::kPrior, since a person of other stature (or a
  // fragment's top) puts it off by (h - prior) / tan(elevation).
  double prior_top_height_m = 1.71;
  // Off: a never-fixed track's nominal is the near end (the lower bound). Measured (docs/performance.md, session
  // 7): the never-fixed one-camera blobs of the bundled scenes are mostly fragments whose top pixel is not the head
  // top (e.g. a person in a doorway whose head the background model has not segmented), so the prior put the
  // nominal far beyond the truth (walk_in_stop median +0.71 m): it guesses far, which the issue forbids. Kept for
  // evaluation (`safety-eval distance --nominal-prior`).
  bool nominal_prior = false;

  [[nodiscard]] bool valid() const noexcept;
};

enum class ChainErrc : std::uint8_t {
  kBadConfig,
  kBadCalibration,  // a camera model that fails validation, or the robot inside a camera
  kBadFrame,        // wrong size or type (the frame is refused, nothing is learnt from it)
  kBadJoints,       // joint angles not finite or outside the plausibility limits
  kTimeNotIncreasing,
  kPerception,      // a PerceptionError (see perception_error())
  kTooManyPersons,  // more people than kMaxPersons / kMaxStereoCandidates
};
[[nodiscard]] const char* to_string(ChainErrc e) noexcept;

// Where a person's nominal distance came from (PersonEstimate::nominal_source). Only the nominal: the lower bound,
// the one value the monitor decides on (PersonInput::distance_lo_m), is the region's bound in every case.
enum class NominalSource : std::uint8_t {
  kStereo,       // both cameras' measured pixels triangulated this pair
  kFixedHeight,  // one camera: the ray at the height this track's own stereo fixes measured (median of the last ones)
  kLastFix,      // the track's last stereo point (held pixels, or a one-camera track whose fixes gave no height)
  kPrior,        // one camera, never fixed: the ray at ChainConfig::prior_top_height_m (anthropometric prior)
  kNearEnd,      // no better estimate: the region's nearest point (the lower bound)
};
[[nodiscard]] const char* to_string(NominalSource s) noexcept;

// How one person was located in this pair.
struct PersonEstimate {
  PersonInput input;                          // what the monitor gets
  DistanceInterval distance;                  // with the nearest robot part and the closest points
  std::array<std::int32_t, 2> track{-1, -1};  // track id in each camera, -1 when not seen there
  bool ambiguous = false;                     // stereo match chosen by the nearer-wins rule
  std::array<Eigen::Vector2d, 2> px{Eigen::Vector2d(0, 0), Eigen::Vector2d(0, 0)};  // representative pixels
  std::array<bool, 2> held{false, false};  // px carried from an earlier frame (held, merged or coasting track)
  bool triangulated = false;               // a stereo point was found (point is valid)
  Eigen::Vector3d point{0, 0, 0};          // the triangulated body point, robot frame
  NominalSource nominal_source = NominalSource::kNearEnd;
  double nominal_height_m = 0.0;  // kFixedHeight / kPrior: the height the ray was taken at
};

struct ChainResult {
  MonoTime t{};                                    // capture time of the older frame of the pair
  bool evidence_valid = false;                     // both cameras perceived, every person located
  std::array<bool, 2> processed_ok{false, false};  // per camera: perception produced a result for this frame
  std::array<bool, 2> health_ok{false, false};
  std::array<vision::ImageHealth, 2> health{};
  std::array<vision::PerceptionStep, 2> perception{};
  FixedVector<PersonEstimate, kMaxPersons> persons;
  bool persons_overflow = false;
  std::uint32_t stereo_matched = 0;
  std::uint32_t single_camera = 0;
  bool background_rebuild = false;  // a camera's model is in phase 1 after a global change
  Duration rebuild_duration{};      // longest running rebuild
};

class PersonChain {
 public:
  [[nodiscard]] static Expected<PersonChain, ChainErrc> create(const vision::StereoRig& rig, const ChainConfig& cfg);

  // One stereo pair: BGR CV_8UC3 frames of each camera's size captured at t0 / t1, and the arm's joint angles
  // (S1..W2, radians) valid for that pair. On error the result is cleared (evidence_valid false): the caller stops.
  [[nodiscard]] Expected<void, ChainErrc> process(const cv::Mat& bgr0, MonoTime t0, const cv::Mat& bgr1, MonoTime t1,
                                                  const std::array<double, kArmJoints>& joints_rad);

  [[nodiscard]] const ChainResult& result() const noexcept { return result_; }
  [[nodiscard]] vision::PerceptionError perception_error() const noexcept { return last_perception_error_; }
  [[nodiscard]] const vision::PerceptionPipeline& perception(std::size_t camera) const noexcept;
  [[nodiscard]] const cv::Mat1b& robot_mask(std::size_t camera) const noexcept;
  [[nodiscard]] const RobotPose& robot_pose() const noexcept { return pose_; }
  [[nodiscard]] const vision::StereoRig& rig() const noexcept { return rig_; }
  [[nodiscard]] const ChainConfig& config() const noexcept { return cfg_; }

  // Forgets both background models and all tracks (after a camera fault): the next pair is a first pair again.
  void reset() noexcept;

  // Commissioning reference of camera `camera` (vision::PerceptionPipeline::set_reference): the empty workspace's
  // mean and sigma (CV_32FC3) and known mask; used from the next first frame (start-up and after reset()).
  [[nodiscard]] Expected<void, ChainErrc> set_reference(std::size_t camera, const cv::Mat& mean_bgr,
                                                        const cv::Mat& sigma_bgr, const cv::Mat1b& known);

 private:
  PersonChain(const vision::StereoRig& rig, const ChainConfig& cfg, RobotModel robot,
              std::array<RobotMaskRenderer, 2> masks, std::array<vision::PerceptionPipeline, 2> perception);

  vision::StereoRig rig_;
  ChainConfig cfg_;
  RobotModel robot_;
  RobotPose pose_{};
  std::array<RobotMaskRenderer, 2> mask_renderers_;
  std::array<cv::Mat1b, 2> masks_;
  std::array<vision::PerceptionPipeline, 2> perception_;
  ChainResult result_{};
  vision::PerceptionError last_perception_error_ = vision::PerceptionError::kBadParams;

  // Per camera and track: the last representative pixel (for held/coasting tracks) and the last stereo region
  // (prior for one-camera narrowing). Fixed capacity: one slot per possible track.
  struct TrackMemory {
    bool used = false;
    bool alive = false;
    std::uint32_t id = 0;
    bool has_px = false;
    Eigen::Vector2d px{0, 0};
    cv::Point2f centroid;
    bool has_prior = false;
    vision::PositionInterval prior;
    MonoTime prior_t{};
    // Heights of this track's last stereo points (measured pixels, unambiguous, a head's height): the one-camera
    // nominal takes the ray at their median. A ring of 8.
    std::array<float, 8> heights{};
    std::uint8_t height_n = 0;
    std::uint8_t height_next = 0;
  };
  // A stereo region's 48 columns plus both cameras' one-camera regions of 2 carved pieces x 16 columns each (a pair
  // whose top may be hidden by the arm), which covers one camera's (a pair with one carried pixel).
  static constexpr std::size_t kMaxRegions = 48 + 2 * 2 * 16;

  void clear_result() noexcept;
  [[nodiscard]] bool scan_extreme(std::size_t c, const cv::Rect& box, Eigen::Vector2d& out) const noexcept;
  [[nodiscard]] std::optional<cv::Rect> detected_blob_box(std::size_t c, std::size_t k) const noexcept;
  // Calls f(d) with the robot-frame ray direction of every second row's and column's foreground pixel of candidate
  // k's blob; false when it has no blob this frame (detected_blob_box).
  template <typename F>
  bool for_each_blob_ray(std::size_t c, std::size_t k, F&& f) const noexcept;
  [[nodiscard]] std::optional<double> nearest_body_distance(std::size_t c, std::size_t k, const Eigen::Vector3d& X,
                                                            double body_radius) const noexcept;
  // Mean horizontal bearing (unit, robot frame) of the rays of candidate k's blob pixels; none for a track without
  // a blob this frame.
  [[nodiscard]] std::optional<Eigen::Vector2d> blob_bearing(std::size_t c, std::size_t k) const noexcept;
  struct BodyAxis {
    Eigen::Vector3d point{0, 0, 0};  // on the body's vertical axis, at the stereo point's height
    double radius = 0.0;             // nominal body radius from the measured stature
  };
  // The body axis of a measured pair from its blobs' bearings (ChainConfig::nominal_from_bearings), when the
  // bearings meet inside the pair's stereo region.
  [[nodiscard]] std::optional<BodyAxis> bearing_axis(const vision::StereoMatch& m,
                                                     const vision::StereoPoint& sp) const noexcept;
  // A pair's nominal from its body axis (see the definition); false when none came out.
  [[nodiscard]] bool axis_nominal(const vision::StereoMatch& m, const vision::StereoPoint& sp, bool held,
                                  DistanceInterval& nominal, NominalSource& source) noexcept;
  // Nominal body radius of a person whose head top is at height h (ChainConfig::nominal_radius_per_stature).
  [[nodiscard]] double stature_radius(double h) const noexcept;
  [[nodiscard]] TrackMemory* memory_for(std::size_t c, std::uint32_t id, bool create) noexcept;
  void build_candidates(std::size_t c) noexcept;
  void column_regions(const vision::PositionInterval& r, double body_radius, std::size_t max_columns) noexcept;
  void add_region_bounds(Box3& box, bool& first) const noexcept;
  // The floor sphere of a column that covers a stride's foot (ChainConfig::stride_reach_m).
  [[nodiscard]] vision::PositionInterval stride_sphere(const vision::PositionInterval& column) const noexcept;
  [[nodiscard]] bool single_regions(std::size_t c, std::size_t k, MonoTime t, bool& far_clamped) noexcept;
  // Set by single_regions when the track has a stereo prior: the best single estimate (the ray point nearest the
  // prior's point). A nominal only; the bound is the region.
  bool have_single_nominal_ = false;
  DistanceInterval single_nominal_{};
  NominalSource single_nominal_source_ = NominalSource::kNearEnd;
  double single_nominal_height_ = 0.0;
  [[nodiscard]] bool at_blind(std::size_t c, const Eigen::Vector2d& px) const noexcept;
  void remember_height(std::size_t c, int id, double z) noexcept;
  void remember_prior(std::size_t c, int id, const vision::PositionInterval& region, MonoTime t) noexcept;
  bool emit_person(const std::array<std::int32_t, 2>& track, const std::array<int, 2>& px_index, std::uint8_t cameras,
                   bool ambiguous, const DistanceInterval* nominal_override, const Eigen::Vector3d* point,
                   NominalSource source, double nominal_height) noexcept;

  std::array<std::array<TrackMemory, vision::Tracker::kMaxTracks>, 2> memory_{};
  std::array<FixedVector<vision::MatchCandidate, vision::kMaxStereoCandidates>, 2> candidates_{};
  std::array<FixedVector<std::uint8_t, vision::kMaxStereoCandidates>, 2> candidate_track_{};
  // Per candidate: 1 when its pixel lies at the robot mask or at pixels the background model never saw, so the
  // body part above it may be hidden or undetectable (the top pixel is then not necessarily the same body point in
  // both cameras, nor a head).
  std::array<FixedVector<std::uint8_t, vision::kMaxStereoCandidates>, 2> candidate_at_blind_{};
  vision::MatchResult match_{};
  FixedVector<vision::PositionInterval, kMaxRegions> regions_{};
  bool overflow_ = false;
  bool unlocated_ = false;
  std::array<cv::Mat1b, 2> mask_scratch_;  // the previous pose's mask (the arm's sweep between two frames)
  // Per camera, built on first use in a pair: where a person could be without that camera reporting nobody
  // (foreground, track boxes, the robot, outside the image circle), and its integral image (one-camera carving).
  void build_explained(std::size_t c) noexcept;
  std::array<cv::Mat1b, 2> explained_;
  std::array<cv::Mat1b, 2> invalid_;  // outside the image circle (once, at create)
  std::array<cv::Mat1i, 2> explained_integral_;
  std::array<bool, 2> explained_ready_{false, false};
  std::array<bool, 2> view_usable_{false, false};  // detection valid, healthy, not rebuilding: negative evidence
  RobotPose prev_pose_{};
  bool have_prev_pose_ = false;
  std::array<bool, 2> have_time_{false, false};
  std::array<MonoTime, 2> last_t_{};
  std::array<bool, 2> rebuild_active_{false, false};
  std::array<MonoTime, 2> rebuild_since_{};
};

// Copies the chain's evidence into the monitor's inputs: cameras[i].processed_ok/health, evidence_valid,
// pair_captured_at, persons, persons_overflow, background_rebuild, rebuild_duration. Leaves every other field
// (sequence, captured_at, arm, reset, checksums, deadline, faults) to the caller.
void fill_monitor_inputs(const ChainResult& r, const std::array<MonoTime, 2>& captured_at, MonitorInputs& in) noexcept;

}  // namespace safetyd::safety

// The paper's two-phase adaptive background model (Martinez & del Pobil, section I), per camera.
//
//   Phase 1 "building": foreground = frame difference |i_t - i_{t-1}| > k_diff sigma. Pixels classified as
//     background feed the model, so the scene is protected from the second frame on while the model forms.
//   Phase 2 "detecting": per pixel and channel a running mean mu and variance sigma^2; foreground where
//     |i - mu| > k sigma in any channel (paper eq. 1), sigma floored. Selective update: only pixels the caller
//     marks as background (its final mask of the previous frame) update the model, so a person who stops is
//     not absorbed.
//   Frame level: when more than `global_change_fraction` of the valid pixels change at once (model test or
//     frame difference), the frame is a global illumination change: the model is rebuilt from this frame and
//     the model returns to phase 1. The caller keeps its tracks; the event is reported.
//
// One fused pass per frame does classification, frame difference, change counting, the model update and the
// copy of the frame for the next difference. The update touches one row in `update_row_stride` per frame with
// the learning rate of the elapsed time since that row's last update, so the time constants stay exact while
// the per-frame cost drops. No heap allocation after create().
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include <opencv2/core.hpp>

#include "core/clock.hpp"
#include "core/expected.hpp"

namespace safetyd::vision {

enum class BackgroundPhase : std::uint8_t { kBuilding = 1, kDetecting = 2 };

enum class BackgroundError : std::uint8_t {
  kBadParams,         // a parameter is out of its documented range
  kBadImageType,      // the frame is not CV_8UC3
  kBadImageSize,      // the frame size differs from the model's
  kBadMask,           // a mask is not CV_8UC1 of the model's size
  kTimeNotIncreasing  // frame timestamps must increase strictly
};

[[nodiscard]] const char* to_string(BackgroundError e) noexcept;

struct BackgroundParams {
  // Eq. (1) constant. Under the Gaussian assumption a background sample exceeds 3 sigma with p = 0.27 % per
  // channel (about 0.8 % per pixel over three channels); the opening removes such isolated false alarms.
  double k_sigma = 3.0;
  // Floor on sigma (grey levels): sensor noise and 8-bit quantisation never vanish; a pixel that was constant
  // while learning must not turn a one-level flicker into foreground.
  double sigma_floor = 2.0;
  // sigma of a freshly (re)initialised pixel before it has seen samples (MOG2's default variance is 15).
  double sigma_init = 4.0;
  // Cap on sigma: a pixel noisier than this carries no information anyway (and the 8-bit threshold saturates).
  double sigma_max = 40.0;
  // Frame difference threshold in units of k sigma: the difference of two independent samples has sqrt(2) sigma.
  double frame_diff_scale = 1.41421356;
  // Frame differencing compares with the frame this many frames back. A slow walker moves about one pixel per
  // frame; its one-pixel edge in a consecutive difference would not survive the 3x3 opening, a three-frame
  // baseline leaves three pixels. Costs memory only (a ring of frames).
  int frame_diff_lag = 3;
  // Variance update clips |i - mu| at this many k sigma, so one stray foreground sample cannot blow up sigma
  // while a real change of the distribution still widens it within a few updates.
  double variance_clip = 2.0;
  // Phase 1 length: the paper observes the scene "during several seconds".
  double build_duration_s = 2.0;
  // Phase 1 memory: short time constant, so the empty scene is learnt while people move through it.
  double build_time_constant_s = 0.5;
  // Per-pixel maturity: a pixel that has learnt this many background samples in phase 1 has a usable mean and
  // sigma (relative sigma error about 1/sqrt(2n)) and is classified by the model from then on, with the
  // phase-2 memory, instead of by frame differencing: a person who enters (or stands still) while the rest of
  // the image is still building is seen whole, not only at their moving edges. 8 updates are about 1 s with
  // update_row_stride 4 at 30 fps. 0 disables (every pixel waits for the end of phase 1).
  int mature_updates = 8;
  // Phase 2 memory: time constant of mean and variance (slow daylight changes are followed, people are not).
  double time_constant_s = 10.0;
  // Frame level: a global change when more than this share of the valid pixels change in one frame (paper: half).
  double global_change_fraction = 0.5;
  // The share is taken over the pixels the caller believes background (no_update == 0). When they are fewer
  // than this share of the valid pixels, all valid pixels are used instead.
  double min_background_share = 0.2;
  // Rebuild after a global change, when a commissioning reference is set: the model restarts from the reference
  // carried to the new light by one gain per channel (as at start-up), not from the changed frame alone. A
  // frame-built model must learn again what the reference knows: blinking screens, and the background behind
  // the arm, whose first uncovered samples are the arm's own edge (a trail of ghosts that, once tracked, is
  // protected from learning). Pixels that differ from the carried reference beyond k sigma and lie outside the
  // boxes the caller still tracks (light that is not a gain, e.g. daylight in a window) start unseen instead
  // (frame difference, learnt from their first steady sample); inside a tracked box the reference stays, so a person
  // standing there remains foreground. When more than this share of the reference's known pixels differ, it is not this
  // room's light: plain rebuild from the frame. 0 disables, the default: in the 1-hour soak (docs/reliability.md,
  // session 7, run 2) the arm ran 7x longer with it, but false tracks then accumulated after a frozen camera until the
  // track capacity overflowed (an unexplained fault); not yet understood, so it stays off. 0.5 is the tested value.
  double rebuild_reference_max_mismatch = 0.0;
  // Return after a global change: the model in use before a global change (if it was past phase 1) is kept, and
  // when a later global change brings a frame that this kept model explains again (at most
  // global_change_fraction of the pixels believed background differ from it: the paper's rule, applied to the
  // old model), the model returns to it instead of rebuilding: a covered lens uncovered, a light switched back.
  // A person who stood still through the change is then foreground at once, since the kept model never learnt
  // them (selective update); a rebuilt model would learn them in phase 1 unless their track survived the change
  // (session 10: the soak's crowd scene loses people after a cover this way). Costs a copy of the model's
  // statistics (27 bytes per pixel), allocated at creation; copied only at global changes.
  bool return_to_previous_model = true;
  // At a global change, only the pixels of a kept box within this many pixels of the caller's last foreground
  // (keep_pixels in process) are carried; the rest of the box is rebuilt from the frame like the scene around
  // it. One gain per channel is right for the light around a box but not across a large box (a lamp switched off
  // leaves the window side lit): carried background beside the person then stays foreground, and since a track's
  // box is never learnt, the person's blob keeps that halo until the light comes back (light_switch, session 14).
  // The margin covers the person's edge that the caller's morphology trims. -1: carry whole boxes.
  int keep_margin_px = 4;
  // ... and without a second global change: while a kept model exists, a slice of rows is tested against it per
  // frame (the same rule), so every this many frames the whole frame has been; when the kept model explains it,
  // the model returns to it at the next frame. A change that comes back gradually is no second global change:
  // a person who walked over the camera (more than half of the view changed, model rebuilt from their body) and
  // walked on, a cover slid off. The rebuilt model had learnt them; without the return their place stayed
  // foreground once they left (ghosts that, tracked, are protected from learning: session 13, the soak's false
  // tracks). Illumination that stayed changed is never explained by the kept model, so it stays rebuilt. 0
  // disables.
  int return_check_frames = 30;
  // Model rows updated per frame: 1 in update_row_stride (1 = every row every frame). Time constants are kept.
  int update_row_stride = 4;
  // The camera's nominal frame interval (1 / fps; 0 = unknown). When set, one update learns at most what it would
  // learn at this interval, however long ago the row group last learnt: a slow host (or a source whose frames
  // are stamped on arrival, or dropped frames) sees fewer samples per second, and exact time-based forgetting
  // would give each of them more weight, so a person who stands still would be absorbed in fewer frames than
  // the tracker needs to hold them (session 10: with perception time running 3x the scene's, person_frame_recall
  // 0.994 -> 0.916 in the soak's crowd scene). Learning only slows (the safe side: more foreground, more stops).
  double nominal_frame_interval_s = 0.0;
  // Blinking screens and other multi-modal pixels: a per-pixel counter that the caller raises by flicker_step
  // whenever the pixel's final (cleaned) classification changes (add_toggles) and that falls by 1 every 4th
  // update of its row (about 2 per second with the defaults at 30 fps). At flicker_dynamic or more (three
  // recent changes beyond the decay) the pixel learns even where the caller protects it softly (no_update
  // 1..254, its foreground), so the model widens to both states of a blinking screen. Sensor noise does not
  // reach the final mask, a person standing still does not toggle, and hard protection (255: people's tracks,
  // the robot) is never overridden. The cap bounds how long a pixel stays dynamic once it settles.
  int flicker_step = 16;
  int flicker_dynamic = 48;
  int flicker_cap = 96;
  // Second background mode per pixel (waving branches, a blinking screen): one Gaussian over two states widens
  // until a person of either state's colour falls inside k sigma. Instead, a learnable sample outside k sigma
  // of mode 1 feeds a second Gaussian, and a pixel inside k sigma of mode 2 is background once that mode has
  // evidence >= second_mode_background. Evidence counter per mode: + second_mode_step per matching learnable
  // update, - 1 every 4th update of the row, capped. When mode 2 has more evidence than mode 1 they swap. A
  // sample outside both modes seeds a new mode 2 in place of one without background evidence, else it updates
  // mode 1 as the one-mode model does (drift, a third state). Only learnable samples count, never the caller's
  // hard protection (people's tracks, the robot): a person standing still never becomes a mode.
  // A state seen in a share q of a pixel's updates gains step * q - 1/4 per update, so it becomes background only
  // when q > 1 / (4 step), and at the earliest after background / (step - 1/4) matching updates in a row: at step 2
  // q > 1/8 and 10 updates (1.3 s at 30 fps, stride 4), at step 8 q > 1/32 and 3 updates (0.4 s).
  // Step 8 learnt people in the soak's crowd scenes (sessions 8-10). Step 2 without the two gates below let a
  // person standing near the robot lose their nearest body part (session 11). Step 2 with the gates: Wallflower
  // F 0.976 against MOG2's 0.939 (one Gaussian: 0.894), bundled F >= 0.909 (step 1: two_crossing 0.891), the chain
  // tests pass; docs/performance.md "Second mode, gated (session 12)". 0 is the paper's one Gaussian.
  // safety-eval --second-mode-step sets it for experiments.
  int second_mode_step = 2;
  int second_mode_background = 16;
  int second_mode_cap = 64;
  // Mode 2 is used (learnt, and background) only while mode 1 was seen within the last second_mode_recent
  // updates of the pixel's row: a state that alternates with the first (branches, a screen), not one that
  // replaced it (a person standing there). Without it a standing person's missed pixels became a mode.
  int second_mode_recent = 8;
  // Mode 2 is a state of its own only when its mean lies beyond second_mode_separation * k (sigma1 + sigma2)
  // of mode 1's in some channel; closer samples update mode 1 as the one-Gaussian model does.
  double second_mode_separation = 0.7;
  // sigma of a freshly seeded mode 2: a state seen once has an unknown spread (moving leaves vary within one
  // state); seeded at sensor noise (sigma_init) its next samples miss it and it is re-seeded every update, never
  // gathering evidence. It narrows as it learns. Wallflower WavingTrees F at 8, 10, 12: 0.971, 0.970, 0.967
  // (docs/performance.md).
  double second_mode_sigma_init = 10.0;

  [[nodiscard]] bool valid() const noexcept;
};

struct BackgroundStep {
  BackgroundPhase phase = BackgroundPhase::kBuilding;  // phase used to classify this frame
  bool first_frame = false;             // model initialised from this frame; no detection is possible on it
  bool global_change = false;           // illumination change: model rebuilt from this frame, back to phase 1
  bool from_reference = false;          // first frame, classified against the commissioning reference
  bool reference_rejected = false;      // first frame: the reference did not match the scene (as a global change)
  bool rebuilt_from_reference = false;  // global change: the model restarted from the commissioning reference
  bool returned_to_previous = false;    // back to the model from before the last change (no rebuild): at a global
                                        // change, or (global_change false) after the sweep (return_check_frames)
  std::uint32_t valid_pixels = 0;
  std::uint32_t background_pixels = 0;  // valid pixels the caller believes background (no_update == 0)
  std::uint32_t changed_pixels = 0;     // of those, changed by the model test or the frame difference
  std::uint32_t foreground_pixels = 0;
  // Bounding box of the raw foreground (empty when none), for the later stages to work only there.
  cv::Rect foreground_box;
};

class BackgroundModel {
 public:
  static constexpr std::uint8_t kFirstSightProtect = 64;  // no_update value, see process()
  // valid_mask: 255 where the pixel is inside the image circle (vision/image_circle.hpp), 0 elsewhere;
  // pixels outside are never foreground and are not counted.
  [[nodiscard]] static Expected<BackgroundModel, BackgroundError> create(const BackgroundParams& params,
                                                                         const cv::Mat1b& valid_mask);

  // Classifies one BGR frame taken at `t` into raw_foreground (255 foreground, 0 background; CV_8UC1 of the
  // model's size, allocated once on first use) and updates the model. Pass the same raw_foreground every frame:
  // its previous content is the previous classification (for the flicker counters). no_update: CV_8UC1,
  // where the model must not learn this frame: 255 = hard (people's tracks, the robot), 1..254 = soft (the
  // caller's last foreground; yields to flicker) except kFirstSightProtect (background, but a pixel never seen
  // is not learnt from this frame: a person may stand in it); an empty Mat means "learn everywhere".
  //
  // hidden: CV_8UC1, nonzero where the robot hides the background in this frame (or empty). Pixels hidden when
  // the model is (re)initialised start "unseen": classified by frame difference, learnt from the first frame
  // that shows them, so the arm's start pose leaves no ghost.
  // keep: boxes the caller still tracks (people). If this frame is a global change, their statistics are
  // carried to the new light by the gain measured around them instead of being rebuilt from the frame.
  // keep_pixels: CV_8UC1 or empty; nonzero where the caller last saw its people (its last foreground). Inside
  // the keep boxes only pixels within keep_margin_px of it are carried (empty: the whole boxes).
  [[nodiscard]] Expected<BackgroundStep, BackgroundError> process(const cv::Mat& bgr, MonoTime t,
                                                                  const cv::Mat1b& no_update, cv::Mat1b& raw_foreground,
                                                                  const cv::Mat1b& hidden = cv::Mat1b(),
                                                                  std::span<const cv::Rect> keep = {},
                                                                  const cv::Mat1b& keep_pixels = cv::Mat1b());

  // Commissioning reference: the empty workspace (per-pixel mean and sigma, CV_32FC3 or 8-bit mean without
  // sigma; known: CV_8UC1, nonzero where the reference saw the background, e.g. not behind the arm). The next
  // frame is then classified against it at once (no blind first frame, people present at start-up are
  // found), after one global gain per channel carries it to the current light. If more than
  // global_change_fraction of the scene differs even so, the reference is dropped and the model built as usual.
  [[nodiscard]] Expected<void, BackgroundError> set_reference(const cv::Mat& mean_bgr, const cv::Mat& sigma_bgr,
                                                              const cv::Mat1b& known);

  // Forces a rebuild from the next frame on (e.g. after a camera fault cleared); a reference is used again.
  // A model kept for a return (return_to_previous_model) is forgotten too.
  void reset() noexcept {
    initialised_ = false;
    have_kept_ = false;
    restart_sweep();
  }

  [[nodiscard]] BackgroundPhase phase() const noexcept { return phase_; }
  [[nodiscard]] cv::Size size() const noexcept { return valid_.size(); }
  [[nodiscard]] const BackgroundParams& params() const noexcept { return p_; }
  // Rounded model mean (BGR) and the per-channel thresholds in use, for patterns, ghosts and tests.
  [[nodiscard]] const cv::Mat& mean_image() const noexcept { return mean8_; }
  [[nodiscard]] const cv::Mat& threshold_image() const noexcept { return thr8_; }
  [[nodiscard]] const cv::Mat1b& flicker_image() const noexcept { return flicker_; }
  // Floor of the flicker counters: flicker_dynamic where the commissioning reference saw the empty workspace
  // change beyond what one Gaussian of sigma <= sigma_max holds (a screen that blinked while it was recorded),
  // 0 elsewhere. Such a pixel's background is multi-modal by declaration (nobody was there), so it stays
  // dynamic for good instead of having to be re-learnt from toggles after every blink period.
  [[nodiscard]] const cv::Mat1b& flicker_floor_image() const noexcept { return flicker_floor_; }
  // Per-pixel state: 0 unseen (hidden at initialisation), 1 follows the phase, 2 valid statistics now.
  [[nodiscard]] const cv::Mat1b& state_image() const noexcept { return state_; }
  // Evidence counters of the first and second mode (second_mode_* parameters); mode 2's mean and variance.
  [[nodiscard]] const cv::Mat1b& mode1_evidence_image() const noexcept { return ev1_; }
  [[nodiscard]] const cv::Mat1b& mode2_evidence_image() const noexcept { return ev2_; }
  [[nodiscard]] float mode2_mean_at(int row, int col, int channel) const noexcept;
  [[nodiscard]] float mode2_variance_at(int row, int col, int channel) const noexcept;
  // Adds flicker_step to the counter of every pixel inside `box` whose state differs between the two masks
  // (nonzero = foreground): the caller's final masks of the previous and the current frame.
  void add_toggles(const cv::Mat1b& previous, const cv::Mat1b& current, const cv::Rect& box) noexcept;
  [[nodiscard]] float mean_at(int row, int col, int channel) const noexcept;
  [[nodiscard]] float variance_at(int row, int col, int channel) const noexcept;
  // Re-learns the listed pixels from `bgr` (mean = pixel, sigma = sigma_init), e.g. a ghost left by a removed
  // object. mask: CV_8UC1, nonzero = re-learn; only rows/cols inside `box` are visited.
  void relearn(const cv::Mat& bgr, const cv::Mat1b& mask, const cv::Rect& box) noexcept;

 private:
  BackgroundModel() = default;
  void initialise(const cv::Mat& bgr, MonoTime t, const cv::Mat1b& hidden, std::span<const cv::Rect> keep,
                  const cv::Mat1b& keep_pixels = cv::Mat1b()) noexcept;
  [[nodiscard]] bool start_from_reference(const cv::Mat& bgr, MonoTime t, const cv::Mat1b& hidden) noexcept;
  // After start_from_reference on a global change: pixels that differ from the carried reference (outside
  // `keep`, not hidden) start from `bgr`. False (model unchanged otherwise) when too many differ.
  [[nodiscard]] bool blend_reference_with_frame(const cv::Mat& bgr, const cv::Mat1b& hidden,
                                                std::span<const cv::Rect> keep) noexcept;
  void refresh_derived(std::size_t i) noexcept;
  // return_to_previous_model: keeps the current statistics; tells whether the kept ones explain `bgr`; returns
  // to them (phase 2, this frame's ring).
  void keep_model() noexcept;
  void restart_sweep() noexcept {
    sweep_row_ = 0;
    sweep_ = {};
    return_due_ = false;
  }
  // The counts of the kept model's test over rows [y0, y1) of one frame, added to `n`.
  struct KeptCounts {
    std::uint64_t bg_n = 0, bg_changed = 0, all_n = 0, all_changed = 0;
  };
  void count_kept(const cv::Mat& bgr, const cv::Mat1b& no_update, const cv::Mat1b& hidden, int y0, int y1,
                  KeptCounts& n) const noexcept;
  [[nodiscard]] bool kept_counts_explain(const KeptCounts& n) const noexcept;
  [[nodiscard]] bool kept_model_explains(const cv::Mat& bgr, const cv::Mat1b& no_update,
                                         const cv::Mat1b& hidden) const noexcept;
  void return_to_kept_model(const cv::Mat& bgr, MonoTime t) noexcept;

  BackgroundParams p_{};
  cv::Mat1b valid_;
  std::uint32_t valid_count_ = 0;
  // Model state, interleaved like the image (B, G, R per pixel).
  std::vector<float> mu_;
  std::vector<float> var_;
  cv::Mat mean8_;                  // CV_8UC3 rounded mu
  cv::Mat thr8_;                   // CV_8UC3 floor(k sigma)
  cv::Mat thrd8_;                  // CV_8UC3 floor(frame_diff_scale k sigma)
  std::vector<cv::Mat> ring_;      // CV_8UC3 last frame_diff_lag frames
  cv::Mat1b flicker_;              // per-pixel flicker counters
  cv::Mat1b flicker_floor_;        // per-pixel lower bound of flicker_ (from the reference)
  cv::Mat1b state_;                // per-pixel model state (unseen / normal / ready)
  cv::Mat1b age_;                  // per-pixel learning updates since (re)initialisation (saturating)
  std::vector<float> mu2_, var2_;  // second mode, interleaved like mu_/var_
  cv::Mat1b ev1_, ev2_;            // evidence counters of mode 1 and mode 2 (0: mode 2 empty)
  cv::Mat1b seen1_;                // row updates left in which mode 1 counts as recently seen
  bool have_reference_ = false;
  cv::Mat ref_mean_, ref_sigma_;  // CV_32FC3
  cv::Mat1b ref_known_;
  bool initialised_ = false;
  BackgroundPhase phase_ = BackgroundPhase::kBuilding;
  MonoTime phase_start_{};
  MonoTime last_t_{};
  std::uint64_t frame_index_ = 0;
  // Per row group (row % stride): time of its last update and updates since (re)initialisation.
  std::vector<MonoTime> group_last_update_;
  std::vector<std::uint32_t> group_updates_;
  // The model kept at the last global change from phase 2 (return_to_previous_model).
  bool have_kept_ = false;
  // The sweep of the kept model's test (return_check_frames): next row, counts so far, a return due.
  int sweep_row_ = 0;
  KeptCounts sweep_{};
  bool return_due_ = false;
  std::vector<float> kept_mu_, kept_var_;
  cv::Mat1b kept_state_, kept_flicker_floor_, kept_ev1_;
  std::vector<std::uint32_t> kept_group_updates_;
};

}  // namespace safetyd::vision

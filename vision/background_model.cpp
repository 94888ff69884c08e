#include "vision/background_model.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <opencv2/core/hal/intrin.hpp>

namespace safetyd::vision {

const char* to_string(BackgroundError e) noexcept {
  switch (e) {
    case BackgroundError::kBadParams:
      return "background model: parameter out of range";
    case BackgroundError::kBadImageType:
      return "background model: frame is not 8-bit BGR (CV_8UC3)";
    case BackgroundError::kBadImageSize:
      return "background model: frame size differs from the model's";
    case BackgroundError::kBadMask:
      return "background model: mask is not CV_8UC1 of the model's size";
    case BackgroundError::kTimeNotIncreasing:
      return "background model: frame timestamps do not increase";
  }
  return "background model: unknown error";
}

bool BackgroundParams::valid() const noexcept {
  const auto finite_pos = [](double v) { return std::isfinite(v) && v > 0.0; };
  return finite_pos(k_sigma) && k_sigma <= 20.0 && finite_pos(sigma_floor) && finite_pos(sigma_init) &&
         finite_pos(sigma_max) && sigma_floor <= sigma_max && sigma_init <= sigma_max &&
         k_sigma * sigma_max * std::max(1.0, frame_diff_scale) < 1e4 && finite_pos(frame_diff_scale) &&
         finite_pos(variance_clip) && std::isfinite(build_duration_s) && build_duration_s >= 0.0 &&
         finite_pos(build_time_constant_s) && finite_pos(time_constant_s) && global_change_fraction > 0.0 &&
         global_change_fraction <= 1.0 && min_background_share >= 0.0 && min_background_share <= 1.0 &&
         rebuild_reference_max_mismatch >= 0.0 && rebuild_reference_max_mismatch <= 1.0 && return_check_frames >= 0 &&
         return_check_frames <= 3600 && keep_margin_px >= -1 && keep_margin_px <= 32 && update_row_stride >= 1 &&
         update_row_stride <= 64 && std::isfinite(nominal_frame_interval_s) && nominal_frame_interval_s >= 0.0 &&
         nominal_frame_interval_s <= 10.0 && frame_diff_lag >= 1 && frame_diff_lag <= 30 && flicker_step >= 1 &&
         flicker_step <= 255 && flicker_cap >= flicker_dynamic && flicker_cap <= 255 && flicker_dynamic >= 1 &&
         mature_updates >= 0 && mature_updates <= 255 && second_mode_step >= 0 && second_mode_step <= 255 &&
         (second_mode_step == 0 ||
          (second_mode_background >= 1 && second_mode_cap >= second_mode_background &&
           second_mode_cap >= second_mode_step && second_mode_cap <= 255 && second_mode_recent >= 1 &&
           second_mode_recent <= 255 && std::isfinite(second_mode_separation) && second_mode_separation >= 0.0 &&
           second_mode_separation <= 4.0 && std::isfinite(second_mode_sigma_init) &&
           second_mode_sigma_init >= sigma_floor && second_mode_sigma_init <= sigma_max));
}

namespace {

inline double seconds(Duration d) noexcept { return static_cast<double>(d.count()) * 1e-9; }

constexpr std::uint8_t kHardProtect = 255;  // no_update value that flicker never overrides
// no_update value: background for the caller, but an unseen pixel must not take this frame as its first sight
// (a tracked person may be standing in it). BackgroundModel::kFirstSightProtect.
constexpr std::uint8_t kNoFirstSight = BackgroundModel::kFirstSightProtect;
constexpr int kFlickerDecayUpdates = 4;  // flicker counters lose 1 every 4th update of their row

// Per-pixel model state.
constexpr std::uint8_t kUnseen = 0;     // background never seen (hidden by the robot at initialisation)
constexpr std::uint8_t kNormal = 1;     // follows the model's phase (frame difference while building)
constexpr std::uint8_t kReady = 2;      // valid statistics now (carried over a rebuild, or a reference)
constexpr std::uint8_t kPending = 255;  // scratch value while (re)initialising

// Per-row constants of the fused pass.
struct PassConstants {
  bool detecting = false;
  bool update = false;
  float rate = 0.f;        // learning rate of kNormal pixels in this row's update
  float rate_ready = 0.f;  // learning rate of kReady pixels
  float var_init = 0.f;    // sigma_init^2 for pixels seen for the first time
  float clip2 = 0.f;       // (variance_clip k)^2: the variance update clips d^2 at clip2 * var
  float var_lo = 0.f, var_hi = 0.f;
  float k = 0.f, kd = 0.f;     // thresholds k sigma and frame_diff_scale k sigma
  bool decay_flicker = false;  // this row's flicker counters decay this frame
  std::uint8_t flicker_cap = 0, flicker_dynamic = 0;
  std::uint8_t mature = 0;  // learning updates after which a kNormal pixel becomes kReady (0: never)
  float var2_init = 0.f;    // second_mode_sigma_init^2
  float k2 = 0.f;           // k^2: mode 2 is tested on squared differences
  std::uint8_t mode_step = 0, mode_bg = 0, mode_cap = 0;  // second mode (step 0: off)
  std::uint8_t mode_recent = 0;  // second_mode_recent: row updates a sight of mode 1 keeps mode 2 usable
  float sep2 = 0.f;              // (second_mode_separation k)^2: modes closer than this are one state
};

// Row pointers of the second mode.
struct ModeRow {
  float* mu2 = nullptr;
  float* var2 = nullptr;
  std::uint8_t* ev1 = nullptr;
  std::uint8_t* ev2 = nullptr;
  std::uint8_t* seen1 = nullptr;  // row updates left in which mode 1 counts as recently seen (0: not)
};

struct RowResult {
  std::uint32_t changed = 0;      // changed pixels among those the caller considers background
  std::uint32_t background = 0;   // valid pixels the caller considers background (no_update == 0)
  std::uint32_t changed_all = 0;  // changed valid pixels
  std::uint32_t foreground = 0;
  int col_min = -1, col_max = -1;
};

inline std::uint8_t sat_u8(float v) noexcept { return static_cast<std::uint8_t>(std::clamp(v, 0.f, 255.f)); }

inline void derive(float mu, float var, std::uint8_t& m8, std::uint8_t& t8, std::uint8_t& d8,
                   const PassConstants& c) noexcept {
  const float s = std::sqrt(var);
  // cvRound: round half to even as std::nearbyint and the vector path's v_round, without a libm call per value.
  m8 = static_cast<std::uint8_t>(std::clamp(cvRound(mu), 0, 255));
  t8 = sat_u8(std::floor(s * c.k));
  d8 = sat_u8(std::floor(s * c.kd));
}

// Running mean and clipped variance of one channel value.
inline void update_stats(float x, float& mu, float& var, float rate, bool first_sight,
                         const PassConstants& c) noexcept {
  const float d = x - mu;
  const float mu_n = mu + rate * d;
  const float d2 = std::min(d * d, c.clip2 * var);
  float var_n = var + rate * (d2 - var);
  var_n = std::min(std::max(var_n, c.var_lo), c.var_hi);
  mu = first_sight ? x : mu_n;
  var = first_sight ? c.var_init : var_n;
}

// One channel value of the model update; the scalar twin of the vector code below (same operation order).
inline void update_value(float x, float& mu, float& var, std::uint8_t& m8, std::uint8_t& t8, std::uint8_t& d8,
                         float rate, bool first_sight, const PassConstants& c) noexcept {
  update_stats(x, mu, var, rate, first_sight, c);
  derive(mu, var, m8, t8, d8, c);
}

inline bool inside_mode(const std::uint8_t* x, const float* mu, const float* var, float k2) noexcept {
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const float d = static_cast<float>(x[ch]) - mu[ch];
    if (d * d > k2 * var[ch]) return false;
  }
  return true;
}

// Whether a state of mean m2 and variance v2 is a state of its own beside mode 1 (mu, var): in some channel
// its mean lies beyond separation k (sigma1 + sigma2) of mode 1's. A colour at mode 1's threshold (a person
// close to the background, seen in and out of k sigma by noise) is one state, never a second mode.
inline bool separated(const float* mu, const float* var, const float* m2, const float* v2,
                      const PassConstants& c) noexcept {
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const float d = m2[ch] - mu[ch];
    const float s = std::sqrt(var[ch]) + std::sqrt(v2[ch]);
    if (d * d > c.sep2 * s * s) return true;
  }
  return false;
}

inline std::uint8_t add_evidence(std::uint8_t e, const PassConstants& c) noexcept {
  return static_cast<std::uint8_t>(std::min(int{c.mode_cap}, e + int{c.mode_step}));
}

// The one-Gaussian update of mode 1 by one sample (3 channels at x): the paper's model, and the second mode's
// fallback wherever a sample is not a second state.
inline void learn_one_gaussian(const float* x, float* mu, float* var, std::uint8_t* m8, std::uint8_t* t8,
                               std::uint8_t* d8, float rate, const PassConstants& c) noexcept {
  for (std::size_t ch = 0; ch < 3; ++ch) update_value(x[ch], mu[ch], var[ch], m8[ch], t8[ch], d8[ch], rate, false, c);
}

// A learnable sample outside k sigma of mode 1 (3 channels at x; mu, var, m8, t8, d8, mu2, var2 of the pixel).
// While mode 1 was seen recently (seen1 > 0: the pixel alternates) it feeds mode 2 when it matches it, else seeds
// a new mode 2 in place of one without background evidence; only when mode 2 is established and the sample
// matches neither does mode 1 follow it (a drift beyond k sigma, or a third state). When mode 1 has not been
// seen for second_mode_recent updates, the new state replaced it (a person standing there, a moved object): the
// sample updates mode 1 exactly as the one-Gaussian model does, so a second mode never learns faster than it.
inline void learn_outside(const std::uint8_t* x, float* mu, float* var, std::uint8_t* m8, std::uint8_t* t8,
                          std::uint8_t* d8, float* mu2, float* var2, std::uint8_t& ev1, std::uint8_t& ev2,
                          std::uint8_t& seen1, float rate, const PassConstants& c) noexcept {
  const float xf[3] = {static_cast<float>(x[0]), static_cast<float>(x[1]), static_cast<float>(x[2])};
  if (seen1 == 0) {
    learn_one_gaussian(xf, mu, var, m8, t8, d8, rate, c);
  } else if (ev2 > 0 && inside_mode(x, mu2, var2, c.k2)) {
    for (std::size_t ch = 0; ch < 3; ++ch) update_stats(xf[ch], mu2[ch], var2[ch], rate, false, c);
    if (!separated(mu, var, mu2, var2, c)) {  // one state: mode 1 learns it as the one-Gaussian model does
      learn_one_gaussian(xf, mu, var, m8, t8, d8, rate, c);
      return;
    }
    ev2 = add_evidence(ev2, c);
    if (ev2 > ev1) {  // mode 2 is now the more frequent state
      for (std::size_t ch = 0; ch < 3; ++ch) {
        std::swap(mu[ch], mu2[ch]);
        std::swap(var[ch], var2[ch]);
        derive(mu[ch], var[ch], m8[ch], t8[ch], d8[ch], c);
      }
      std::swap(ev1, ev2);
      seen1 = c.mode_recent;  // the new mode 1 is the state just seen
    }
  } else if (ev2 < c.mode_bg) {
    const float vi[3] = {c.var2_init, c.var2_init, c.var2_init};
    if (!separated(mu, var, xf, vi, c)) {  // not a state of its own: the one-Gaussian update
      learn_one_gaussian(xf, mu, var, m8, t8, d8, rate, c);
      return;
    }
    for (std::size_t ch = 0; ch < 3; ++ch) {
      mu2[ch] = xf[ch];
      var2[ch] = c.var2_init;
    }
    ev2 = c.mode_step;
  } else {
    learn_one_gaussian(xf, mu, var, m8, t8, d8, rate, c);  // a drift beyond k sigma, or a third state
  }
}

// Scalar pass over pixels [x0, x1) of one row.
void row_scalar(int x0, int x1, const std::uint8_t* img, std::uint8_t* prev, std::uint8_t* m8, std::uint8_t* t8,
                std::uint8_t* d8, const std::uint8_t* valid, const std::uint8_t* noupd, std::uint8_t* out,
                std::uint8_t* flicker, const std::uint8_t* fl_floor, std::uint8_t* state, std::uint8_t* age, float* mu,
                float* var, const ModeRow& md, const PassConstants& c, RowResult& r) noexcept {
  for (int x = x0; x < x1; ++x) {
    const auto xi = static_cast<std::size_t>(x);
    if (valid[xi] == 0) {
      out[xi] = 0;
      for (std::size_t ch = 0; ch < 3; ++ch) prev[3 * xi + ch] = img[3 * xi + ch];
      continue;
    }
    bool model_fg = false;
    bool diff_fg = false;
    for (std::size_t ch = 0; ch < 3; ++ch) {
      const std::size_t j = 3 * xi + ch;
      const int v = img[j];
      model_fg |= std::abs(v - int{m8[j]}) > int{t8[j]};
      diff_fg |= std::abs(v - int{prev[j]}) > int{d8[j]};
      prev[j] = img[j];
    }
    const std::uint8_t st = state[xi];
    const bool model_ok = st == kReady || (st == kNormal && c.detecting);
    const bool outside1 = model_fg;
    bool bimodal = false;  // an established mode 2: a jump between the modes is no change
    if (c.mode_step > 0) {
      if (c.decay_flicker) {
        md.ev1[xi] = static_cast<std::uint8_t>(std::max(0, md.ev1[xi] - 1));
        md.ev2[xi] = static_cast<std::uint8_t>(std::max(0, md.ev2[xi] - 1));
      }
      if (c.update) md.seen1[xi] = static_cast<std::uint8_t>(std::max(0, md.seen1[xi] - 1));
      if (!outside1 && st != kUnseen) md.seen1[xi] = c.mode_recent;
      bimodal = model_ok && md.ev2[xi] >= c.mode_bg && md.seen1[xi] > 0;
      if (model_fg && bimodal && inside_mode(img + 3 * xi, md.mu2 + 3 * xi, md.var2 + 3 * xi, c.k2)) model_fg = false;
    }
    const bool fg = model_ok ? model_fg : diff_fg;
    const bool changed = model_ok ? (model_fg || (diff_fg && !bimodal)) : diff_fg;
    const bool learnable = noupd == nullptr || noupd[xi] == 0 || noupd[xi] == kNoFirstSight;
    int fl = flicker[xi] - (c.decay_flicker ? 1 : 0);
    fl = std::max(std::clamp(fl, 0, int{c.flicker_cap}), int{fl_floor[xi]});
    flicker[xi] = static_cast<std::uint8_t>(fl);
    // Soft protection (the caller's foreground) yields where the pixel keeps toggling: a blinking screen.
    const bool may_learn = learnable || (noupd[xi] < kHardProtect && fl >= c.flicker_dynamic);
    out[xi] = fg ? 255 : 0;
    if (changed) ++r.changed_all;
    if (learnable) {
      ++r.background;
      if (changed) ++r.changed;
    }
    if (fg) {
      ++r.foreground;
      if (r.col_min < 0) r.col_min = x;
      r.col_max = x;
    }
    if (c.update && may_learn && !(st == kUnseen && noupd != nullptr && noupd[xi] == kNoFirstSight)) {
      const bool first_sight = st == kUnseen;
      const float rate = st == kReady ? c.rate_ready : c.rate;
      if (c.mode_step > 0 && outside1 && !first_sight) {
        const std::size_t j = 3 * xi;
        learn_outside(img + j, mu + j, var + j, m8 + j, t8 + j, d8 + j, md.mu2 + j, md.var2 + j, md.ev1[xi], md.ev2[xi],
                      md.seen1[xi], rate, c);
      } else {
        for (std::size_t ch = 0; ch < 3; ++ch) {
          const std::size_t j = 3 * xi + ch;
          update_value(static_cast<float>(img[j]), mu[j], var[j], m8[j], t8[j], d8[j], rate, first_sight, c);
        }
        if (c.mode_step > 0) md.ev1[xi] = add_evidence(md.ev1[xi], c);
      }
      if (first_sight) state[xi] = kNormal;
      if (c.mature > 0 && state[xi] == kNormal) {
        age[xi] = static_cast<std::uint8_t>(std::min(255, age[xi] + 1));
        if (age[xi] >= c.mature) state[xi] = kReady;
      }
    }
  }
}

#if CV_SIMD128
// 16 channel values of the model update. g: 0xFF where the value may learn.
// Per byte lane: g8 learn, f8 first sight (unseen and learning), r8 ready (rate_ready instead of rate).
inline void update_16(const cv::v_uint8x16& x8, const cv::v_uint8x16& g8, const cv::v_uint8x16& f8,
                      const cv::v_uint8x16& r8, float* mu, float* var, std::uint8_t* m8, std::uint8_t* t8,
                      std::uint8_t* d8, const PassConstants& c) noexcept {
  using namespace cv;
  v_uint16x8 xl, xh, gl, gh, fl, fh, rl, rh;
  v_expand(x8, xl, xh);
  v_expand(g8, gl, gh);
  v_expand(f8, fl, fh);
  v_expand(r8, rl, rh);
  v_uint32x4 xs[4], gs[4], fs[4], rs[4];
  v_expand(xl, xs[0], xs[1]);
  v_expand(xh, xs[2], xs[3]);
  v_expand(gl, gs[0], gs[1]);
  v_expand(gh, gs[2], gs[3]);
  v_expand(fl, fs[0], fs[1]);
  v_expand(fh, fs[2], fs[3]);
  v_expand(rl, rs[0], rs[1]);
  v_expand(rh, rs[2], rs[3]);
  const v_float32x4 rate_n = v_setall_f32(c.rate), rate_r = v_setall_f32(c.rate_ready),
                    vinit = v_setall_f32(c.var_init), clip2 = v_setall_f32(c.clip2), lo = v_setall_f32(c.var_lo),
                    hi = v_setall_f32(c.var_hi), k = v_setall_f32(c.k), kd = v_setall_f32(c.kd);
  const v_uint32x4 zero = v_setzero_u32();
  v_int32x4 mi[4], ti[4], di[4];
  for (int q = 0; q < 4; ++q) {
    const v_float32x4 x = v_cvt_f32(v_reinterpret_as_s32(xs[q]));
    const v_float32x4 gm = v_reinterpret_as_f32(gs[q] != zero);
    const v_float32x4 fm = v_reinterpret_as_f32(fs[q] != zero);
    const v_float32x4 rate = v_select(v_reinterpret_as_f32(rs[q] != zero), rate_r, rate_n);
    v_float32x4 m = v_load(mu + 4 * q);
    v_float32x4 s2 = v_load(var + 4 * q);
    const v_float32x4 d = x - m;
    const v_float32x4 mn = v_select(fm, x, m + rate * d);
    const v_float32x4 d2 = v_min(d * d, clip2 * s2);
    v_float32x4 vn = s2 + rate * (d2 - s2);
    vn = v_select(fm, vinit, v_min(v_max(vn, lo), hi));
    m = v_select(gm, mn, m);
    s2 = v_select(gm, vn, s2);
    v_store(mu + 4 * q, m);
    v_store(var + 4 * q, s2);
    const v_float32x4 s = v_sqrt(s2);
    mi[q] = v_round(m);
    ti[q] = v_floor(s * k);
    di[q] = v_floor(s * kd);
  }
  v_store(m8, v_pack_u(v_pack(mi[0], mi[1]), v_pack(mi[2], mi[3])));
  v_store(t8, v_pack_u(v_pack(ti[0], ti[1]), v_pack(ti[2], ti[3])));
  v_store(d8, v_pack_u(v_pack(di[0], di[1]), v_pack(di[2], di[3])));
}
#endif

#if CV_SIMD128
// 0xFF for each of 16 channel values outside k sigma of the second mode (d^2 > k^2 var, as inside_mode).
inline cv::v_uint8x16 outside_16(const cv::v_uint8x16& x8, const float* mu, const float* var,
                                 const cv::v_float32x4& k2) noexcept {
  using namespace cv;
  v_uint16x8 xl, xh;
  v_expand(x8, xl, xh);
  v_uint32x4 xs[4];
  v_expand(xl, xs[0], xs[1]);
  v_expand(xh, xs[2], xs[3]);
  v_int32x4 o[4];
  for (int q = 0; q < 4; ++q) {
    const v_float32x4 d = v_cvt_f32(v_reinterpret_as_s32(xs[q])) - v_load(mu + 4 * q);
    o[q] = v_reinterpret_as_s32(d * d > k2 * v_load(var + 4 * q));
  }
  return v_reinterpret_as_u8(v_pack(v_pack(o[0], o[1]), v_pack(o[2], o[3])));
}
#endif

// The fused pass over one row: classification, frame difference, counting, update, copy to prev.
void process_row(int width, const std::uint8_t* img, std::uint8_t* prev, std::uint8_t* m8, std::uint8_t* t8,
                 std::uint8_t* d8, const std::uint8_t* valid, const std::uint8_t* noupd, std::uint8_t* out,
                 std::uint8_t* flicker, const std::uint8_t* fl_floor, std::uint8_t* state, std::uint8_t* age, float* mu,
                 float* var, const ModeRow& md, const PassConstants& c, RowResult& r) noexcept {
  int x = 0;
#if CV_SIMD128
  using namespace cv;
  const v_uint8x16 one = v_setall_u8(1), two = v_setall_u8(2), zero = v_setzero_u8();
  const v_uint8x16 cap = v_setall_u8(c.flicker_cap), dyn = v_setall_u8(c.flicker_dynamic),
                   hard = v_setall_u8(kHardProtect), decay = c.decay_flicker ? one : zero;
  const v_uint8x16 s_ready = v_setall_u8(kReady), s_normal = v_setall_u8(kNormal),
                   detecting = c.detecting ? v_setall_u8(0xFF) : zero;
  const v_uint8x16 mature = v_setall_u8(c.mature);
  const bool modes = c.mode_step > 0;
  const v_uint8x16 mode_bg = v_setall_u8(c.mode_bg), mode_step = v_setall_u8(c.mode_step),
                   mode_cap = v_setall_u8(c.mode_cap), mode_recent = v_setall_u8(c.mode_recent),
                   seen_decay = c.update ? one : zero;
  const v_float32x4 k2v = v_setall_f32(c.k2);
  alignas(16) std::uint8_t tmp[48], tmp_f[48], tmp_r[48], lanes[16];
  v_uint8x16 n_bg = zero, n_changed = zero, n_changed_all = zero, n_fg = zero;  // per-lane counts, < 256
  int blocks = 0;
  const auto flush_counts = [&] {
    r.background += v_reduce_sum(n_bg);
    r.changed += v_reduce_sum(n_changed);
    r.changed_all += v_reduce_sum(n_changed_all);
    r.foreground += v_reduce_sum(n_fg);
    n_bg = n_changed = n_changed_all = n_fg = zero;
    blocks = 0;
  };
  for (; x + 16 <= width; x += 16) {
    const std::size_t px = static_cast<std::size_t>(x);
    const v_uint8x16 vmask = v_load(valid + px);
    v_uint8x16 xv[3];
    for (std::size_t j = 0; j < 3; ++j) {
      const std::size_t o = 3 * px + 16 * j;
      xv[j] = v_load(img + o);
      const v_uint8x16 mm = v_absdiff(xv[j], v_load(m8 + o)) > v_load(t8 + o);
      const v_uint8x16 fd = v_absdiff(xv[j], v_load(prev + o)) > v_load(d8 + o);
      v_store(prev + o, xv[j]);
      v_store(tmp + 16 * j, (mm & one) | (fd & two));
    }
    v_uint8x16 f0, f1, f2;
    v_load_deinterleave(tmp, f0, f1, f2);
    const v_uint8x16 f = (f0 | f1 | f2) & vmask;
    const v_uint8x16 outside1 = (f & one) != zero;
    v_uint8x16 model_fg = outside1;
    const v_uint8x16 diff_fg = (f & two) != zero;
    const v_uint8x16 st = v_load(state + px);
    const v_uint8x16 ready = st == s_ready;
    const v_uint8x16 model_ok = ready | ((st == s_normal) & detecting);
    v_uint8x16 bimodal = zero;  // an established mode 2: a jump between the modes is no change
    if (modes) {
      const v_uint8x16 e2 = v_load(md.ev2 + px);
      if (c.decay_flicker) {  // u8 subtraction saturates at 0; on other updates the counters stay
        v_store(md.ev1 + px, v_load(md.ev1 + px) - decay);
        v_store(md.ev2 + px, e2 - decay);
      }
      // Mode 1 seen now (inside it, a seen pixel): mode 2 stays usable for mode_recent row updates.
      const v_uint8x16 s1 = v_select(vmask & ~outside1 & (st != zero), mode_recent, v_load(md.seen1 + px) - seen_decay);
      v_store(md.seen1 + px, s1);
      bimodal = model_ok & (e2 >= mode_bg) & (s1 != zero);
      // Outside mode 1 but inside an established mode 2: background. Tested lane by lane where it applies.
      const v_uint8x16 cand = outside1 & bimodal;
      if (v_check_any(cand)) {
        for (std::size_t j = 0; j < 3; ++j) {
          const std::size_t o = 3 * px + 16 * j;
          v_store(tmp + 16 * j, outside_16(xv[j], md.mu2 + o, md.var2 + o, k2v));
        }
        v_uint8x16 o0, o1, o2;
        v_load_deinterleave(tmp, o0, o1, o2);
        model_fg = model_fg & ~(cand & ~(o0 | o1 | o2));
      }
    }
    const v_uint8x16 fg = (model_ok & model_fg) | (~model_ok & diff_fg);
    const v_uint8x16 changed = (model_ok & model_fg) | (diff_fg & ~bimodal);
    // Flicker counter decay (u8 subtraction saturates at 0); the caller adds the toggles of its final mask.
    const v_uint8x16 fl = v_max(v_min(v_load(flicker + px) - decay, cap), v_load(fl_floor + px));
    v_store(flicker + px, fl);
    v_store(out + px, fg);
    v_uint8x16 g = vmask, learn = vmask;
    if (noupd != nullptr) {
      const v_uint8x16 nu = v_load(noupd + px), no_first = nu == v_setall_u8(kNoFirstSight);
      g = g & ((nu == zero) | no_first);
      // Soft protection yields where the pixel keeps toggling (fl >= dyn, i.e. not dyn > fl).
      learn = learn & (g | ((nu < hard) & ~(dyn > fl)));
      learn = learn & ~(no_first & (st == zero));  // an unseen pixel beside a tracked person stays unseen
    }
    const int fg_bits = v_signmask(fg);
    // Counted in u8 lanes and summed every 255 blocks: without -mpopcnt each __builtin_popcount is a libgcc call.
    n_bg = n_bg + (g & one);
    n_changed = n_changed + (changed & g & one);
    n_changed_all = n_changed_all + (changed & one);
    n_fg = n_fg + (fg & one);
    if (++blocks == 255) flush_counts();
    if (fg_bits != 0) {
      if (r.col_min < 0) r.col_min = x + __builtin_ctz(static_cast<unsigned>(fg_bits));
      r.col_max = x + 31 - __builtin_clz(static_cast<unsigned>(fg_bits));
    }
    if (c.update) {
      if (v_check_any(learn)) {
        const v_uint8x16 first = learn & (st == zero);
        // With the second mode, samples outside mode 1 (not first sights) take the scalar path below.
        const v_uint8x16 outside = modes ? (learn & outside1 & ~first) : zero;
        const v_uint8x16 g1 = learn & ~outside;
        v_store_interleave(tmp, g1, g1, g1);
        v_store_interleave(tmp_f, first, first, first);
        v_store_interleave(tmp_r, ready, ready, ready);
        for (std::size_t j = 0; j < 3; ++j) {
          const std::size_t o = 3 * px + 16 * j;
          update_16(xv[j], v_load(tmp + 16 * j), v_load(tmp_f + 16 * j), v_load(tmp_r + 16 * j), mu + o, var + o,
                    m8 + o, t8 + o, d8 + o, c);
        }
        v_uint8x16 st_n = v_select(first, s_normal, st);
        if (c.mature > 0) {
          const v_uint8x16 ag = v_load(age + px) + (learn & one);  // saturating add
          v_store(age + px, ag);
          st_n = v_select((st_n == s_normal) & (ag >= mature), s_ready, st_n);
        }
        v_store(state + px, st_n);
        if (modes) {
          v_store(md.ev1 + px, v_min(v_load(md.ev1 + px) + (g1 & mode_step), mode_cap));
          const int ob = v_signmask(outside);
          v_store(lanes, st);  // state before this update (rate of ready pixels)
          for (int l = 0; l < 16; ++l) {
            if ((ob & (1 << l)) == 0) continue;
            const std::size_t xi = px + static_cast<std::size_t>(l), q = 3 * xi;
            learn_outside(img + q, mu + q, var + q, m8 + q, t8 + q, d8 + q, md.mu2 + q, md.var2 + q, md.ev1[xi],
                          md.ev2[xi], md.seen1[xi], lanes[l] == kReady ? c.rate_ready : c.rate, c);
          }
        }
      }
    }
  }
  flush_counts();
#endif
  row_scalar(x, width, img, prev, m8, t8, d8, valid, noupd, out, flicker, fl_floor, state, age, mu, var, md, c, r);
}

}  // namespace

Expected<BackgroundModel, BackgroundError> BackgroundModel::create(const BackgroundParams& params,
                                                                   const cv::Mat1b& valid_mask) {
  if (!params.valid()) return unexpected(BackgroundError::kBadParams);
  if (valid_mask.empty() || valid_mask.type() != CV_8UC1) return unexpected(BackgroundError::kBadMask);
  BackgroundModel m;
  m.p_ = params;
  m.valid_ = valid_mask.clone();  // continuous, owned
  m.valid_count_ = static_cast<std::uint32_t>(cv::countNonZero(m.valid_));
  const int h = valid_mask.rows, w = valid_mask.cols;
  const std::size_t n = static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 3;
  m.mu_.assign(n, 0.f);
  m.var_.assign(n, 0.f);
  m.mean8_ = cv::Mat(h, w, CV_8UC3, cv::Scalar::all(0));
  m.thr8_ = cv::Mat(h, w, CV_8UC3, cv::Scalar::all(0));
  m.thrd8_ = cv::Mat(h, w, CV_8UC3, cv::Scalar::all(0));
  for (int i = 0; i < params.frame_diff_lag; ++i) m.ring_.emplace_back(h, w, CV_8UC3, cv::Scalar::all(0));
  m.flicker_ = cv::Mat1b(h, w, static_cast<std::uint8_t>(0));
  m.flicker_floor_ = cv::Mat1b(h, w, static_cast<std::uint8_t>(0));
  m.state_ = cv::Mat1b(h, w, kNormal);
  m.age_ = cv::Mat1b(h, w, static_cast<std::uint8_t>(0));
  m.mu2_.assign(n, 0.f);
  m.var2_.assign(n, 0.f);
  m.ev1_ = cv::Mat1b(h, w, static_cast<std::uint8_t>(0));
  m.ev2_ = cv::Mat1b(h, w, static_cast<std::uint8_t>(0));
  m.seen1_ = cv::Mat1b(h, w, static_cast<std::uint8_t>(0));
  const auto groups = static_cast<std::size_t>(params.update_row_stride);
  m.group_last_update_.assign(groups, MonoTime{});
  m.group_updates_.assign(groups, 0);
  if (params.return_to_previous_model) {
    m.kept_mu_.assign(n, 0.f);
    m.kept_var_.assign(n, 0.f);
    m.kept_state_ = cv::Mat1b(h, w, kUnseen);
    m.kept_flicker_floor_ = cv::Mat1b(h, w, static_cast<std::uint8_t>(0));
    m.kept_ev1_ = cv::Mat1b(h, w, static_cast<std::uint8_t>(0));
    m.kept_group_updates_.assign(groups, 0);
  }
  return m;
}

void BackgroundModel::keep_model() noexcept {
  std::copy(mu_.begin(), mu_.end(), kept_mu_.begin());
  std::copy(var_.begin(), var_.end(), kept_var_.begin());
  state_.copyTo(kept_state_);  // same size and type: no allocation
  flicker_floor_.copyTo(kept_flicker_floor_);
  ev1_.copyTo(kept_ev1_);
  std::copy(group_updates_.begin(), group_updates_.end(), kept_group_updates_.begin());
  have_kept_ = true;
  restart_sweep();
}

void BackgroundModel::count_kept(const cv::Mat& bgr, const cv::Mat1b& no_update, const cv::Mat1b& hidden, int y0,
                                 int y1, KeptCounts& n) const noexcept {
  // The frame level's rule against the kept model: changed = beyond k sigma in a channel; counted among all
  // valid pixels and among those the caller believes background. Pixels the kept model had not seen do not count.
  const int w = valid_.cols;
  const float k2 = static_cast<float>(p_.k_sigma * p_.k_sigma);
  const float vlo = static_cast<float>(p_.sigma_floor * p_.sigma_floor);
  for (int y = y0; y < y1; ++y) {
    const std::uint8_t* img = bgr.ptr<std::uint8_t>(y);
    const std::uint8_t* v = valid_.ptr<std::uint8_t>(y);
    const std::uint8_t* st = kept_state_.ptr<std::uint8_t>(y);
    const std::uint8_t* nu = no_update.empty() ? nullptr : no_update.ptr<std::uint8_t>(y);
    const std::uint8_t* hd = hidden.empty() ? nullptr : hidden.ptr<std::uint8_t>(y);
    const std::size_t base = static_cast<std::size_t>(y) * static_cast<std::size_t>(w) * 3;
    for (int x = 0; x < w; ++x) {
      if (v[x] == 0 || st[x] == kUnseen || (hd != nullptr && hd[x] != 0)) continue;
      bool changed = false;
      for (std::size_t ch = 0; ch < 3; ++ch) {
        const std::size_t j = base + 3 * static_cast<std::size_t>(x) + ch;
        const float d = static_cast<float>(img[3 * static_cast<std::size_t>(x) + ch]) - kept_mu_[j];
        changed = changed || d * d > k2 * std::max(kept_var_[j], vlo);
      }
      ++n.all_n;
      n.all_changed += changed ? 1u : 0u;
      if (nu == nullptr || nu[x] == 0 || nu[x] == kNoFirstSight) {
        ++n.bg_n;
        n.bg_changed += changed ? 1u : 0u;
      }
    }
  }
}

bool BackgroundModel::kept_counts_explain(const KeptCounts& n) const noexcept {
  // The share of changed pixels among those believed background (all valid ones when too few), as at a change.
  const bool enough_background =
      static_cast<double>(n.bg_n) >= p_.min_background_share * static_cast<double>(valid_count_);
  const double total = static_cast<double>(enough_background ? n.bg_n : n.all_n);
  const double changed = static_cast<double>(enough_background ? n.bg_changed : n.all_changed);
  // The kept model must know most of the image: a model of a quarter of it says nothing about the rest.
  return n.all_n * 2 >= valid_count_ && total > 0.0 && changed <= p_.global_change_fraction * total;
}

bool BackgroundModel::kept_model_explains(const cv::Mat& bgr, const cv::Mat1b& no_update,
                                          const cv::Mat1b& hidden) const noexcept {
  KeptCounts n;
  count_kept(bgr, no_update, hidden, 0, valid_.rows, n);
  return kept_counts_explain(n);
}

void BackgroundModel::return_to_kept_model(const cv::Mat& bgr, MonoTime t) noexcept {
  std::copy(kept_mu_.begin(), kept_mu_.end(), mu_.begin());
  std::copy(kept_var_.begin(), kept_var_.end(), var_.begin());
  kept_state_.copyTo(state_);
  kept_flicker_floor_.copyTo(flicker_floor_);
  kept_ev1_.copyTo(ev1_);
  ev2_.setTo(0);  // second modes are not kept
  seen1_.setTo(0);
  flicker_.setTo(0);
  age_.setTo(0);
  for (std::size_t i = 0; i < mu_.size(); ++i) refresh_derived(i);
  const int h = valid_.rows, w = valid_.cols;
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* src = bgr.ptr<std::uint8_t>(y);
    for (cv::Mat& f : ring_) std::memcpy(f.ptr<std::uint8_t>(y), src, static_cast<std::size_t>(w) * 3);
  }
  std::copy(kept_group_updates_.begin(), kept_group_updates_.end(), group_updates_.begin());
  std::fill(group_last_update_.begin(), group_last_update_.end(), t);
  phase_ = BackgroundPhase::kDetecting;
  phase_start_ = t;
  have_kept_ = false;  // used once: the next change keeps the model then in use
  restart_sweep();
}

void BackgroundModel::refresh_derived(std::size_t i) noexcept {
  const float s = std::sqrt(var_[i]);
  const float k = static_cast<float>(p_.k_sigma);
  const float kd = static_cast<float>(p_.k_sigma * p_.frame_diff_scale);
  mean8_.data[i] = sat_u8(std::nearbyint(mu_[i]));
  thr8_.data[i] = sat_u8(std::floor(s * k));
  thrd8_.data[i] = sat_u8(std::floor(s * kd));
}

namespace {

// Median of per-channel ratios image / model over the ring around `box` (inside `ring_box`, outside `box`),
// from pixels that are valid, not hidden and whose model value is bright enough to divide by. Histogram of
// ratios in [0, 4) at 1/64 resolution; no allocation.
bool ring_gain(const cv::Mat& bgr, const std::vector<float>& mu, const cv::Mat1b& valid, const cv::Mat1b& hidden,
               const cv::Rect& box, const cv::Rect& ring_box, std::array<float, 3>& gain) noexcept {
  constexpr int kBins = 256;
  std::array<std::array<std::uint16_t, kBins>, 3> hist{};
  std::array<int, 3> n{};
  const int w = valid.cols;
  for (int y = ring_box.y; y < ring_box.y + ring_box.height; ++y) {
    const std::uint8_t* img = bgr.ptr<std::uint8_t>(y);
    const std::uint8_t* v = valid.ptr<std::uint8_t>(y);
    const std::uint8_t* hd = hidden.empty() ? nullptr : hidden.ptr<std::uint8_t>(y);
    for (int x = ring_box.x; x < ring_box.x + ring_box.width; ++x) {
      if (box.contains(cv::Point(x, y)) || v[x] == 0 || (hd != nullptr && hd[x] != 0)) continue;
      const std::size_t i =
          (static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x)) * 3;
      for (std::size_t ch = 0; ch < 3; ++ch) {
        const float m = mu[i + ch];
        if (m < 10.f) continue;
        const int bin =
            std::min(kBins - 1, static_cast<int>(static_cast<float>(img[3 * x + static_cast<int>(ch)]) / m * 64.f));
        if (hist[ch][static_cast<std::size_t>(bin)] < 65535) ++hist[ch][static_cast<std::size_t>(bin)];
        ++n[ch];
      }
    }
  }
  for (std::size_t ch = 0; ch < 3; ++ch) {
    if (n[ch] < 32) return false;
    int acc = 0, bin = 0;
    for (; bin < kBins; ++bin) {
      acc += hist[ch][static_cast<std::size_t>(bin)];
      if (2 * acc >= n[ch]) break;
    }
    gain[ch] = std::clamp((static_cast<float>(bin) + 0.5f) / 64.f, 0.05f, 4.f);
  }
  return true;
}

// Any nonzero pixel of m within the (2r+1)^2 square around (x, y)? Only at global changes, on kept boxes.
bool near_nonzero(const cv::Mat1b& m, int x, int y, int r) noexcept {
  for (int yy = std::max(0, y - r); yy <= std::min(m.rows - 1, y + r); ++yy) {
    const std::uint8_t* row = m.ptr<std::uint8_t>(yy);
    for (int xx = std::max(0, x - r); xx <= std::min(m.cols - 1, x + r); ++xx)
      if (row[xx] != 0) return true;
  }
  return false;
}

}  // namespace

void BackgroundModel::initialise(const cv::Mat& bgr, MonoTime t, const cv::Mat1b& hidden,
                                 std::span<const cv::Rect> keep, const cv::Mat1b& keep_pixels) noexcept {
  const int h = valid_.rows, w = valid_.cols;
  const cv::Rect all(0, 0, w, h);
  const float v0 = static_cast<float>(p_.sigma_init * p_.sigma_init);
  const float vlo = static_cast<float>(p_.sigma_floor * p_.sigma_floor);
  const float vhi = static_cast<float>(p_.sigma_max * p_.sigma_max);
  state_.setTo(kPending);
  // Regions the caller still tracks keep their statistics, carried to the new light by the gain measured on
  // the background around them: a person standing through a light switch stays foreground. Without enough
  // background around to measure the gain, the region starts unseen (learnt once the person has left).
  for (const cv::Rect& k : keep) {
    const cv::Rect box = cv::Rect(k.x - 2, k.y - 2, k.width + 4, k.height + 4) & all;
    if (box.empty()) continue;
    const cv::Rect ring = cv::Rect(box.x - 8, box.y - 8, box.width + 16, box.height + 16) & all;
    std::array<float, 3> g{};
    const bool have_gain = initialised_ && ring_gain(bgr, mu_, valid_, hidden, box, ring, g);
    const int r = p_.keep_margin_px;
    const bool by_pixels = r >= 0 && !keep_pixels.empty();
    for (int y = box.y; y < box.y + box.height; ++y) {
      std::uint8_t* st = state_.ptr<std::uint8_t>(y);
      for (int x = box.x; x < box.x + box.width; ++x) {
        if (st[x] != kPending) continue;                                 // overlapping boxes: carried once
        if (by_pixels && !near_nonzero(keep_pixels, x, y, r)) continue;  // rebuilt from the frame below
        if (!have_gain) {
          st[x] = kUnseen;
          continue;
        }
        const std::size_t i =
            (static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x)) * 3;
        for (std::size_t ch = 0; ch < 3; ++ch) {
          mu_[i + ch] = std::min(255.f, mu_[i + ch] * g[ch]);
          var_[i + ch] = std::clamp(var_[i + ch] * g[ch] * g[ch], vlo, vhi);
          refresh_derived(i + ch);
        }
        st[x] = kReady;
      }
    }
  }
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* src = bgr.ptr<std::uint8_t>(y);
    for (cv::Mat& f : ring_) std::memcpy(f.ptr<std::uint8_t>(y), src, static_cast<std::size_t>(w) * 3);
    std::uint8_t* st = state_.ptr<std::uint8_t>(y);
    const std::uint8_t* hd = hidden.empty() ? nullptr : hidden.ptr<std::uint8_t>(y);
    const std::size_t base = static_cast<std::size_t>(y) * static_cast<std::size_t>(w) * 3;
    for (int x = 0; x < w; ++x) {
      if (st[x] != kPending) continue;
      // Hidden by the robot: its value is the robot's, not the background's; learnt when first uncovered.
      st[x] = (hd != nullptr && hd[x] != 0) ? kUnseen : kNormal;
      for (std::size_t ch = 0; ch < 3; ++ch) {
        const std::size_t j = base + 3 * static_cast<std::size_t>(x) + ch;
        mu_[j] = static_cast<float>(src[3 * static_cast<std::size_t>(x) + ch]);
        var_[j] = v0;
        refresh_derived(j);
      }
    }
  }
  flicker_.setTo(0);
  age_.setTo(0);
  ev1_.setTo(0);
  ev2_.setTo(0);  // second modes describe the old light (or nothing yet)
  // This frame is a sight of mode 1 (it is this frame): without it, pixels that flip on the next frames would
  // widen mode 1 over both states before any sight opened mode 2, and stay one wide Gaussian.
  seen1_.setTo(static_cast<std::uint8_t>(p_.second_mode_recent));
  std::fill(group_last_update_.begin(), group_last_update_.end(), t);
  std::fill(group_updates_.begin(), group_updates_.end(), 0u);
  phase_ = BackgroundPhase::kBuilding;
  phase_start_ = t;
  initialised_ = true;
}

Expected<void, BackgroundError> BackgroundModel::set_reference(const cv::Mat& mean_bgr, const cv::Mat& sigma_bgr,
                                                               const cv::Mat1b& known) {
  if (mean_bgr.size() != valid_.size() || (mean_bgr.type() != CV_32FC3 && mean_bgr.type() != CV_8UC3))
    return unexpected(BackgroundError::kBadImageType);
  if (!sigma_bgr.empty() && (sigma_bgr.size() != valid_.size() || sigma_bgr.type() != CV_32FC3))
    return unexpected(BackgroundError::kBadImageType);
  if (!known.empty() && (known.size() != valid_.size() || known.type() != CV_8UC1))
    return unexpected(BackgroundError::kBadMask);
  mean_bgr.convertTo(ref_mean_, CV_32FC3);
  if (sigma_bgr.empty())
    ref_sigma_ = cv::Mat(valid_.size(), CV_32FC3, cv::Scalar::all(p_.sigma_init));
  else
    sigma_bgr.copyTo(ref_sigma_);
  if (known.empty())
    ref_known_ = cv::Mat1b(valid_.size(), static_cast<std::uint8_t>(255));
  else
    known.copyTo(ref_known_);
  have_reference_ = true;
  initialised_ = false;  // the next frame starts from the reference
  have_kept_ = false;
  restart_sweep();
  return {};
}

bool BackgroundModel::start_from_reference(const cv::Mat& bgr, MonoTime t, const cv::Mat1b& hidden) noexcept {
  // The reference was taken under other light: one global gain per channel (median ratio over the known,
  // visible pixels) carries it to this frame.
  const int h = valid_.rows, w = valid_.cols;
  constexpr int kBins = 256;
  std::array<std::array<std::uint32_t, kBins>, 3> hist{};
  std::array<std::uint64_t, 3> n{};
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* img = bgr.ptr<std::uint8_t>(y);
    const float* ref = ref_mean_.ptr<float>(y);
    const std::uint8_t* kn = ref_known_.ptr<std::uint8_t>(y);
    const std::uint8_t* v = valid_.ptr<std::uint8_t>(y);
    const std::uint8_t* hd = hidden.empty() ? nullptr : hidden.ptr<std::uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      if (kn[x] == 0 || v[x] == 0 || (hd != nullptr && hd[x] != 0)) continue;
      for (int ch = 0; ch < 3; ++ch) {
        const float m = ref[3 * x + ch];
        if (m < 10.f) continue;
        const int bin = std::min(kBins - 1, static_cast<int>(static_cast<float>(img[3 * x + ch]) / m * 64.f));
        ++hist[static_cast<std::size_t>(ch)][static_cast<std::size_t>(bin)];
        ++n[static_cast<std::size_t>(ch)];
      }
    }
  }
  std::array<float, 3> g{1.f, 1.f, 1.f};
  for (std::size_t ch = 0; ch < 3; ++ch) {
    if (n[ch] < 1000) return false;
    std::uint64_t acc = 0;
    int bin = 0;
    for (; bin < kBins; ++bin) {
      acc += hist[ch][static_cast<std::size_t>(bin)];
      if (2 * acc >= n[ch]) break;
    }
    g[ch] = std::clamp((static_cast<float>(bin) + 0.5f) / 64.f, 0.05f, 4.f);
  }
  const float vlo = static_cast<float>(p_.sigma_floor * p_.sigma_floor);
  const float vhi = static_cast<float>(p_.sigma_max * p_.sigma_max);
  const float v0 = static_cast<float>(p_.sigma_init * p_.sigma_init);
  const auto sig_max = static_cast<float>(p_.sigma_max);
  const auto dyn = static_cast<std::uint8_t>(p_.flicker_dynamic);
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* src = bgr.ptr<std::uint8_t>(y);
    for (cv::Mat& f : ring_) std::memcpy(f.ptr<std::uint8_t>(y), src, static_cast<std::size_t>(w) * 3);
    const float* ref = ref_mean_.ptr<float>(y);
    const float* sig = ref_sigma_.ptr<float>(y);
    const std::uint8_t* kn = ref_known_.ptr<std::uint8_t>(y);
    std::uint8_t* st = state_.ptr<std::uint8_t>(y);
    std::uint8_t* ff = flicker_floor_.ptr<std::uint8_t>(y);
    const std::size_t base = static_cast<std::size_t>(y) * static_cast<std::size_t>(w) * 3;
    for (int x = 0; x < w; ++x) {
      st[x] = kn[x] != 0 ? kReady : kUnseen;
      ff[x] = 0;
      for (std::size_t ch = 0; ch < 3; ++ch) {
        const std::size_t j = base + 3 * static_cast<std::size_t>(x) + ch;
        const std::size_t q = 3 * static_cast<std::size_t>(x) + ch;
        if (kn[x] != 0) {
          // Beyond the model's sigma_max the empty workspace was not one Gaussian: dynamic background.
          if (sig[q] * g[ch] > sig_max) ff[x] = dyn;
          mu_[j] = std::min(255.f, ref[q] * g[ch]);
          var_[j] = std::clamp(sig[q] * sig[q] * g[ch] * g[ch], vlo, vhi);
        } else {
          mu_[j] = static_cast<float>(src[q]);
          var_[j] = v0;
        }
        refresh_derived(j);
      }
    }
  }
  flicker_.setTo(0);
  age_.setTo(0);
  // The reference's statistics are mature: full evidence for mode 1, no cumulative start.
  ev1_.setTo(p_.second_mode_cap);
  ev2_.setTo(0);
  seen1_.setTo(0);
  std::fill(group_last_update_.begin(), group_last_update_.end(), t);
  std::fill(group_updates_.begin(), group_updates_.end(), 1000000u);
  phase_ = BackgroundPhase::kDetecting;
  phase_start_ = t;
  initialised_ = true;
  return true;
}

bool BackgroundModel::blend_reference_with_frame(const cv::Mat& bgr, const cv::Mat1b& hidden,
                                                 std::span<const cv::Rect> keep) noexcept {
  constexpr std::uint8_t kKept = 3;  // scratch: inside a tracked box, the reference stays
  const int h = valid_.rows, w = valid_.cols;
  const cv::Rect all(0, 0, w, h);
  for (const cv::Rect& k : keep) {
    const cv::Rect box = k & all;
    for (int y = box.y; y < box.y + box.height; ++y) {
      std::uint8_t* st = state_.ptr<std::uint8_t>(y);
      for (int x = box.x; x < box.x + box.width; ++x) st[x] = st[x] == kReady ? kKept : st[x];
    }
  }
  const float v0 = static_cast<float>(p_.sigma_init * p_.sigma_init);
  std::uint64_t known = 0, differ = 0;
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* img = bgr.ptr<std::uint8_t>(y);
    std::uint8_t* m8 = mean8_.ptr<std::uint8_t>(y);
    std::uint8_t* t8 = thr8_.ptr<std::uint8_t>(y);
    const std::uint8_t* v = valid_.ptr<std::uint8_t>(y);
    const std::uint8_t* hd = hidden.empty() ? nullptr : hidden.ptr<std::uint8_t>(y);
    std::uint8_t* st = state_.ptr<std::uint8_t>(y);
    const std::size_t base = static_cast<std::size_t>(y) * static_cast<std::size_t>(w) * 3;
    for (int x = 0; x < w; ++x) {
      if (st[x] == kKept) {
        st[x] = kReady;
        ++known;
        continue;
      }
      if (st[x] != kReady || v[x] == 0 || (hd != nullptr && hd[x] != 0)) continue;
      ++known;
      bool d = false;
      for (int ch = 0; ch < 3; ++ch) {
        const auto q = static_cast<std::size_t>(3 * x + ch);
        d = d || std::abs(int{img[q]} - int{m8[q]}) > int{t8[q]};
      }
      if (!d) continue;
      ++differ;
      // Unseen: classified by frame difference and learnt from its first steady sample, as the background
      // behind the arm is; a person walking through it at this moment is not baked into the model.
      st[x] = kUnseen;
      for (std::size_t ch = 0; ch < 3; ++ch) {
        const std::size_t j = base + 3 * static_cast<std::size_t>(x) + ch;
        mu_[j] = static_cast<float>(img[3 * static_cast<std::size_t>(x) + ch]);
        var_[j] = v0;
        refresh_derived(j);
      }
    }
  }
  return known > 0 && static_cast<double>(differ) <= p_.rebuild_reference_max_mismatch * static_cast<double>(known);
}

void BackgroundModel::relearn(const cv::Mat& bgr, const cv::Mat1b& mask, const cv::Rect& box) noexcept {
  if (bgr.type() != CV_8UC3 || bgr.size() != valid_.size() || mask.size() != valid_.size()) return;
  const cv::Rect r = box & cv::Rect(0, 0, valid_.cols, valid_.rows);
  const float v0 = static_cast<float>(p_.sigma_init * p_.sigma_init);
  for (int y = r.y; y < r.y + r.height; ++y) {
    const std::uint8_t* src = bgr.ptr<std::uint8_t>(y);
    const std::uint8_t* m = mask.ptr<std::uint8_t>(y);
    for (int x = r.x; x < r.x + r.width; ++x) {
      if (m[x] == 0) continue;
      const std::size_t i =
          (static_cast<std::size_t>(y) * static_cast<std::size_t>(valid_.cols) + static_cast<std::size_t>(x)) * 3;
      for (std::size_t ch = 0; ch < 3; ++ch) {
        mu_[i + ch] = static_cast<float>(src[3 * static_cast<std::size_t>(x) + ch]);
        var_[i + ch] = v0;
        refresh_derived(i + ch);
      }
      ev1_(y, x) = 0;
      ev2_(y, x) = 0;
      seen1_(y, x) = static_cast<std::uint8_t>(p_.second_mode_recent);  // mode 1 is what this frame shows
    }
  }
}

void BackgroundModel::add_toggles(const cv::Mat1b& previous, const cv::Mat1b& current, const cv::Rect& box) noexcept {
  if (previous.size() != valid_.size() || current.size() != valid_.size()) return;
  const cv::Rect r = box & cv::Rect(0, 0, valid_.cols, valid_.rows);
  const int step = p_.flicker_step, cap = p_.flicker_cap;
  for (int y = r.y; y < r.y + r.height; ++y) {
    const std::uint8_t* a = previous.ptr<std::uint8_t>(y);
    const std::uint8_t* b = current.ptr<std::uint8_t>(y);
    std::uint8_t* f = flicker_.ptr<std::uint8_t>(y);
    int x = r.x;
#if CV_SIMD128
    // u8 addition saturates at 255 >= cap, so min(cap, f + step) is exact.
    const cv::v_uint8x16 zero = cv::v_setzero_u8(), vstep = cv::v_setall_u8(static_cast<std::uint8_t>(step)),
                         vcap = cv::v_setall_u8(static_cast<std::uint8_t>(cap));
    for (; x + 16 <= r.x + r.width; x += 16) {
      const cv::v_uint8x16 toggled = (cv::v_load(a + x) == zero) ^ (cv::v_load(b + x) == zero);
      if (!cv::v_check_any(toggled)) continue;
      const cv::v_uint8x16 fv = cv::v_load(f + x);
      cv::v_store(f + x, cv::v_select(toggled, cv::v_min(fv + vstep, vcap), fv));
    }
#endif
    for (; x < r.x + r.width; ++x)
      if ((a[x] != 0) != (b[x] != 0)) f[x] = static_cast<std::uint8_t>(std::min(cap, f[x] + step));
  }
}

float BackgroundModel::mean_at(int row, int col, int channel) const noexcept {
  return mu_[(static_cast<std::size_t>(row) * static_cast<std::size_t>(valid_.cols) + static_cast<std::size_t>(col)) *
                 3 +
             static_cast<std::size_t>(channel)];
}
float BackgroundModel::mode2_mean_at(int row, int col, int channel) const noexcept {
  return mu2_[(static_cast<std::size_t>(row) * static_cast<std::size_t>(valid_.cols) + static_cast<std::size_t>(col)) *
                  3 +
              static_cast<std::size_t>(channel)];
}
float BackgroundModel::mode2_variance_at(int row, int col, int channel) const noexcept {
  return var2_[(static_cast<std::size_t>(row) * static_cast<std::size_t>(valid_.cols) + static_cast<std::size_t>(col)) *
                   3 +
               static_cast<std::size_t>(channel)];
}
float BackgroundModel::variance_at(int row, int col, int channel) const noexcept {
  return var_[(static_cast<std::size_t>(row) * static_cast<std::size_t>(valid_.cols) + static_cast<std::size_t>(col)) *
                  3 +
              static_cast<std::size_t>(channel)];
}

Expected<BackgroundStep, BackgroundError> BackgroundModel::process(const cv::Mat& bgr, MonoTime t,
                                                                   const cv::Mat1b& no_update,
                                                                   cv::Mat1b& raw_foreground, const cv::Mat1b& hidden,
                                                                   std::span<const cv::Rect> keep,
                                                                   const cv::Mat1b& keep_pixels) {
  if (bgr.type() != CV_8UC3) return unexpected(BackgroundError::kBadImageType);
  if (bgr.size() != valid_.size()) return unexpected(BackgroundError::kBadImageSize);
  if (!no_update.empty() && (no_update.type() != CV_8UC1 || no_update.size() != valid_.size()))
    return unexpected(BackgroundError::kBadMask);
  if (!keep_pixels.empty() && (keep_pixels.type() != CV_8UC1 || keep_pixels.size() != valid_.size()))
    return unexpected(BackgroundError::kBadMask);
  if (!hidden.empty() && (hidden.type() != CV_8UC1 || hidden.size() != valid_.size()))
    return unexpected(BackgroundError::kBadMask);
  if (initialised_ && !(t > last_t_)) return unexpected(BackgroundError::kTimeNotIncreasing);
  const int h = valid_.rows, w = valid_.cols;
  raw_foreground.create(h, w);  // no-op once allocated at this size

  BackgroundStep step;
  step.valid_pixels = valid_count_;
  if (!initialised_) {
    frame_index_ = 0;
    if (have_reference_ && start_from_reference(bgr, t, hidden)) {
      // Classified against the reference at once; rejected below like any global change when the scene
      // differs from it too much.
      raw_foreground.setTo(0);
      step.from_reference = true;
    } else {
      initialise(bgr, t, hidden, {});
      raw_foreground.setTo(0);
      last_t_ = t;
      step.first_frame = true;
      step.phase = phase_;
      return step;
    }
  } else {
    ++frame_index_;
    if (return_due_ && have_kept_) {
      // The sweep found the kept model explaining the scene (return_check_frames): this frame is classified
      // against it.
      return_to_kept_model(bgr, t);
      step.returned_to_previous = true;
    }
  }
  step.phase = phase_;

  const auto stride = static_cast<std::uint64_t>(p_.update_row_stride);
  const auto group = static_cast<std::size_t>(frame_index_ % stride);
  PassConstants c;
  c.detecting = phase_ == BackgroundPhase::kDetecting;
  c.update = true;
  {
    double dt = seconds(t - group_last_update_[group]);
    // At most the nominal interval of the frames since this group's last update (nominal_frame_interval_s).
    if (p_.nominal_frame_interval_s > 0.0)
      dt = std::min(dt, p_.nominal_frame_interval_s * static_cast<double>(p_.update_row_stride));
    const double tau = c.detecting ? p_.time_constant_s : p_.build_time_constant_s;
    // Exact exponential forgetting over the time since this row group last learnt; the first samples after a
    // (re)initialisation average cumulatively, so the model is not dominated by its first frame.
    const double rate_time = 1.0 - std::exp(-dt / tau);
    const double rate_count = 1.0 / (static_cast<double>(group_updates_[group]) + 2.0);
    c.rate = static_cast<float>(std::max(rate_time, rate_count));
    c.rate_ready = static_cast<float>(1.0 - std::exp(-dt / p_.time_constant_s));
  }
  c.var_init = static_cast<float>(p_.sigma_init * p_.sigma_init);
  const double clip = p_.variance_clip * p_.k_sigma;
  c.clip2 = static_cast<float>(clip * clip);
  c.var_lo = static_cast<float>(p_.sigma_floor * p_.sigma_floor);
  c.var_hi = static_cast<float>(p_.sigma_max * p_.sigma_max);
  c.k = static_cast<float>(p_.k_sigma);
  c.kd = static_cast<float>(p_.k_sigma * p_.frame_diff_scale);
  c.flicker_cap = static_cast<std::uint8_t>(p_.flicker_cap);
  c.flicker_dynamic = static_cast<std::uint8_t>(p_.flicker_dynamic);
  c.mature = static_cast<std::uint8_t>(p_.mature_updates);
  c.k2 = c.k * c.k;
  c.mode_step = static_cast<std::uint8_t>(p_.second_mode_step);
  c.mode_bg = static_cast<std::uint8_t>(p_.second_mode_background);
  c.mode_cap = static_cast<std::uint8_t>(p_.second_mode_cap);
  c.mode_recent = static_cast<std::uint8_t>(p_.second_mode_recent);
  c.sep2 = static_cast<float>(p_.second_mode_separation * p_.k_sigma * p_.second_mode_separation * p_.k_sigma);
  c.var2_init = static_cast<float>(p_.second_mode_sigma_init * p_.second_mode_sigma_init);

  int row_min = -1, row_max = -1, col_min = w, col_max = -1;
  std::uint32_t changed_all = 0;
  // The ring slot of frame (n - lag) is overwritten by frame n.
  cv::Mat& prev = ring_[static_cast<std::size_t>(frame_index_ % ring_.size())];
  for (int y = 0; y < h; ++y) {
    PassConstants rc = c;
    rc.update = static_cast<std::size_t>(y) % static_cast<std::size_t>(stride) == group;
    RowResult rr;
    const std::size_t base = static_cast<std::size_t>(y) * static_cast<std::size_t>(w) * 3;
    rc.decay_flicker = rc.update && (frame_index_ / stride) % static_cast<std::uint64_t>(kFlickerDecayUpdates) == 0;
    process_row(w, bgr.ptr<std::uint8_t>(y), prev.ptr<std::uint8_t>(y), mean8_.ptr<std::uint8_t>(y),
                thr8_.ptr<std::uint8_t>(y), thrd8_.ptr<std::uint8_t>(y), valid_.ptr<std::uint8_t>(y),
                no_update.empty() ? nullptr : no_update.ptr<std::uint8_t>(y), raw_foreground.ptr<std::uint8_t>(y),
                flicker_.ptr<std::uint8_t>(y), flicker_floor_.ptr<std::uint8_t>(y), state_.ptr<std::uint8_t>(y),
                age_.ptr<std::uint8_t>(y), mu_.data() + base, var_.data() + base,
                ModeRow{mu2_.data() + base, var2_.data() + base, ev1_.ptr<std::uint8_t>(y), ev2_.ptr<std::uint8_t>(y),
                        seen1_.ptr<std::uint8_t>(y)},
                rc, rr);
    step.changed_pixels += rr.changed;
    step.background_pixels += rr.background;
    changed_all += rr.changed_all;
    if (rr.foreground > 0) {
      step.foreground_pixels += rr.foreground;
      if (row_min < 0) row_min = y;
      row_max = y;
      col_min = std::min(col_min, rr.col_min);
      col_max = std::max(col_max, rr.col_max);
    }
  }
  group_last_update_[group] = t;
  ++group_updates_[group];
  last_t_ = t;

  // Frame level: the share of changed pixels is taken over the pixels believed background (outside the caller's
  // foreground and tracks), so a person filling much of the view is not mistaken for a change of light. When
  // almost nothing is believed background, all valid pixels are used.
  const bool enough_background =
      static_cast<double>(step.background_pixels) >= p_.min_background_share * static_cast<double>(valid_count_);
  const double changed = static_cast<double>(enough_background ? step.changed_pixels : changed_all);
  const double base =
      enough_background ? static_cast<double>(step.background_pixels) : static_cast<double>(valid_count_);
  if (changed > p_.global_change_fraction * base) {
    // Global illumination change: everything learnt so far describes another light. Rebuild from this frame,
    // carrying the regions the caller still tracks. A reference that does not match the scene at start-up is
    // dropped the same way (and the frame, having nothing valid to compare with, is a first frame).
    raw_foreground.setTo(0);
    restart_sweep();  // the scene changed again: counts from before say nothing about it
    if (step.from_reference) {
      flicker_floor_.setTo(0);  // the reference is not of this scene: nothing learnt from it
      initialise(bgr, t, hidden, {});
      step.from_reference = false;
      step.first_frame = true;
      step.reference_rejected = true;
    } else {
      step.global_change = true;
      // Global changes are rare, so the full passes below (the kept model's test, a copy) are affordable here.
      if (p_.return_to_previous_model && have_kept_ && kept_model_explains(bgr, no_update, hidden)) {
        return_to_kept_model(bgr, t);
        step.returned_to_previous = true;
        step.foreground_pixels = 0;
        step.foreground_box = cv::Rect();
        return step;
      }
      // Keep the model of the scene before this change if it was complete (phase 2); otherwise the one kept at
      // an earlier change stays (a change during a rebuild: the cover's dark frames then the uncovered scene).
      if (p_.return_to_previous_model && phase_ == BackgroundPhase::kDetecting) keep_model();
      // The reference, if it explains the new frame under one gain, is a better start than the frame itself
      // (see rebuild_reference_max_mismatch).
      const bool from_ref = have_reference_ && p_.rebuild_reference_max_mismatch > 0.0 &&
                            start_from_reference(bgr, t, hidden) && blend_reference_with_frame(bgr, hidden, keep);
      if (!from_ref) initialise(bgr, t, hidden, keep, keep_pixels);
      step.rebuilt_from_reference = from_ref;
    }
    step.foreground_pixels = 0;
    step.foreground_box = cv::Rect();
    return step;
  }
  if (row_min >= 0) step.foreground_box = cv::Rect(col_min, row_min, col_max - col_min + 1, row_max - row_min + 1);
  if (p_.return_to_previous_model && have_kept_ && p_.return_check_frames > 0) {
    // A slice of the kept model's test per frame (1 / return_check_frames of the rows): no frame pays a full pass.
    const int rows = (h + p_.return_check_frames - 1) / p_.return_check_frames;
    const int y1 = std::min(h, sweep_row_ + rows);
    count_kept(bgr, no_update, hidden, sweep_row_, y1, sweep_);
    sweep_row_ = y1;
    if (sweep_row_ >= h) {
      const bool explains = kept_counts_explain(sweep_);
      restart_sweep();
      return_due_ = explains;
    }
  }
  if (phase_ == BackgroundPhase::kBuilding && seconds(t - phase_start_) >= p_.build_duration_s)
    phase_ = BackgroundPhase::kDetecting;
  return step;
}

}  // namespace safetyd::vision

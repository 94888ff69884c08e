#include "vision/blobs.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace safetyd::vision {

const char* to_string(BlobError e) noexcept {
  switch (e) {
    case BlobError::kBadParams:
      return "blobs: parameter out of range";
    case BlobError::kBadInput:
      return "blobs: mask, frame or robot mask of the wrong type or size";
    case BlobError::kTooManyRuns:
      return "blobs: too many foreground runs (mask is noise)";
    case BlobError::kTooManyComponents:
      return "blobs: too many connected components";
    case BlobError::kTooManyBlobs:
      return "blobs: too many blobs after merging";
  }
  return "blobs: unknown error";
}

bool BlobParams::valid() const noexcept {
  return min_area_px >= 1 && max_area_px >= min_area_px && merge_gap_px >= -1 && merge_gap_px <= 256 &&
         std::isfinite(merge_colour_distance) && merge_colour_distance >= 0.0 && merge_fragment_ratio >= 0.0 &&
         merge_fragment_ratio <= 1.0 && robot_fraction > 0.0 && robot_fraction <= 1.0 &&
         std::isfinite(fill_holes_max_share) && fill_holes_max_share >= 0.0;
}

Expected<BlobExtractor, BlobError> BlobExtractor::create(cv::Size size, const BlobParams& params) {
  if (!params.valid()) return unexpected(BlobError::kBadParams);
  if (size.width <= 0 || size.height <= 0 || size.width > 32767 || size.height > 32767)
    return unexpected(BlobError::kBadInput);
  BlobExtractor b;
  b.p_ = params;
  b.size_ = size;
  b.runs_.resize(kMaxRuns);
  b.parent_.resize(kMaxRuns);
  b.run_comp_.resize(kMaxRuns);
  b.comps_.resize(kMaxComponents);
  b.comp_blob_.resize(kMaxComponents);
  b.merge_parent_.resize(kMaxComponents);
  const auto pixels = static_cast<std::size_t>(size.width) * static_cast<std::size_t>(size.height);
  b.mark_.assign(pixels, 0);
  b.queue_.resize(pixels);
  return b;
}

std::uint32_t BlobExtractor::find(std::uint32_t i) noexcept {
  while (parent_[i] != i) {
    parent_[i] = parent_[parent_[i]];  // path halving
    i = parent_[i];
  }
  return i;
}

namespace {

// First nonzero byte at or after x (before end), or end.
inline int next_set(const std::uint8_t* p, int x, int end) noexcept {
  while (x < end && (reinterpret_cast<std::uintptr_t>(p + x) & 7u) != 0) {
    if (p[x] != 0) return x;
    ++x;
  }
  while (x + 8 <= end) {
    std::uint64_t word;
    std::memcpy(&word, p + x, 8);
    if (word != 0) break;
    x += 8;
  }
  while (x < end && p[x] == 0) ++x;
  return x;
}
inline int next_clear(const std::uint8_t* p, int x, int end) noexcept {
  while (x < end && p[x] != 0) ++x;
  return x;
}

// Extremes: 0 min x, 1 max x, 2 min y, 3 max y, 4 min x+y, 5 max x+y, 6 min x-y, 7 max x-y.
inline void add_extreme(std::array<cv::Point, 8>& e, const cv::Point& p, bool first) noexcept {
  if (first) {
    e.fill(p);
    return;
  }
  if (p.x < e[0].x) e[0] = p;
  if (p.x > e[1].x) e[1] = p;
  if (p.y < e[2].y) e[2] = p;
  if (p.y > e[3].y) e[3] = p;
  if (p.x + p.y < e[4].x + e[4].y) e[4] = p;
  if (p.x + p.y > e[5].x + e[5].y) e[5] = p;
  if (p.x - p.y < e[6].x - e[6].y) e[6] = p;
  if (p.x - p.y > e[7].x - e[7].y) e[7] = p;
}
inline void merge_extremes(std::array<cv::Point, 8>& d, const std::array<cv::Point, 8>& s) noexcept {
  for (const cv::Point& p : s) add_extreme(d, p, false);
}

inline int rect_gap(const cv::Rect& a, const cv::Rect& b) noexcept {
  const int gx = std::max({0, b.x - (a.x + a.width), a.x - (b.x + b.width)});
  const int gy = std::max({0, b.y - (a.y + a.height), a.y - (b.y + b.height)});
  return std::max(gx, gy);
}

}  // namespace

Expected<void, BlobError> BlobExtractor::extract(const cv::Mat1b& mask, const cv::Rect& box_in, const cv::Mat& bgr,
                                                 const cv::Mat1b& robot) {
  blobs_.clear();
  nruns_ = 0;
  components_ = 0;
  if (mask.size() != size_ || mask.type() != CV_8UC1 || bgr.size() != size_ || bgr.type() != CV_8UC3 ||
      (!robot.empty() && (robot.size() != size_ || robot.type() != CV_8UC1)))
    return unexpected(BlobError::kBadInput);
  const cv::Rect box = box_in & cv::Rect(0, 0, size_.width, size_.height);
  if (box.empty()) return {};

  // 1. Runs and their union-find (8-connectivity).
  std::size_t prev_begin = 0, prev_end = 0;
  for (int y = box.y; y < box.y + box.height; ++y) {
    const std::uint8_t* m = mask.ptr<std::uint8_t>(y);
    const std::size_t row_begin = nruns_;
    std::size_t p = prev_begin;
    int x = box.x;
    const int end = box.x + box.width;
    while (true) {
      x = next_set(m, x, end);
      if (x >= end) break;
      const int x1 = next_clear(m, x, end);
      if (nruns_ == kMaxRuns) return unexpected(BlobError::kTooManyRuns);
      const auto id = static_cast<std::uint32_t>(nruns_);
      runs_[nruns_] = Run{y, x, x1};
      parent_[nruns_] = id;
      ++nruns_;
      // Previous-row runs touching [x - 1, x1] (8-connected).
      while (p < prev_end && runs_[p].x1 < x) ++p;
      for (std::size_t q = p; q < prev_end && runs_[q].x0 <= x1; ++q) {
        const std::uint32_t ra = find(static_cast<std::uint32_t>(q)), rb = find(id);
        if (ra < rb)
          parent_[rb] = ra;
        else if (rb < ra)
          parent_[ra] = rb;
      }
      x = x1;
    }
    prev_begin = row_begin;
    prev_end = nruns_;
  }

  // 2. Components: roots are the smallest run index of their set, so they are met first.
  for (std::size_t i = 0; i < nruns_; ++i) {
    const std::uint32_t r = find(static_cast<std::uint32_t>(i));
    if (r == i) {
      if (components_ == kMaxComponents) return unexpected(BlobError::kTooManyComponents);
      comps_[components_] = Component{};
      run_comp_[i] = static_cast<std::uint16_t>(components_++);
    } else {
      run_comp_[i] = run_comp_[r];
    }
    Component& c = comps_[run_comp_[i]];
    const Run& run = runs_[i];
    const std::uint8_t* img = bgr.ptr<std::uint8_t>(run.y);
    const std::uint8_t* rob = robot.empty() ? nullptr : robot.ptr<std::uint8_t>(run.y);
    c.fx0 = c.fx1 < 0 ? run.x0 : std::min(c.fx0, run.x0);
    c.fy0 = c.fx1 < 0 ? run.y : c.fy0;
    c.fx1 = std::max(c.fx1, run.x1 - 1);
    c.fy1 = run.y;
    int own0 = -1, own1 = -1, own = 0;
    std::int64_t sx = 0;
    for (int x = run.x0; x < run.x1; ++x) {
      if (rob != nullptr && rob[x] != 0) {
        ++c.robot_area;
        continue;
      }
      const auto xi = 3 * static_cast<std::size_t>(x);
      c.sbgr[0] += img[xi];
      c.sbgr[1] += img[xi + 1];
      c.sbgr[2] += img[xi + 2];
      sx += x;
      ++own;
      if (own0 < 0) own0 = x;
      own1 = x;
    }
    if (own > 0) {
      add_extreme(c.ext, cv::Point(own0, run.y), c.area == 0);
      add_extreme(c.ext, cv::Point(own1, run.y), false);
      if (c.area == 0) {
        c.x0 = own0;
        c.y0 = run.y;
        c.x1 = own1;
      } else {
        c.x0 = std::min(c.x0, own0);
        c.x1 = std::max(c.x1, own1);
      }
      c.y1 = run.y;
      c.area += own;
      c.sx += sx;
      c.sy += static_cast<std::int64_t>(run.y) * own;
    }
  }

  // 3. Class and merge (union-find over components, smallest index as root).
  const auto nc = components_;
  const auto is_robot = [&](const Component& c) {
    return static_cast<double>(c.robot_area) >= p_.robot_fraction * static_cast<double>(c.area + c.robot_area);
  };
  const auto own_box = [&](const Component& c) {
    return is_robot(c) ? cv::Rect(c.fx0, c.fy0, c.fx1 - c.fx0 + 1, c.fy1 - c.fy0 + 1)
                       : cv::Rect(c.x0, c.y0, c.x1 - c.x0 + 1, c.y1 - c.y0 + 1);
  };
  const auto mean = [](const Component& c, std::size_t ch) {
    return c.area > 0 ? static_cast<double>(c.sbgr[ch]) / c.area : 0.0;
  };
  for (std::size_t i = 0; i < nc; ++i) merge_parent_[i] = static_cast<std::uint16_t>(i);
  const auto root = [&](std::size_t i) {
    while (merge_parent_[i] != i) i = merge_parent_[i];
    return i;
  };
  for (std::size_t i = 0; i < nc && p_.merge_gap_px >= 0; ++i) {
    const Component& a = comps_[i];
    const bool ra = is_robot(a);
    const cv::Rect ba = own_box(a);
    for (std::size_t j = i + 1; j < nc; ++j) {
      const Component& b = comps_[j];
      if (is_robot(b) != ra) continue;
      if (rect_gap(ba, own_box(b)) > p_.merge_gap_px) continue;
      const double na = ra ? a.area + a.robot_area : a.area, nb = ra ? b.area + b.robot_area : b.area;
      bool merge = std::min(na, nb) <= p_.merge_fragment_ratio * std::max(na, nb);
      if (!merge && !ra) {
        double d2 = 0;
        for (std::size_t ch = 0; ch < 3; ++ch) d2 += (mean(a, ch) - mean(b, ch)) * (mean(a, ch) - mean(b, ch));
        merge = d2 <= p_.merge_colour_distance * p_.merge_colour_distance;
      }
      if (merge || ra) {  // robot fragments always merge when close: one arm
        const std::size_t x = root(i), y = root(j);
        if (x < y)
          merge_parent_[y] = static_cast<std::uint16_t>(x);
        else if (y < x)
          merge_parent_[x] = static_cast<std::uint16_t>(y);
      }
    }
  }
  // Sum merged components into their root.
  for (std::size_t i = 0; i < nc; ++i) comp_blob_[i] = -1;
  for (std::size_t i = 0; i < nc; ++i) {
    const std::size_t r = root(i);
    if (r == i) continue;
    Component& d = comps_[r];
    const Component& s = comps_[i];
    if (s.area > 0) {
      if (d.area == 0) {
        d.x0 = s.x0, d.y0 = s.y0, d.x1 = s.x1, d.y1 = s.y1;
        d.ext = s.ext;
      } else {
        merge_extremes(d.ext, s.ext);
        d.x0 = std::min(d.x0, s.x0), d.y0 = std::min(d.y0, s.y0);
        d.x1 = std::max(d.x1, s.x1), d.y1 = std::max(d.y1, s.y1);
      }
    }
    d.fx0 = std::min(d.fx0, s.fx0), d.fy0 = std::min(d.fy0, s.fy0);
    d.fx1 = std::max(d.fx1, s.fx1), d.fy1 = std::max(d.fy1, s.fy1);
    d.area += s.area;
    d.robot_area += s.robot_area;
    d.sx += s.sx, d.sy += s.sy;
    for (std::size_t ch = 0; ch < 3; ++ch) d.sbgr[ch] += s.sbgr[ch];
    comp_blob_[i] = -2;  // resolved below through the root
  }
  // 4. Blobs with size limits.
  std::array<std::uint16_t, kMaxComponents> count{};
  for (std::size_t i = 0; i < nc; ++i) ++count[root(i)];
  for (std::size_t i = 0; i < nc; ++i) {
    if (root(i) != i) continue;
    const Component& c = comps_[i];
    const bool robot_blob = is_robot(c);
    const std::int32_t size = robot_blob ? c.area + c.robot_area : c.area;
    if (size < p_.min_area_px) continue;
    Blob b;
    b.cls = robot_blob ? BlobClass::kRobot : BlobClass::kPerson;
    b.area = c.area;
    b.robot_area = c.robot_area;
    const cv::Rect full(c.fx0, c.fy0, c.fx1 - c.fx0 + 1, c.fy1 - c.fy0 + 1);
    b.box = (robot_blob || c.area == 0) ? full : cv::Rect(c.x0, c.y0, c.x1 - c.x0 + 1, c.y1 - c.y0 + 1);
    if (c.area > 0) {
      b.centroid = cv::Point2f(static_cast<float>(static_cast<double>(c.sx) / c.area),
                               static_cast<float>(static_cast<double>(c.sy) / c.area));
      for (std::size_t ch = 0; ch < 3; ++ch) b.mean_bgr[ch] = static_cast<float>(mean(c, ch));
      b.extremes = c.ext;
    } else {
      b.extremes = {cv::Point(full.x, full.y),
                    cv::Point(full.x + full.width - 1, full.y),
                    cv::Point(full.x, full.y + full.height - 1),
                    cv::Point(full.x + full.width - 1, full.y + full.height - 1),
                    cv::Point(full.x, full.y),
                    cv::Point(full.x, full.y),
                    cv::Point(full.x, full.y),
                    cv::Point(full.x, full.y)};
      b.centroid = cv::Point2f(static_cast<float>(full.x) + 0.5f * static_cast<float>(full.width),
                               static_cast<float>(full.y) + 0.5f * static_cast<float>(full.height));
    }
    b.components = count[i];
    b.oversized = size > p_.max_area_px;
    if (!blobs_.push_back(b)) return unexpected(BlobError::kTooManyBlobs);
    full_boxes_[blobs_.size() - 1] = full;
    comp_blob_[i] = static_cast<std::int16_t>(blobs_.size() - 1);
  }
  for (std::size_t i = 0; i < nc; ++i)
    if (comp_blob_[i] == -2) comp_blob_[i] = comp_blob_[root(i)];
  return {};
}

void BlobExtractor::render(cv::Mat1b& out, const cv::Mat1b& robot) noexcept {
  if (out.size() != size_ || out.type() != CV_8UC1) {
    out.create(size_);
    out.setTo(0);
  } else if (!rendered_.empty()) {
    out(rendered_ & cv::Rect(0, 0, size_.width, size_.height)).setTo(0);
  }
  rendered_ = cv::Rect();
  for (std::size_t b = 0; b < blobs_.size(); ++b)
    if (!blobs_[b].suppressed) rendered_ |= full_boxes_[b];
  const bool have_robot = !robot.empty() && robot.size() == size_;
  for (std::size_t i = 0; i < nruns_; ++i) {
    const std::int16_t b = comp_blob_[run_comp_[i]];
    if (b < 0 || blobs_[static_cast<std::size_t>(b)].suppressed) continue;
    const Run& r = runs_[i];
    std::uint8_t* o = out.ptr<std::uint8_t>(r.y);
    const auto x0 = static_cast<std::size_t>(r.x0), n = static_cast<std::size_t>(r.x1 - r.x0);
    if (blobs_[static_cast<std::size_t>(b)].cls == BlobClass::kRobot) {
      std::memset(o + x0, 128, n);
    } else if (!have_robot) {
      std::memset(o + x0, 255, n);
    } else {
      const std::uint8_t* rob = robot.ptr<std::uint8_t>(r.y);
      for (int x = r.x0; x < r.x1; ++x) o[x] = rob[x] != 0 ? 128 : 255;
    }
  }
  filled_ = 0;
  if (p_.fill_holes_max_share > 0.0 && out.isContinuous()) {
    const cv::Rect all(0, 0, size_.width, size_.height);
    for (std::size_t b = 0; b < blobs_.size(); ++b) {
      const Blob& bl = blobs_[b];
      if (bl.suppressed || bl.cls != BlobClass::kPerson) continue;
      const cv::Rect box = bl.box & all;
      if (box.width > 2 && box.height > 2) fill_holes(out, box, bl.area, robot);
    }
  }
}

// Flood fill (4-connectivity, the dual of the blobs' 8-connectivity) inside `box`: first the background reachable
// from the box's edge, then each remaining background region, filled when small enough and outside the robot.
void BlobExtractor::fill_holes(cv::Mat1b& out, const cv::Rect& box, std::int32_t area,
                               const cv::Mat1b& robot) noexcept {
  const int w = size_.width;
  const int x0 = box.x, y0 = box.y, x1 = box.x + box.width, y1 = box.y + box.height;
  std::uint8_t* o = out.data;
  std::uint8_t* mk = mark_.data();
  std::int32_t* q = queue_.data();
  const auto at = [w](int x, int y) {
    return static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x);
  };
  // The queue holds (y << 16) | x (create() bounds both by 32767): no division per pixel to recover them.
  const auto pack = [](int x, int y) { return static_cast<std::int32_t>((y << 16) | x); };
  // Flood from the queued seeds [0, n); returns the number of pixels marked `label` (all stay in q[0..n)).
  const auto flood = [&](std::size_t n, std::uint8_t label) {
    for (std::size_t head = 0; head < n; ++head) {
      const int x = q[head] & 0xFFFF, y = q[head] >> 16;
      const int nx[4] = {x - 1, x + 1, x, x};
      const int ny[4] = {y, y, y - 1, y + 1};
      for (int k = 0; k < 4; ++k) {
        if (nx[k] < x0 || nx[k] >= x1 || ny[k] < y0 || ny[k] >= y1) continue;
        const std::size_t j = at(nx[k], ny[k]);
        if (o[j] != 0 || mk[j] != 0) continue;
        mk[j] = label;
        q[n++] = pack(nx[k], ny[k]);
      }
    }
    return n;
  };
  std::size_t n = 0;
  const auto seed = [&](int x, int y) {
    const std::size_t j = at(x, y);
    if (o[j] != 0 || mk[j] != 0) return;
    mk[j] = 1;
    q[n++] = pack(x, y);
  };
  for (int x = x0; x < x1; ++x) {
    seed(x, y0);
    seed(x, y1 - 1);
  }
  for (int y = y0; y < y1; ++y) {
    seed(x0, y);
    seed(x1 - 1, y);
  }
  flood(n, 1);
  const auto max_hole = static_cast<std::size_t>(p_.fill_holes_max_share * static_cast<double>(area));
  const bool have_robot = !robot.empty() && robot.size() == size_;
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) {
      const std::size_t j = at(x, y);
      if (o[j] != 0 || mk[j] != 0) continue;
      mk[j] = 2;
      q[0] = pack(x, y);
      const std::size_t hole = flood(1, 2);
      if (hole > max_hole) continue;
      for (std::size_t k = 0; k < hole; ++k) {
        const int hx = q[k] & 0xFFFF, hy = q[k] >> 16;
        if (have_robot && robot.ptr<std::uint8_t>(hy)[hx] != 0) continue;  // robot pixels are never a person's
        o[at(hx, hy)] = 255;
        ++filled_;
      }
    }
  }
  for (int y = y0; y < y1; ++y) std::memset(mk + at(x0, y), 0, static_cast<std::size_t>(x1 - x0));
}

void BlobExtractor::render_blob(std::size_t i, cv::Mat1b& out) const noexcept {
  if (i >= blobs_.size() || out.size() != size_) return;
  for (std::size_t k = 0; k < nruns_; ++k) {
    if (comp_blob_[run_comp_[k]] != static_cast<std::int16_t>(i)) continue;
    const Run& r = runs_[k];
    std::memset(out.ptr<std::uint8_t>(r.y) + r.x0, 255, static_cast<std::size_t>(r.x1 - r.x0));
  }
}

}  // namespace safetyd::vision

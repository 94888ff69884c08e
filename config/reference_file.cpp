#include "config/reference_file.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "config/daemon_config.hpp"

namespace safetyd::config {

namespace {

constexpr char kMagic[8] = {'S', 'A', 'F', 'E', 'T', 'Y', 'D', 'R'};
constexpr std::uint32_t kMaxName = 64;
constexpr int kMaxSide = 8192;

ReferenceError err(ReferenceErrc c, std::string m) { return ReferenceError{c, std::move(m)}; }

template <typename T>
void put(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}

class Reader {
 public:
  explicit Reader(const std::string& b) : b_(b) {}
  template <typename T>
  bool get(T& v) {
    if (b_.size() - pos_ < sizeof v) return false;
    std::memcpy(&v, b_.data() + pos_, sizeof v);
    pos_ += sizeof v;
    return true;
  }
  bool bytes(void* dst, std::size_t n) {
    if (b_.size() - pos_ < n) return false;
    std::memcpy(dst, b_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  [[nodiscard]] std::size_t pos() const { return pos_; }

 private:
  const std::string& b_;
  std::size_t pos_ = 0;
};

}  // namespace

const char* to_string(ReferenceErrc e) noexcept {
  switch (e) {
    case ReferenceErrc::kIo: return "cannot read or write the file";
    case ReferenceErrc::kCorrupt: return "corrupt (length, magic or checksum)";
    case ReferenceErrc::kVersion: return "unsupported version";
    case ReferenceErrc::kSize: return "image size differs from the cameras'";
    case ReferenceErrc::kCalibration: return "recorded with another calibration";
    case ReferenceErrc::kBadContent: return "values out of range";
  }
  return "unknown";
}

std::uint32_t rig_checksum(const vision::StereoRig& rig) noexcept {
  std::array<double, 2 * 28> v{};
  std::size_t n = 0;
  for (const auto& cam : rig.cameras) {
    const auto& m = cam.model.params();
    for (double x : {m.fx, m.fy, m.cx, m.cy, m.k[0], m.k[1], m.k[2], m.k[3], static_cast<double>(m.width),
                     static_cast<double>(m.height), m.max_incidence})
      v[n++] = x;
    const Eigen::Matrix4d T = cam.T_robot_camera.matrix();
    for (int i = 0; i < 16; ++i) v[n++] = T.data()[i];
  }
  const std::uint64_t c =
      fnv1a64(std::string_view(reinterpret_cast<const char*>(v.data()), n * sizeof(double)));
  return static_cast<std::uint32_t>(c ^ (c >> 32));
}

Expected<void, ReferenceError> save_reference(const std::string& path, const CommissioningReference& r) {
  if (r.width <= 0 || r.height <= 0 || r.width > kMaxSide || r.height > kMaxSide)
    return unexpected(err(ReferenceErrc::kSize, path + ": bad image size"));
  const cv::Size size(r.width, r.height);
  std::string out;
  out.append(kMagic, sizeof kMagic);
  put(out, r.version);
  put(out, static_cast<std::uint32_t>(r.width));
  put(out, static_cast<std::uint32_t>(r.height));
  put(out, r.calibration_checksum);
  put(out, r.created_unix_s);
  put(out, r.frames);
  for (const CameraReference& c : r.cameras) {
    if (c.mean.type() != CV_32FC3 || c.sigma.type() != CV_32FC3 || c.mean.size() != size || c.sigma.size() != size ||
        c.known.size() != size || c.name.size() > kMaxName)
      return unexpected(err(ReferenceErrc::kBadContent, path + ": camera '" + c.name + "' has wrong matrices"));
    put(out, static_cast<std::uint32_t>(c.name.size()));
    out += c.name;
    const cv::Mat m = c.mean.isContinuous() ? c.mean : c.mean.clone();
    const cv::Mat s = c.sigma.isContinuous() ? c.sigma : c.sigma.clone();
    const cv::Mat1b k = c.known.isContinuous() ? c.known : c.known.clone();
    out.append(reinterpret_cast<const char*>(m.data), m.total() * m.elemSize());
    out.append(reinterpret_cast<const char*>(s.data), s.total() * s.elemSize());
    out.append(reinterpret_cast<const char*>(k.data), k.total());
  }
  put(out, fnv1a64(out));
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) return unexpected(err(ReferenceErrc::kIo, path + ": cannot open for writing"));
  f.write(out.data(), static_cast<std::streamsize>(out.size()));
  f.close();
  if (!f) return unexpected(err(ReferenceErrc::kIo, path + ": write failed"));
  return {};
}

Expected<CommissioningReference, ReferenceError> parse_reference(const std::string& b,
                                                                const ReferenceExpectation& expect,
                                                                const std::string& name) {
  const std::string where = "commissioning reference " + name + ": ";
  if (b.size() < sizeof kMagic + 8 || std::memcmp(b.data(), kMagic, sizeof kMagic) != 0)
    return unexpected(err(ReferenceErrc::kCorrupt, where + "not a safetyd reference file (magic)"));
  std::uint64_t stored = 0;
  std::memcpy(&stored, b.data() + b.size() - sizeof stored, sizeof stored);
  if (fnv1a64(std::string_view(b.data(), b.size() - sizeof stored)) != stored)
    return unexpected(err(ReferenceErrc::kCorrupt, where + "checksum mismatch (file damaged or truncated)"));
  Reader rd(b);
  char magic[8];
  CommissioningReference r;
  std::uint32_t w = 0, h = 0;
  if (!rd.bytes(magic, sizeof magic) || !rd.get(r.version) || !rd.get(w) || !rd.get(h) ||
      !rd.get(r.calibration_checksum) || !rd.get(r.created_unix_s) || !rd.get(r.frames))
    return unexpected(err(ReferenceErrc::kCorrupt, where + "truncated header"));
  if (r.version != kReferenceVersion)
    return unexpected(err(ReferenceErrc::kVersion, where + "version " + std::to_string(r.version) + ", this safetyd reads " +
                                                       std::to_string(kReferenceVersion)));
  if (static_cast<int>(w) != expect.width || static_cast<int>(h) != expect.height)
    return unexpected(err(ReferenceErrc::kSize, where + "recorded at " + std::to_string(w) + "x" + std::to_string(h) +
                                                    ", the cameras give " + std::to_string(expect.width) + "x" +
                                                    std::to_string(expect.height) + ": record it again"));
  if (r.calibration_checksum != expect.calibration_checksum) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "calibration checksum 0x%08x, the rig in use has 0x%08x",
                  r.calibration_checksum, expect.calibration_checksum);
    return unexpected(err(ReferenceErrc::kCalibration,
                          where + buf + " (cameras recalibrated or moved): record it again"));
  }
  r.width = expect.width;
  r.height = expect.height;
  const std::size_t px = static_cast<std::size_t>(w) * h;
  for (CameraReference& c : r.cameras) {
    std::uint32_t nl = 0;
    if (!rd.get(nl) || nl > kMaxName) return unexpected(err(ReferenceErrc::kCorrupt, where + "bad camera name"));
    c.name.resize(nl);
    if (!rd.bytes(c.name.data(), nl)) return unexpected(err(ReferenceErrc::kCorrupt, where + "truncated"));
    c.mean = cv::Mat(expect.height, expect.width, CV_32FC3);
    c.sigma = cv::Mat(expect.height, expect.width, CV_32FC3);
    c.known = cv::Mat1b(expect.height, expect.width);
    if (!rd.bytes(c.mean.data, px * 3 * sizeof(float)) || !rd.bytes(c.sigma.data, px * 3 * sizeof(float)) ||
        !rd.bytes(c.known.data, px))
      return unexpected(err(ReferenceErrc::kCorrupt, where + "truncated camera data"));
    const float* m = c.mean.ptr<float>();
    const float* s = c.sigma.ptr<float>();
    for (std::size_t i = 0; i < px * 3; ++i) {
      if (!(std::isfinite(m[i]) && m[i] >= 0.f && m[i] <= 255.f && std::isfinite(s[i]) && s[i] >= 0.f &&
            s[i] <= 255.f))
        return unexpected(err(ReferenceErrc::kBadContent,
                              where + "camera '" + c.name + "': mean or sigma not finite or outside 0..255"));
    }
    for (std::size_t i = 0; i < px; ++i)
      if (c.known.data[i] != 0 && c.known.data[i] != 255)
        return unexpected(err(ReferenceErrc::kBadContent, where + "camera '" + c.name + "': known mask not 0/255"));
  }
  if (rd.pos() + sizeof stored != b.size())
    return unexpected(err(ReferenceErrc::kCorrupt, where + "trailing bytes after the camera data"));
  return r;
}

Expected<CommissioningReference, ReferenceError> load_reference(const std::string& path,
                                                               const ReferenceExpectation& expect) {
  if (expect.width <= 0 || expect.height <= 0 || expect.width > kMaxSide || expect.height > kMaxSide)
    return unexpected(err(ReferenceErrc::kSize, path + ": bad expected image size"));
  std::ifstream f(path, std::ios::binary);
  if (!f) return unexpected(err(ReferenceErrc::kIo, "commissioning reference " + path + ": cannot open"));
  // Never read more than a reference of the expected size can be (a huge or wrong file is refused unread).
  const std::size_t px = static_cast<std::size_t>(expect.width) * static_cast<std::size_t>(expect.height);
  const std::size_t max_len = 64 + 2 * (4 + kMaxName + px * 25) + 8;
  f.seekg(0, std::ios::end);
  const std::streamoff len = f.tellg();
  if (len < 0 || static_cast<std::size_t>(len) > max_len)
    return unexpected(err(ReferenceErrc::kCorrupt, "commissioning reference " + path + ": " + std::to_string(len) +
                                                       " bytes, too long for " + std::to_string(expect.width) + "x" +
                                                       std::to_string(expect.height)));
  f.seekg(0);
  std::string bytes(static_cast<std::size_t>(len), '\0');
  if (!f.read(bytes.data(), len)) return unexpected(err(ReferenceErrc::kIo, "commissioning reference " + path + ": read failed"));
  return parse_reference(bytes, expect, path);
}

ReferenceRecorder::ReferenceRecorder(int width, int height) : w_(width), h_(height) {
  for (std::size_t c = 0; c < 2; ++c) {
    sum_[c] = cv::Mat::zeros(height, width, CV_64FC3);
    sum2_[c] = cv::Mat::zeros(height, width, CV_64FC3);
    seen_[c] = cv::Mat1i(height, width, 0);
  }
}

bool ReferenceRecorder::add(std::size_t camera, const cv::Mat& bgr, const cv::Mat1b& robot_mask) {
  if (camera > 1 || bgr.type() != CV_8UC3 || bgr.cols != w_ || bgr.rows != h_) return false;
  if (!robot_mask.empty() && robot_mask.size() != bgr.size()) return false;
  cv::Mat f;
  bgr.convertTo(f, CV_64FC3);
  // Only frames in which the arm does not cover the pixel describe its background.
  if (!robot_mask.empty()) f.setTo(cv::Scalar::all(0), robot_mask);
  sum_[camera] += f;
  sum2_[camera] += f.mul(f);
  cv::Mat1i uncovered(h_, w_, 1);
  if (!robot_mask.empty()) uncovered.setTo(0, robot_mask);
  seen_[camera] += uncovered;
  ++n_[camera];
  return true;
}

Expected<CommissioningReference, ReferenceError> ReferenceRecorder::finish(std::uint32_t calibration_checksum,
                                                                          std::int64_t created_unix_s,
                                                                          const std::array<std::string, 2>& names) const {
  if (n_[0] < 2 || n_[1] < 2)
    return unexpected(err(ReferenceErrc::kBadContent, "a reference needs at least 2 frames from each camera"));
  CommissioningReference r;
  r.width = w_;
  r.height = h_;
  r.calibration_checksum = calibration_checksum;
  r.created_unix_s = created_unix_s;
  r.frames = std::min(n_[0], n_[1]);
  for (std::size_t c = 0; c < 2; ++c) {
    // Known where the empty background was seen (not behind the arm) in at least 2 frames and a quarter of the
    // recording: the arm may move while the installer records, and a pixel it covered for a moment is still
    // measured by the other frames (a pixel known nowhere is learnt from the first frame that shows it, even if
    // a person stands there).
    const std::uint32_t min_seen = std::max<std::uint32_t>(2u, (n_[c] + 3u) / 4u);
    cv::Mat n;
    seen_[c].convertTo(n, CV_64F);
    cv::Mat n3;
    cv::merge(std::vector<cv::Mat>{n, n, n}, n3);
    cv::Mat n3safe = cv::max(n3, 1.0);
    cv::Mat mean = sum_[c] / n3safe;
    cv::Mat var = sum2_[c] / n3safe - mean.mul(mean);
    var = cv::max(var, 0.0);
    cv::Mat sd;
    cv::sqrt(var, sd);
    mean.convertTo(r.cameras[c].mean, CV_32FC3);
    sd.convertTo(r.cameras[c].sigma, CV_32FC3);
    r.cameras[c].sigma = cv::min(r.cameras[c].sigma, 255.0);
    cv::Mat1b known;
    cv::compare(seen_[c], static_cast<int>(min_seen), known, cv::CMP_GE);
    r.cameras[c].known = known;
    r.cameras[c].name = names[c].substr(0, kMaxName);
  }
  return r;
}

}  // namespace safetyd::config

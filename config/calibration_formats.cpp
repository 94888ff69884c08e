#include "config/calibration_formats.hpp"
#include "config/calibration_io.hpp"
#include "config/calibration_yaml_nodes.hpp"
#include "config/strict_yaml.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <numbers>
#include <sstream>
#include <utility>

#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>

namespace safetyd::config {
namespace {

constexpr double kRadPerDeg = std::numbers::pi / 180.0;

ConfigError make_error(const std::string& file, int line, ConfigErrc code, std::string key, std::string message) {
  ConfigError e;
  e.code = code;
  e.file = file;
  e.line = line;
  e.key = std::move(key);
  e.message = std::move(message);
  return e;
}

// Shortest text that reads back as the same double.
std::string num(double v) {
  char buf[40];
  for (int prec = 6; prec <= 17; ++prec) {
    std::snprintf(buf, sizeof buf, "%.*g", prec, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

Expected<std::string, ConfigError> read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return unexpected(make_error(path, 0, ConfigErrc::kFileUnreadable, "", "cannot open file"));
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

Expected<void, ConfigError> write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return unexpected(make_error(path, 0, ConfigErrc::kFileUnreadable, "", "cannot open file for writing"));
  out << text;
  out.flush();
  if (!out) return unexpected(make_error(path, 0, ConfigErrc::kFileUnreadable, "", "write failed"));
  return {};
}

const char* model_error_text(vision::CameraModelError e) {
  switch (e) {
    case vision::CameraModelError::kBadFocalLength: return "focal lengths must be positive and finite";
    case vision::CameraModelError::kBadImageSize: return "image size must be positive";
    case vision::CameraModelError::kBadMaxIncidence: return "max incidence must be in (0, 180) degrees";
    case vision::CameraModelError::kNonMonotonic:
      return "distortion polynomial d(theta) is not increasing up to the max incidence (two angles would share a "
             "pixel)";
  }
  return "invalid camera model";
}

bool rigid(const Eigen::Matrix4d& m) {
  if (!m.allFinite()) return false;
  const Eigen::Matrix3d R = m.topLeftCorner<3, 3>();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6) return false;
  if (std::abs(R.determinant() - 1.0) > 1e-6) return false;
  return std::abs(m(3, 0)) < 1e-12 && std::abs(m(3, 1)) < 1e-12 && std::abs(m(3, 2)) < 1e-12 &&
         std::abs(m(3, 3) - 1.0) < 1e-12;
}

// ---------------------------------------------------------------------------------------------------------
// A reader for the YAML subset that ROS's camera_calibration_parsers and Kalibr write.

struct YEntry;
struct YNode {
  enum class Kind { kNull, kScalar, kMap, kSeq };
  Kind kind = Kind::kNull;
  std::string scalar;
  // Not std::pair<std::string, YNode>: a pair needs a complete YNode here (clang rejects it; std::vector of an
  // incomplete type is fine).
  std::vector<YEntry> map;
  std::vector<YNode> seq;
  int line = 0;

  [[nodiscard]] const YNode* get(const std::string& key) const;
};

struct YEntry {
  YEntry(std::string k, YNode v) : first(std::move(k)), second(std::move(v)) {}
  std::string first;
  YNode second;
};

const YNode* YNode::get(const std::string& key) const {
  for (const auto& [k, v] : map)
    if (k == key) return &v;
  return nullptr;
}

struct YLine {
  int indent = 0;
  std::string text;
  int number = 0;
};

class YamlReader {
 public:
  YamlReader(const std::string& text, std::string file) : file_(std::move(file)) { split(text); }

  Expected<YNode, ConfigError> parse() {
    if (lines_.empty()) return unexpected(err(1, "", "empty document"));
    std::size_t i = 0;
    auto root = parse_block(i, lines_[0].indent);
    if (!root) return root;
    if (i < lines_.size()) return unexpected(err(lines_[i].number, "", "unexpected indentation"));
    return root;
  }

 private:
  ConfigError err(int line, std::string key, std::string message) const {
    return make_error(file_, line, ConfigErrc::kSyntax, std::move(key), std::move(message));
  }

  static std::string trim(const std::string& s) {
    const auto b = s.find_first_not_of(" \t\r");
    if (b == std::string::npos) return "";
    const auto e = s.find_last_not_of(" \t\r");
    return s.substr(b, e - b + 1);
  }

  // Removes a comment: '#' at the start or after whitespace, outside quotes.
  static std::string strip_comment(const std::string& s) {
    char quote = 0;
    for (std::size_t i = 0; i < s.size(); ++i) {
      const char c = s[i];
      if (quote) {
        if (c == quote) quote = 0;
      } else if (c == '\'' || c == '"') {
        quote = c;
      } else if (c == '#' && (i == 0 || s[i - 1] == ' ' || s[i - 1] == '\t')) {
        return s.substr(0, i);
      }
    }
    return s;
  }

  void split(const std::string& text) {
    std::istringstream in(text);
    std::string raw;
    int number = 0;
    while (std::getline(in, raw)) {
      ++number;
      const std::string s = strip_comment(raw);
      const std::string t = trim(s);
      if (t.empty() || t == "---" || t == "..." || t[0] == '%') continue;
      YLine l;
      l.indent = static_cast<int>(s.find_first_not_of(' '));
      l.text = t;
      l.number = number;
      if (s.find('\t') != std::string::npos && s.find('\t') < static_cast<std::size_t>(l.indent)) {
        tab_line_ = number;
      }
      lines_.push_back(std::move(l));
    }
  }

  static bool is_seq_item(const std::string& t) { return t == "-" || t.rfind("- ", 0) == 0; }

  // Position of the mapping colon (": " or a trailing ':') outside quotes and brackets, or npos.
  static std::size_t map_colon(const std::string& t) {
    char quote = 0;
    int depth = 0;
    for (std::size_t i = 0; i < t.size(); ++i) {
      const char c = t[i];
      if (quote) {
        if (c == quote) quote = 0;
        continue;
      }
      if (c == '\'' || c == '"') quote = c;
      else if (c == '[' || c == '{') ++depth;
      else if (c == ']' || c == '}') --depth;
      else if (c == ':' && depth == 0 && (i + 1 == t.size() || t[i + 1] == ' ')) return i;
    }
    return std::string::npos;
  }

  Expected<YNode, ConfigError> parse_block(std::size_t& i, int indent) {
    if (tab_line_) return unexpected(err(tab_line_, "", "tabs are not allowed in indentation"));
    if (is_seq_item(lines_[i].text)) return parse_seq(i, indent);
    return parse_map(i, indent);
  }

  Expected<YNode, ConfigError> parse_map(std::size_t& i, int indent) {
    YNode node;
    node.kind = YNode::Kind::kMap;
    node.line = lines_[i].number;
    while (i < lines_.size() && lines_[i].indent == indent && !is_seq_item(lines_[i].text)) {
      const YLine& l = lines_[i];
      const std::size_t colon = map_colon(l.text);
      if (colon == std::string::npos) return unexpected(err(l.number, "", "expected 'key: value'"));
      std::string key = unquote(trim(l.text.substr(0, colon)));
      std::string rest = trim(l.text.substr(colon + 1));
      for (const auto& kv : node.map)
        if (kv.first == key) return unexpected(err(l.number, key, "duplicate key"));
      ++i;
      YNode child;
      child.line = l.number;
      if (rest.empty()) {
        if (i < lines_.size() && lines_[i].indent > indent) {
          auto c = parse_block(i, lines_[i].indent);
          if (!c) return c;
          child = std::move(*c);
        } else if (i < lines_.size() && lines_[i].indent == indent && is_seq_item(lines_[i].text)) {
          // Kalibr style: the sequence items sit at the key's own indentation.
          auto c = parse_seq(i, indent);
          if (!c) return c;
          child = std::move(*c);
        }
        child.line = l.number;  // errors about a block point at its key
      } else {
        auto c = parse_inline(rest, i, l.number, key);
        if (!c) return c;
        child = std::move(*c);
      }
      node.map.emplace_back(std::move(key), std::move(child));
    }
    if (i < lines_.size() && lines_[i].indent > indent)
      return unexpected(err(lines_[i].number, "", "unexpected indentation"));
    return node;
  }

  Expected<YNode, ConfigError> parse_seq(std::size_t& i, int indent) {
    YNode node;
    node.kind = YNode::Kind::kSeq;
    node.line = lines_[i].number;
    while (i < lines_.size() && lines_[i].indent == indent && is_seq_item(lines_[i].text)) {
      const YLine& l = lines_[i];
      const std::string rest = trim(l.text.substr(1));
      ++i;
      if (rest.empty()) {
        if (i < lines_.size() && lines_[i].indent > indent) {
          auto c = parse_block(i, lines_[i].indent);
          if (!c) return c;
          node.seq.push_back(std::move(*c));
        } else {
          node.seq.emplace_back();
        }
        continue;
      }
      if (map_colon(rest) != std::string::npos && rest[0] != '[' && rest[0] != '"' && rest[0] != '\'')
        return unexpected(err(l.number, "", "mappings inside sequences are not supported here"));
      auto c = parse_inline(rest, i, l.number, "");
      if (!c) return c;
      node.seq.push_back(std::move(*c));
    }
    return node;
  }

  static std::string unquote(const std::string& s) {
    if (s.size() >= 2 && ((s.front() == '"' && s.back() == '"') || (s.front() == '\'' && s.back() == '\'')))
      return s.substr(1, s.size() - 2);
    return s;
  }

  // A scalar or a flow sequence; a flow sequence may continue on the following lines.
  Expected<YNode, ConfigError> parse_inline(std::string text, std::size_t& i, int line, const std::string& key) {
    if (text[0] == '{') return unexpected(err(line, key, "flow mappings are not supported here"));
    if (text[0] == '&' || text[0] == '*' || text[0] == '|' || text[0] == '>' || text[0] == '!')
      return unexpected(err(line, key, "anchors, aliases, tags and block scalars are not supported here"));
    if (text[0] != '[') {
      YNode n;
      n.kind = YNode::Kind::kScalar;
      n.scalar = unquote(text);
      n.line = line;
      return n;
    }
    while (!balanced(text)) {
      if (i >= lines_.size()) return unexpected(err(line, key, "unterminated '['"));
      text += " " + lines_[i].text;
      ++i;
    }
    std::size_t pos = 0;
    auto n = parse_flow(text, pos, line, key);
    if (!n) return n;
    if (trim(text.substr(pos)) != "") return unexpected(err(line, key, "unexpected text after ']'"));
    return n;
  }

  static bool balanced(const std::string& t) {
    int depth = 0;
    char quote = 0;
    for (char c : t) {
      if (quote) {
        if (c == quote) quote = 0;
      } else if (c == '"' || c == '\'') {
        quote = c;
      } else if (c == '[') {
        ++depth;
      } else if (c == ']') {
        --depth;
      }
    }
    return depth <= 0;
  }

  Expected<YNode, ConfigError> parse_flow(const std::string& t, std::size_t& pos, int line, const std::string& key) {
    YNode n;
    n.kind = YNode::Kind::kSeq;
    n.line = line;
    ++pos;  // '['
    const auto skip = [&] {
      while (pos < t.size() && (t[pos] == ' ' || t[pos] == '\t')) ++pos;
    };
    skip();
    if (pos < t.size() && t[pos] == ']') {
      ++pos;
      return n;
    }
    for (;;) {
      skip();
      if (pos >= t.size()) return unexpected(err(line, key, "unterminated '['"));
      if (t[pos] == '[') {
        auto c = parse_flow(t, pos, line, key);
        if (!c) return c;
        n.seq.push_back(std::move(*c));
      } else if (t[pos] == '{') {
        return unexpected(err(line, key, "flow mappings are not supported here"));
      } else {
        std::size_t start = pos;
        char quote = 0;
        while (pos < t.size()) {
          const char c = t[pos];
          if (quote) {
            if (c == quote) quote = 0;
          } else if (c == '"' || c == '\'') {
            quote = c;
          } else if (c == ',' || c == ']') {
            break;
          }
          ++pos;
        }
        YNode s;
        s.kind = YNode::Kind::kScalar;
        s.scalar = unquote(trim(t.substr(start, pos - start)));
        s.line = line;
        if (s.scalar.empty()) return unexpected(err(line, key, "empty element in '[...]'"));
        n.seq.push_back(std::move(s));
      }
      skip();
      if (pos >= t.size()) return unexpected(err(line, key, "unterminated '['"));
      if (t[pos] == ',') {
        ++pos;
        continue;
      }
      if (t[pos] == ']') {
        ++pos;
        return n;
      }
      return unexpected(err(line, key, "expected ',' or ']'"));
    }
  }

  std::string file_;
  std::vector<YLine> lines_;
  int tab_line_ = 0;
};

// Typed access with errors that name the file, line and dotted key.
class YAccess {
 public:
  explicit YAccess(std::string file) : file_(std::move(file)) {}

  [[nodiscard]] ConfigError error(const YNode& at, const std::string& key, ConfigErrc code, std::string msg) const {
    return make_error(file_, at.line, code, key, std::move(msg));
  }

  Expected<const YNode*, ConfigError> child(const YNode& map, const std::string& key, const std::string& dotted) const {
    if (map.kind != YNode::Kind::kMap) return unexpected(error(map, dotted, ConfigErrc::kWrongType, "expected a mapping"));
    const YNode* n = map.get(key);
    if (!n) return unexpected(error(map, dotted, ConfigErrc::kMissingKey, "required key is missing"));
    return n;
  }

  Expected<double, ConfigError> number(const YNode& n, const std::string& dotted) const {
    if (n.kind != YNode::Kind::kScalar) return unexpected(error(n, dotted, ConfigErrc::kWrongType, "expected a number"));
    const char* s = n.scalar.c_str();
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(s, &end);
    if (end == s || *end != '\0' || errno == ERANGE || !std::isfinite(v))
      return unexpected(error(n, dotted, ConfigErrc::kWrongType, "\"" + n.scalar + "\" is not a finite number"));
    return v;
  }

  Expected<int, ConfigError> integer(const YNode& n, const std::string& dotted, int lo, int hi) const {
    auto v = number(n, dotted);
    if (!v) return unexpected(v.error());
    if (*v != std::floor(*v)) return unexpected(error(n, dotted, ConfigErrc::kWrongType, "expected an integer"));
    if (*v < lo || *v > hi)
      return unexpected(error(n, dotted, ConfigErrc::kOutOfRange,
                              "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]"));
    return static_cast<int>(*v);
  }

  Expected<std::string, ConfigError> string(const YNode& n, const std::string& dotted) const {
    if (n.kind == YNode::Kind::kNull) return std::string();
    if (n.kind != YNode::Kind::kScalar) return unexpected(error(n, dotted, ConfigErrc::kWrongType, "expected a string"));
    return n.scalar;
  }

  Expected<std::vector<double>, ConfigError> numbers(const YNode& n, const std::string& dotted,
                                                     std::size_t expected) const {
    if (n.kind != YNode::Kind::kSeq)
      return unexpected(error(n, dotted, ConfigErrc::kWrongType, "expected a sequence of numbers"));
    if (expected != 0 && n.seq.size() != expected)
      return unexpected(error(n, dotted, ConfigErrc::kBadValue,
                              "expected " + std::to_string(expected) + " numbers, found " +
                                  std::to_string(n.seq.size())));
    std::vector<double> out;
    for (const YNode& e : n.seq) {
      auto v = number(e, dotted);
      if (!v) return unexpected(v.error());
      out.push_back(*v);
    }
    return out;
  }

  // Rejects keys outside `known`.
  Expected<void, ConfigError> only(const YNode& map, std::initializer_list<const char*> known,
                                   const std::string& prefix) const {
    for (const auto& [k, v] : map.map) {
      bool ok = false;
      for (const char* kk : known) ok = ok || k == kk;
      if (!ok) return unexpected(error(v, prefix + k, ConfigErrc::kUnknownKey, "unknown key"));
    }
    return {};
  }

  [[nodiscard]] const std::string& file() const { return file_; }

 private:
  std::string file_;
};

Expected<vision::Kb4CameraD, ConfigError> make_model(const YAccess& acc, const YNode& at, const std::string& key,
                                                     double fx, double fy, double cx, double cy,
                                                     const std::array<double, 4>& k, int w, int h,
                                                     double max_incidence_deg) {
  vision::Kb4Params<double> p;
  p.fx = fx;
  p.fy = fy;
  p.cx = cx;
  p.cy = cy;
  p.k = k;
  p.width = w;
  p.height = h;
  p.max_incidence = max_incidence_deg * kRadPerDeg;
  const vision::Kb4CameraD m(p);
  if (auto bad = m.validate()) return unexpected(acc.error(at, key, ConfigErrc::kBadValue, model_error_text(*bad)));
  return m;
}

// A ROS {rows, cols, data} matrix of the given size.
Expected<std::vector<double>, ConfigError> ros_matrix(const YAccess& acc, const YNode& root, const std::string& key,
                                                      int rows, int cols) {
  auto n = acc.child(root, key, key);
  if (!n) return unexpected(n.error());
  if (auto o = acc.only(**n, {"rows", "cols", "data"}, key + "."); !o) return unexpected(o.error());
  auto r = acc.child(**n, "rows", key + ".rows");
  auto c = acc.child(**n, "cols", key + ".cols");
  auto d = acc.child(**n, "data", key + ".data");
  if (!r) return unexpected(r.error());
  if (!c) return unexpected(c.error());
  if (!d) return unexpected(d.error());
  auto rv = acc.integer(**r, key + ".rows", 1, 16);
  auto cv = acc.integer(**c, key + ".cols", 1, 16);
  if (!rv) return unexpected(rv.error());
  if (!cv) return unexpected(cv.error());
  if (rows > 0 && (*rv != rows || *cv != cols))
    return unexpected(acc.error(**n, key, ConfigErrc::kBadValue,
                                "expected " + std::to_string(rows) + "x" + std::to_string(cols) + ", found " +
                                    std::to_string(*rv) + "x" + std::to_string(*cv)));
  return acc.numbers(**d, key + ".data", static_cast<std::size_t>(*rv * *cv));
}

std::string ros_matrix_text(const char* key, int rows, int cols, const double* data) {
  std::string s = std::string(key) + ":\n  rows: " + std::to_string(rows) + "\n  cols: " + std::to_string(cols) +
                  "\n  data: [";
  for (int i = 0; i < rows * cols; ++i) s += (i ? ", " : "") + num(data[i]);
  return s + "]\n";
}

std::string flow(const double* v, std::size_t n) {
  std::string s = "[";
  for (std::size_t i = 0; i < n; ++i) s += (i ? ", " : "") + num(v[i]);
  return s + "]";
}

// cv::FileStorage: exceptions stop here.
template <class F>
auto guarded(const std::string& path, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const std::exception& e) {  // OpenCV 4.6's parser also throws std::length_error on malformed YAML
    return unexpected(make_error(path, 0, ConfigErrc::kSyntax, "", std::string("OpenCV: ") + e.what()));
  }
}

void write_camera_node(cv::FileStorage& fs, const char* name, const vision::Kb4CameraD& m) {
  const auto& p = m.params();
  fs << name << "{";
  fs << "model" << "kannala_brandt4";
  fs << "image_width" << p.width << "image_height" << p.height;
  const cv::Mat K = (cv::Mat_<double>(3, 3) << p.fx, 0, p.cx, 0, p.fy, p.cy, 0, 0, 1);
  const cv::Mat D = (cv::Mat_<double>(4, 1) << p.k[0], p.k[1], p.k[2], p.k[3]);
  fs << "camera_matrix" << K << "distortion_coefficients" << D;
  fs << "max_incidence_deg" << p.max_incidence / kRadPerDeg;
  fs << "}";
}

// cv::FileStorage logs its own error for a missing file; report it once, our way, before opening. Text that
// OpenCV's parser would crash or hang on is refused too (config::filestorage_text_problem).
bool readable(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return filestorage_text_problem(text) == nullptr;
}

template <class P, int N>
Expected<std::vector<std::vector<P>>, ConfigError> load_points(const std::string& path) {
  if (!readable(path)) return unexpected(make_error(path, 0, ConfigErrc::kFileUnreadable, "", "cannot open file"));
  return guarded(path, [&]() -> Expected<std::vector<std::vector<P>>, ConfigError> {
    cv::FileStorage fs(path, cv::FileStorage::READ);
    if (!fs.isOpened()) return unexpected(make_error(path, 0, ConfigErrc::kFileUnreadable, "", "cannot open file"));
    std::vector<std::vector<P>> views;
    for (int i = 0;; ++i) {
      const std::string key = "image_" + std::to_string(i);
      const cv::FileNode n = fs[key];
      if (n.empty()) break;
      if (!n.isSeq()) return unexpected(make_error(path, 0, ConfigErrc::kWrongType, key, "expected a sequence"));
      std::vector<double> flat;
      for (const cv::FileNode& e : n) {
        if (e.isSeq()) {
          for (const cv::FileNode& x : e) {
            if (!x.isReal() && !x.isInt())
              return unexpected(make_error(path, 0, ConfigErrc::kWrongType, key, "expected numbers"));
            flat.push_back(static_cast<double>(x));
          }
        } else if (e.isReal() || e.isInt()) {
          flat.push_back(static_cast<double>(e));
        } else {
          return unexpected(make_error(path, 0, ConfigErrc::kWrongType, key, "expected numbers"));
        }
      }
      if (flat.size() % N != 0 || flat.empty())
        return unexpected(make_error(path, 0, ConfigErrc::kBadValue, key,
                                     "expected a non-empty multiple of " + std::to_string(N) + " numbers, found " +
                                         std::to_string(flat.size())));
      std::vector<P> pts;
      for (std::size_t j = 0; j < flat.size(); j += N) {
        P p;
        p.x = flat[j];
        p.y = flat[j + 1];
        if constexpr (N == 3) p.z = flat[j + 2];
        if (!std::isfinite(p.x) || !std::isfinite(p.y))
          return unexpected(make_error(path, 0, ConfigErrc::kBadValue, key, "contains NaN or Inf"));
        pts.push_back(p);
      }
      views.push_back(std::move(pts));
    }
    if (views.empty())
      return unexpected(make_error(path, 0, ConfigErrc::kMissingKey, "image_0", "no views (image_0, image_1, ...)"));
    return views;
  });
}

template <class P>
Expected<void, ConfigError> save_points(const std::string& path, const std::vector<std::vector<P>>& views) {
  return guarded(path, [&]() -> Expected<void, ConfigError> {
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    if (!fs.isOpened())
      return unexpected(make_error(path, 0, ConfigErrc::kFileUnreadable, "", "cannot open file for writing"));
    for (std::size_t i = 0; i < views.size(); ++i) fs << "image_" + std::to_string(i) << views[i];
    fs.release();
    return {};
  });
}

}  // namespace

// --- ROS ---------------------------------------------------------------------------------------------------

Expected<RosCameraInfo, ConfigError> parse_ros_camera_info(const std::string& text, const std::string& name,
                                                           PlumbBobPolicy plumb_bob, double max_incidence_deg) {
  YamlReader reader(text, name);
  auto doc = reader.parse();
  if (!doc) return unexpected(doc.error());
  const YNode& root = *doc;
  const YAccess acc(name);
  if (root.kind != YNode::Kind::kMap)
    return unexpected(acc.error(root, "", ConfigErrc::kWrongType, "expected a mapping at the top level"));
  if (auto o = acc.only(root, {"image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
                               "distortion_coefficients", "rectification_matrix", "projection_matrix", "binning_x",
                               "binning_y", "roi"},
                        "");
      !o)
    return unexpected(o.error());
  RosCameraInfo info;
  auto wn = acc.child(root, "image_width", "image_width");
  auto hn = acc.child(root, "image_height", "image_height");
  if (!wn) return unexpected(wn.error());
  if (!hn) return unexpected(hn.error());
  auto w = acc.integer(**wn, "image_width", 1, 16384);
  auto h = acc.integer(**hn, "image_height", 1, 16384);
  if (!w) return unexpected(w.error());
  if (!h) return unexpected(h.error());
  if (const YNode* cn = root.get("camera_name")) {
    auto s = acc.string(*cn, "camera_name");
    if (!s) return unexpected(s.error());
    info.camera_name = *s;
  }
  auto dm = acc.child(root, "distortion_model", "distortion_model");
  if (!dm) return unexpected(dm.error());
  auto dms = acc.string(**dm, "distortion_model");
  if (!dms) return unexpected(dms.error());
  info.distortion_model = *dms;
  const bool equidistant = *dms == "equidistant" || *dms == "fisheye";
  if (!equidistant && !(*dms == "plumb_bob" && plumb_bob == PlumbBobPolicy::kTreatAsEquidistant)) {
    return unexpected(acc.error(**dm, "distortion_model", ConfigErrc::kBadValue,
                                "\"" + *dms + "\" is not the equidistant (Kannala-Brandt) model" +
                                    (*dms == "plumb_bob" ? " (if its 4 coefficients are equidistant ones, say so "
                                                           "explicitly, e.g. --assume-equidistant)"
                                                         : "")));
  }
  auto K = ros_matrix(acc, root, "camera_matrix", 3, 3);
  if (!K) return unexpected(K.error());
  const std::vector<double>& k = *K;
  if (k[1] != 0.0 || k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0)
    return unexpected(acc.error(**acc.child(root, "camera_matrix", ""), "camera_matrix", ConfigErrc::kBadValue,
                                "must be [fx 0 cx; 0 fy cy; 0 0 1] (no skew)"));
  auto D = ros_matrix(acc, root, "distortion_coefficients", 0, 0);
  if (!D) return unexpected(D.error());
  if (D->size() != 4)
    return unexpected(acc.error(**acc.child(root, "distortion_coefficients", ""), "distortion_coefficients",
                                ConfigErrc::kBadValue,
                                "the equidistant model has 4 coefficients, found " + std::to_string(D->size())));
  const std::array<double, 4> kk{(*D)[0], (*D)[1], (*D)[2], (*D)[3]};
  auto model = make_model(acc, **acc.child(root, "distortion_coefficients", ""), "distortion_coefficients", k[0], k[4],
                          k[2], k[5], kk, *w, *h, max_incidence_deg);
  if (!model) return unexpected(model.error());
  info.model = *model;
  if (root.get("rectification_matrix")) {
    auto R = ros_matrix(acc, root, "rectification_matrix", 3, 3);
    if (!R) return unexpected(R.error());
    for (int i = 0; i < 9; ++i) info.rectification(i / 3, i % 3) = (*R)[static_cast<std::size_t>(i)];
  }
  if (root.get("projection_matrix")) {
    auto P = ros_matrix(acc, root, "projection_matrix", 3, 4);
    if (!P) return unexpected(P.error());
    for (int i = 0; i < 12; ++i) info.projection(i / 4, i % 4) = (*P)[static_cast<std::size_t>(i)];
  } else {
    info.projection.leftCols<3>() << k[0], 0, k[2], 0, k[4], k[5], 0, 0, 1;
  }
  return info;
}

Expected<RosCameraInfo, ConfigError> load_ros_camera_info(const std::string& path, PlumbBobPolicy plumb_bob,
                                                          double max_incidence_deg) {
  auto text = read_text(path);
  if (!text) return unexpected(text.error());
  return parse_ros_camera_info(*text, path, plumb_bob, max_incidence_deg);
}

std::string format_ros_camera_info(const RosCameraInfo& info) {
  const auto& p = info.model.params();
  std::string s;
  s += "image_width: " + std::to_string(p.width) + "\n";
  s += "image_height: " + std::to_string(p.height) + "\n";
  s += "camera_name: " + (info.camera_name.empty() ? std::string("camera") : info.camera_name) + "\n";
  const double K[9] = {p.fx, 0, p.cx, 0, p.fy, p.cy, 0, 0, 1};
  s += ros_matrix_text("camera_matrix", 3, 3, K);
  s += "distortion_model: equidistant\n";
  s += ros_matrix_text("distortion_coefficients", 1, 4, p.k.data());
  double R[9];
  for (int i = 0; i < 9; ++i) R[i] = info.rectification(i / 3, i % 3);
  s += ros_matrix_text("rectification_matrix", 3, 3, R);
  double P[12];
  Eigen::Matrix<double, 3, 4> proj = info.projection;
  if (proj.isZero()) proj.leftCols<3>() << p.fx, 0, p.cx, 0, p.fy, p.cy, 0, 0, 1;
  for (int i = 0; i < 12; ++i) P[i] = proj(i / 4, i % 4);
  s += ros_matrix_text("projection_matrix", 3, 4, P);
  return s;
}

Expected<void, ConfigError> save_ros_camera_info(const std::string& path, const RosCameraInfo& info) {
  return write_text(path, format_ros_camera_info(info));
}

// --- Kalibr ------------------------------------------------------------------------------------------------

Expected<KalibrCamchain, ConfigError> parse_kalibr_camchain(const std::string& text, const std::string& name,
                                                            double max_incidence_deg) {
  YamlReader reader(text, name);
  auto doc = reader.parse();
  if (!doc) return unexpected(doc.error());
  const YNode& root = *doc;
  const YAccess acc(name);
  if (root.kind != YNode::Kind::kMap)
    return unexpected(acc.error(root, "", ConfigErrc::kWrongType, "expected a mapping of cam0, cam1, ..."));
  KalibrCamchain chain;
  for (const auto& [key, cam] : root.map) {
    if (key != "cam" + std::to_string(chain.cameras.size()))
      return unexpected(acc.error(cam, key, ConfigErrc::kUnknownKey,
                                  "expected cam" + std::to_string(chain.cameras.size()) + " (cameras in order)"));
    const std::string pre = key + ".";
    if (auto o = acc.only(cam, {"camera_model", "distortion_model", "intrinsics", "distortion_coeffs", "resolution",
                                "T_cn_cnm1", "T_cam_imu", "timeshift_cam_imu", "rostopic", "cam_overlaps"},
                          pre);
        !o)
      return unexpected(o.error());
    auto cm = acc.child(cam, "camera_model", pre + "camera_model");
    if (!cm) return unexpected(cm.error());
    auto cms = acc.string(**cm, pre + "camera_model");
    if (!cms) return unexpected(cms.error());
    if (*cms != "pinhole")
      return unexpected(acc.error(**cm, pre + "camera_model", ConfigErrc::kBadValue,
                                  "\"" + *cms + "\" is not supported (pinhole with equidistant distortion)"));
    auto dm = acc.child(cam, "distortion_model", pre + "distortion_model");
    if (!dm) return unexpected(dm.error());
    auto dms = acc.string(**dm, pre + "distortion_model");
    if (!dms) return unexpected(dms.error());
    if (*dms != "equidistant")
      return unexpected(acc.error(**dm, pre + "distortion_model", ConfigErrc::kBadValue,
                                  "\"" + *dms + "\" is not the equidistant (Kannala-Brandt) model"));
    auto in = acc.child(cam, "intrinsics", pre + "intrinsics");
    auto dc = acc.child(cam, "distortion_coeffs", pre + "distortion_coeffs");
    auto rs = acc.child(cam, "resolution", pre + "resolution");
    if (!in) return unexpected(in.error());
    if (!dc) return unexpected(dc.error());
    if (!rs) return unexpected(rs.error());
    auto iv = acc.numbers(**in, pre + "intrinsics", 4);
    auto dv = acc.numbers(**dc, pre + "distortion_coeffs", 4);
    auto rv = acc.numbers(**rs, pre + "resolution", 2);
    if (!iv) return unexpected(iv.error());
    if (!dv) return unexpected(dv.error());
    if (!rv) return unexpected(rv.error());
    if ((*rv)[0] != std::floor((*rv)[0]) || (*rv)[1] != std::floor((*rv)[1]) || (*rv)[0] < 1 || (*rv)[1] < 1 ||
        (*rv)[0] > 16384 || (*rv)[1] > 16384)
      return unexpected(acc.error(**rs, pre + "resolution", ConfigErrc::kOutOfRange, "must be two integers in [1, 16384]"));
    KalibrCamera kc;
    auto model = make_model(acc, **dc, pre + "distortion_coeffs", (*iv)[0], (*iv)[1], (*iv)[2], (*iv)[3],
                            {(*dv)[0], (*dv)[1], (*dv)[2], (*dv)[3]}, static_cast<int>((*rv)[0]),
                            static_cast<int>((*rv)[1]), max_incidence_deg);
    if (!model) return unexpected(model.error());
    kc.model = *model;
    if (const YNode* t = cam.get("T_cn_cnm1")) {
      if (t->kind != YNode::Kind::kSeq || t->seq.size() != 4)
        return unexpected(acc.error(*t, pre + "T_cn_cnm1", ConfigErrc::kBadValue, "expected 4 rows of 4 numbers"));
      Eigen::Matrix4d m;
      for (int r = 0; r < 4; ++r) {
        auto row = acc.numbers(t->seq[static_cast<std::size_t>(r)], pre + "T_cn_cnm1", 4);
        if (!row) return unexpected(row.error());
        for (int c = 0; c < 4; ++c) m(r, c) = (*row)[static_cast<std::size_t>(c)];
      }
      if (!rigid(m))
        return unexpected(acc.error(*t, pre + "T_cn_cnm1", ConfigErrc::kBadValue,
                                    "not a rigid transform (rotation must be orthonormal with det +1)"));
      Eigen::Isometry3d T;
      T.matrix() = m;
      kc.T_cn_cnm1 = T;
    } else if (!chain.cameras.empty()) {
      return unexpected(acc.error(cam, pre + "T_cn_cnm1", ConfigErrc::kMissingKey,
                                  "required for every camera after cam0"));
    }
    if (const YNode* t = cam.get("rostopic")) {
      auto s = acc.string(*t, pre + "rostopic");
      if (!s) return unexpected(s.error());
      kc.rostopic = *s;
    }
    if (const YNode* t = cam.get("cam_overlaps")) {
      auto v = acc.numbers(*t, pre + "cam_overlaps", 0);
      if (!v) return unexpected(v.error());
      for (double d : *v) {
        // Camera indices: a small non-negative integer; anything else (3.3e88 from the fuzzer) is refused, not cast.
        if (!(d >= 0.0 && d <= 64.0 && d == std::floor(d)))
          return unexpected(acc.error(*t, pre + "cam_overlaps", ConfigErrc::kBadValue,
                                      "camera indices must be integers in [0, 64]"));
        kc.cam_overlaps.push_back(static_cast<int>(d));
      }
    }
    chain.cameras.push_back(std::move(kc));
  }
  if (chain.cameras.empty()) return unexpected(acc.error(root, "cam0", ConfigErrc::kMissingKey, "no cameras"));
  return chain;
}

Expected<KalibrCamchain, ConfigError> load_kalibr_camchain(const std::string& path, double max_incidence_deg) {
  auto text = read_text(path);
  if (!text) return unexpected(text.error());
  return parse_kalibr_camchain(*text, path, max_incidence_deg);
}

std::string format_kalibr_camchain(const KalibrCamchain& chain) {
  std::string s;
  for (std::size_t i = 0; i < chain.cameras.size(); ++i) {
    const KalibrCamera& c = chain.cameras[i];
    const auto& p = c.model.params();
    s += "cam" + std::to_string(i) + ":\n";
    if (c.T_cn_cnm1) {
      s += "  T_cn_cnm1:\n";
      const Eigen::Matrix4d m = c.T_cn_cnm1->matrix();
      for (int r = 0; r < 4; ++r) {
        const double row[4] = {m(r, 0), m(r, 1), m(r, 2), m(r, 3)};
        s += "  - " + flow(row, 4) + "\n";
      }
    }
    std::string overlaps = "[";
    for (std::size_t k = 0; k < c.cam_overlaps.size(); ++k)
      overlaps += (k ? ", " : "") + std::to_string(c.cam_overlaps[k]);
    s += "  cam_overlaps: " + overlaps + "]\n";
    s += "  camera_model: pinhole\n";
    s += "  distortion_coeffs: " + flow(p.k.data(), 4) + "\n";
    s += "  distortion_model: equidistant\n";
    const double in[4] = {p.fx, p.fy, p.cx, p.cy};
    s += "  intrinsics: " + flow(in, 4) + "\n";
    s += "  resolution: [" + std::to_string(p.width) + ", " + std::to_string(p.height) + "]\n";
    s += "  rostopic: " + (c.rostopic.empty() ? "/cam" + std::to_string(i) + "/image_raw" : c.rostopic) + "\n";
  }
  return s;
}

Expected<void, ConfigError> save_kalibr_camchain(const std::string& path, const KalibrCamchain& chain) {
  return write_text(path, format_kalibr_camchain(chain));
}

// --- Stereo ------------------------------------------------------------------------------------------------

Eigen::Isometry3d StereoCalibration::T_cam0_cam1() const {
  Eigen::Isometry3d T_c1_c0 = Eigen::Isometry3d::Identity();
  T_c1_c0.linear() = R;
  T_c1_c0.translation() = T;
  return T_c1_c0.inverse();
}

std::optional<vision::StereoRig> StereoCalibration::rig() const {
  if (!T_robot_camera0) return std::nullopt;
  vision::StereoRig r;
  r.cameras[0].model = models[0];
  r.cameras[1].model = models[1];
  r.cameras[0].T_robot_camera = *T_robot_camera0;
  r.cameras[1].T_robot_camera = *T_robot_camera0 * T_cam0_cam1();
  return r;
}

StereoCalibration stereo_from_rig(const vision::StereoRig& rig) {
  StereoCalibration s;
  s.models = {rig.cameras[0].model, rig.cameras[1].model};
  const Eigen::Isometry3d T_c1_c0 = rig.cameras[1].T_robot_camera.inverse() * rig.cameras[0].T_robot_camera;
  s.R = T_c1_c0.linear();
  s.T = T_c1_c0.translation();
  s.T_robot_camera0 = rig.cameras[0].T_robot_camera;
  return s;
}

namespace {

// The stereo file read by the strict calibration reader (config/strict_yaml.hpp), never by cv::FileStorage:
// a calibration is untrusted text (docs/reliability.md). `name` names the source in messages.
Expected<StereoCalibration, ConfigError> parse_stereo_impl(std::string_view text, const std::string& name) {
  auto doc = parse_calibration_document(text, name, "YAML stereo calibration");
  if (!doc) return unexpected(doc.error());
  const YamlNode& root = *doc;
  static constexpr std::string_view kKeys[] = {"format", "version", "camera_0", "camera_1", "R",
                                               "T",      "baseline_m", "rms_px", "T_robot_camera0"};
  for (std::size_t i = 0; i < root.names.size(); ++i) {
    const std::string& k = root.names[i];
    if (std::find(std::begin(kKeys), std::end(kKeys), k) == std::end(kKeys))
      return unexpected(make_error(name, root.items[i].line, ConfigErrc::kUnknownKey, k,
                                   "unknown key in a stereo calibration"));
  }
  const YamlNode* f = root.find("format");
  if (f == nullptr || !f->is_scalar() || f->text != "safetyd-stereo")
    return unexpected(make_error(name, f ? f->line : 0, ConfigErrc::kBadValue, "format", "must be \"safetyd-stereo\""));
  const YamlNode* v = root.find("version");
  if (v == nullptr || v->as_int().value_or(0) != 1)
    return unexpected(make_error(name, v ? v->line : 0, ConfigErrc::kUnsupportedVersion, "version", "must be 1"));
  StereoCalibration s;
  for (int i = 0; i < 2; ++i) {
    const char* key = i == 0 ? "camera_0" : "camera_1";
    const YamlNode* n = root.find(key);
    if (n == nullptr || n->kind != YamlNode::Kind::kMap)
      return unexpected(make_error(name, n ? n->line : 0, ConfigErrc::kMissingKey, key,
                                   "required camera mapping is missing"));
    auto c = camera_from_yaml(*n, name, PoseRequirement::kOptional, std::string(key) + ".");
    if (!c) return unexpected(c.error());
    // The file has one pose, camera 0's on the robot (T_robot_camera0); a per-camera pose would be ambiguous.
    if (c->has_pose)
      return unexpected(make_error(name, n->line, ConfigErrc::kUnknownKey, std::string(key) + ".T_robot_camera",
                                   "a stereo file gives camera 0's pose as T_robot_camera0 only"));
    s.models[static_cast<std::size_t>(i)] = c->calibration.model;
  }
  auto R = read_yaml_matrix(root, "R", 3, 3, false, name);
  if (!R) return unexpected(R.error());
  auto T = read_yaml_matrix(root, "T", 3, 1, true, name);
  if (!T) return unexpected(T.error());
  cv::cv2eigen(*R, s.R);
  cv::cv2eigen(*T, s.T);
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = s.R;
  if (!rigid(m))
    return unexpected(make_error(name, root.find("R")->line, ConfigErrc::kBadValue, "R", "not a rotation (orthonormal, det +1)"));
  if (!(s.T.norm() > 1e-4))
    return unexpected(make_error(name, root.find("T")->line, ConfigErrc::kBadValue, "T", "baseline must be > 0.1 mm"));
  if (const YamlNode* b = root.find("baseline_m")) {
    const auto x = b->as_real();
    if (!x) return unexpected(make_error(name, b->line, ConfigErrc::kWrongType, "baseline_m", "expected a number"));
    if (!(std::abs(*x - s.T.norm()) <= 1e-6))
      return unexpected(make_error(name, b->line, ConfigErrc::kCrossField, "baseline_m", "does not equal |T|"));
  }
  if (const YamlNode* r = root.find("rms_px")) {
    const auto x = r->as_real();
    if (!x || !std::isfinite(*x) || *x < 0.0)
      return unexpected(make_error(name, r->line, ConfigErrc::kBadValue, "rms_px", "expected a finite number >= 0"));
    s.rms_px = *x;
  }
  if (root.find("T_robot_camera0") != nullptr) {
    auto M = read_yaml_matrix(root, "T_robot_camera0", 4, 4, false, name);
    if (!M) return unexpected(M.error());
    Eigen::Matrix4d e;
    cv::cv2eigen(*M, e);
    if (!rigid(e))
      return unexpected(make_error(name, root.find("T_robot_camera0")->line, ConfigErrc::kBadValue, "T_robot_camera0",
                                   "not a rigid transform"));
    Eigen::Isometry3d iso;
    iso.matrix() = e;
    s.T_robot_camera0 = iso;
  }
  return s;
}

}  // namespace

Expected<StereoCalibration, ConfigError> load_stereo_yaml(const std::string& path) {
  auto text = read_calibration_text(path);
  if (!text) return unexpected(text.error());
  return parse_stereo_impl(*text, path);
}

Expected<StereoCalibration, ConfigError> parse_stereo_yaml(const std::string& text, const std::string& name) {
  if (text.empty()) return unexpected(make_error(name, 0, ConfigErrc::kSyntax, "", "empty stereo calibration text"));
  return parse_stereo_impl(text, name);
}

Expected<void, ConfigError> save_stereo_yaml(const std::string& path, const StereoCalibration& s) {
  return guarded(path, [&]() -> Expected<void, ConfigError> {
    // YAML whatever the name ends with: the reader reads YAML only.
    cv::FileStorage fs(path, cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    if (!fs.isOpened())
      return unexpected(make_error(path, 0, ConfigErrc::kFileUnreadable, "", "cannot open file for writing"));
    fs << "format" << "safetyd-stereo" << "version" << 1;
    write_camera_node(fs, "camera_0", s.models[0]);
    write_camera_node(fs, "camera_1", s.models[1]);
    cv::Mat R, T;
    cv::eigen2cv(s.R, R);
    cv::eigen2cv(s.T, T);
    fs << "R" << R << "T" << T;
    fs << "baseline_m" << s.T.norm();
    fs << "rms_px" << s.rms_px;
    if (s.T_robot_camera0) {
      cv::Mat M;
      const Eigen::Matrix4d m = s.T_robot_camera0->matrix();
      cv::eigen2cv(m, M);
      fs << "T_robot_camera0" << M;
    }
    fs.release();
    return {};
  });
}

// --- Points ------------------------------------------------------------------------------------------------

Expected<std::vector<std::vector<cv::Point2d>>, ConfigError> load_image_points(const std::string& path) {
  return load_points<cv::Point2d, 2>(path);
}
Expected<std::vector<std::vector<cv::Point3d>>, ConfigError> load_object_points(const std::string& path) {
  return load_points<cv::Point3d, 3>(path);
}
Expected<void, ConfigError> save_image_points(const std::string& path,
                                              const std::vector<std::vector<cv::Point2d>>& views) {
  return save_points(path, views);
}
Expected<void, ConfigError> save_object_points(const std::string& path,
                                               const std::vector<std::vector<cv::Point3d>>& views) {
  return save_points(path, views);
}

}  // namespace safetyd::config

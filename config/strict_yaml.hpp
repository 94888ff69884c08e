// A strict reader for the small YAML subset that OpenCV's cv::FileStorage writes for a calibration file:
//
//   %YAML:1.0                     (optional directive, then an optional `---` document marker)
//   key: scalar                   plain, "double-quoted" or 'single-quoted'
//   key: [ 1., 2.,                flow sequence of scalars or flow sequences, may span lines
//          3. ]
//   key: !!opencv-matrix          block mapping, indented deeper (the tag is kept)
//      rows: 3
//   key:                          block mapping, indented deeper
//   # comment                     whole-line or after a space
//
// Why our own reader: OpenCV 4.6's parser crashes or never returns on some malformed text (docs/reliability.md,
// findings of fuzz_camera_yaml), and a calibration file is untrusted input at start-up. This reader makes one
// pass over the text with fixed limits (size, depth, node count), so every input ends in a value or an error with
// a line number. Anything outside the subset (anchors, block sequences, flow mappings, multi-line scalars, tabs
// in indentation, duplicate keys) is an error, never a guess.
#pragma once

#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/expected.hpp"

namespace safetyd::config {

struct YamlNode {
  enum class Kind { kScalar, kSeq, kMap };
  Kind kind = Kind::kScalar;
  int line = 0;        // 1-based line where the node starts
  std::string tag;     // e.g. "!!opencv-matrix"; empty when none
  std::string text;    // kScalar: the value (quotes removed)
  bool quoted = false; // kScalar: written in quotes (a string, never a number)
  std::vector<YamlNode> items;     // kSeq: the items; kMap: the values, in file order
  std::vector<std::string> names;  // kMap: names[i] is the key of items[i]

  [[nodiscard]] const YamlNode* find(std::string_view key) const noexcept;
  [[nodiscard]] bool is_scalar() const noexcept { return kind == Kind::kScalar; }
  // Strict number forms: an integer is [+-]digits; a real is what strtod reads completely (plus YAML's .inf/.nan).
  [[nodiscard]] std::optional<long long> as_int() const noexcept;
  [[nodiscard]] std::optional<double> as_real() const noexcept;  // integers are reals too
};

struct YamlError {
  int line = 0;  // 1-based; 0 when the whole text is refused
  std::string message;
};

struct YamlLimits {
  std::size_t max_bytes = 1U << 20;  // a calibration file is about 1 KB
  int max_depth = 8;
  std::size_t max_nodes = 100000;
  std::size_t max_scalar = 256;
};

// The document's root mapping.
[[nodiscard]] Expected<YamlNode, YamlError> parse_strict_yaml(std::string_view text, const YamlLimits& limits = {});

}  // namespace safetyd::config

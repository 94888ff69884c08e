#include "config/strict_yaml.hpp"

#include <charconv>
#include <cmath>
#include <limits>
#include <system_error>

namespace safetyd::config {

const YamlNode* YamlNode::find(std::string_view key) const noexcept {
  if (kind != Kind::kMap) return nullptr;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i] == key) return &items[i];
  }
  return nullptr;
}

std::optional<long long> YamlNode::as_int() const noexcept {
  if (kind != Kind::kScalar || quoted || text.empty()) return std::nullopt;
  std::string_view s = text;
  if (s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return std::nullopt;
  long long v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc{} || end != s.data() + s.size()) return std::nullopt;
  return v;
}

std::optional<double> YamlNode::as_real() const noexcept {
  if (kind != Kind::kScalar || quoted || text.empty()) return std::nullopt;
  std::string_view s = text;
  const bool neg = s.front() == '-';
  if (s.front() == '+' || s.front() == '-') s.remove_prefix(1);
  if (s == ".inf" || s == ".Inf" || s == ".INF")
    return neg ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::infinity();
  if (s == ".nan" || s == ".NaN" || s == ".NAN") return std::numeric_limits<double>::quiet_NaN();
  if (s.empty() || !(std::isdigit(static_cast<unsigned char>(s.front())) || s.front() == '.')) return std::nullopt;
  double v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc{} || end != s.data() + s.size()) return std::nullopt;
  return neg ? -v : v;
}

namespace {

bool is_space(char c) { return c == ' ' || c == '\t'; }

class Parser {
 public:
  Parser(std::string_view text, const YamlLimits& limits) : t_(text), lim_(limits) {}

  Expected<YamlNode, YamlError> run() {
    if (t_.size() > lim_.max_bytes)
      return unexpected(YamlError{0, "larger than " + std::to_string(lim_.max_bytes) + " bytes"});
    for (char c : t_) {
      if (c == '\0') return unexpected(YamlError{0, "not a text file (NUL byte)"});
    }
    split_lines();
    std::size_t i = next_content(0);
    if (i < lines_.size() && content(i).substr(0, 1) == "%") {
      const std::string_view d = strip_comment(content(i));
      if (d != "%YAML:1.0" && d != "%YAML 1.0" && d != "%YAML 1.1" && d != "%YAML 1.2")
        return fail(i, "unsupported directive (expected %YAML:1.0)");
      i = next_content(i + 1);
      if (i >= lines_.size() || strip_comment(content(i)) != "---")
        return fail(i < lines_.size() ? i : lines_.size() - 1, "a %YAML directive must be followed by ---");
    }
    if (i < lines_.size() && strip_comment(content(i)) == "---") i = next_content(i + 1);
    if (i >= lines_.size()) return unexpected(YamlError{0, "no content"});
    if (lines_[i].indent != 0) return fail(i, "the top-level mapping must start in column 1");
    YamlNode root;
    root.kind = YamlNode::Kind::kMap;
    root.line = static_cast<int>(i + 1);
    if (!count_node() || !parse_map(i, 0, 1, root)) return unexpected(err_);
    // parse_map stops at the first line indented less than the map (none here) or at an end marker.
    if (pos_ < lines_.size()) {
      const std::string_view rest = strip_comment(content(pos_));
      if (rest == "...") {
        if (next_content(pos_ + 1) < lines_.size()) return fail(next_content(pos_ + 1), "text after the end marker ...");
      } else if (rest == "---") {
        return fail(pos_, "more than one document");
      } else {
        return fail(pos_, "unexpected line");
      }
    }
    return root;
  }

 private:
  struct Line {
    std::size_t begin = 0;  // offset of the first non-space character
    std::size_t end = 0;    // offset of the line end (without \r)
    int indent = 0;
    bool blank = true;      // empty or comment only
  };

  std::string_view content(std::size_t i) const { return t_.substr(lines_[i].begin, lines_[i].end - lines_[i].begin); }

  static std::string_view strip_comment(std::string_view s) {
    // Only for lines without quotes (directives, markers): a # at the start or after a space starts a comment.
    for (std::size_t k = 0; k < s.size(); ++k) {
      if (s[k] == '#' && (k == 0 || is_space(s[k - 1]))) {
        s = s.substr(0, k);
        break;
      }
    }
    while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
    return s;
  }

  void split_lines() {
    std::size_t at = 0;
    while (at <= t_.size()) {
      std::size_t eol = t_.find('\n', at);
      if (eol == std::string_view::npos) eol = t_.size();
      Line l;
      std::size_t e = eol;
      if (e > at && t_[e - 1] == '\r') --e;
      std::size_t b = at;
      while (b < e && t_[b] == ' ') ++b;
      std::size_t w = b;
      while (w < e && is_space(t_[w])) ++w;
      l.begin = b;
      l.end = e;
      l.indent = static_cast<int>(b - at);
      l.blank = w == e || t_[w] == '#';
      // A tab in the indentation of a content line is an error (YAML forbids it); the parser reports it.
      tab_indent_.push_back(!l.blank && w != b);
      lines_.push_back(l);
      if (eol == t_.size()) break;
      at = eol + 1;
    }
  }

  std::size_t next_content(std::size_t i) const {
    while (i < lines_.size() && lines_[i].blank && !tab_indent_[i]) ++i;
    return i;
  }

  Expected<YamlNode, YamlError> fail(std::size_t line_index, std::string message) {
    set_error(line_index, std::move(message));
    return unexpected(err_);
  }
  bool set_error(std::size_t line_index, std::string message) {
    err_ = YamlError{static_cast<int>(line_index + 1), std::move(message)};
    return false;
  }
  bool count_node() {
    if (++nodes_ > lim_.max_nodes) {
      err_ = YamlError{0, "more than " + std::to_string(lim_.max_nodes) + " values"};
      return false;
    }
    return true;
  }

  // A block mapping whose keys sit at column `indent`, starting at line `i`. Leaves pos_ at the first content
  // line that does not belong to it (or lines_.size()).
  bool parse_map(std::size_t i, int indent, int depth, YamlNode& map) {
    if (depth > lim_.max_depth) return set_error(i, "nested deeper than " + std::to_string(lim_.max_depth));
    while (i < lines_.size()) {
      if (tab_indent_[i]) return set_error(i, "tab in indentation");
      const Line& l = lines_[i];
      if (l.indent < indent) break;
      if (l.indent > indent) return set_error(i, "unexpected indentation");
      const std::string_view s = content(i);
      if (strip_comment(s) == "---" || strip_comment(s) == "...") break;
      if (s.size() >= 2 && s[0] == '-' && is_space(s[1])) return set_error(i, "block sequences (- item) are not supported");
      // key
      std::size_t k = 0;
      while (k < s.size() && (std::isalnum(static_cast<unsigned char>(s[k])) || s[k] == '_' || s[k] == '-' ||
                              s[k] == '.'))
        ++k;
      if (k == 0) return set_error(i, "expected a key (letters, digits, _ - .)");
      if (k >= s.size() || s[k] != ':' || (k + 1 < s.size() && !is_space(s[k + 1])))
        return set_error(i, "expected \"key: value\"");
      std::string key(s.substr(0, k));
      if (map.find(key) != nullptr) return set_error(i, "duplicate key \"" + key + "\"");
      if (key.size() > lim_.max_scalar) return set_error(i, "key too long");
      YamlNode value;
      value.line = static_cast<int>(i + 1);
      if (!count_node()) return false;
      std::size_t at = l.begin + k + 1;
      skip_spaces(at, l.end);
      if (at < l.end && t_[at] == '!') {
        const std::size_t tb = at;
        while (at < l.end && !is_space(t_[at])) ++at;
        value.tag = std::string(t_.substr(tb, at - tb));
        if (value.tag != "!!opencv-matrix") return set_error(i, "unsupported tag " + value.tag);
        skip_spaces(at, l.end);
        if (!rest_is_blank(at, l.end)) return set_error(i, "a tagged value must be a block mapping on the next lines");
      }
      std::size_t next = i + 1;
      if (rest_is_blank(at, l.end)) {
        // A block mapping indented deeper on the following lines.
        const std::size_t c = next_content(i + 1);
        if (c >= lines_.size() || tab_indent_[c] || lines_[c].indent <= indent) {
          if (c < lines_.size() && tab_indent_[c]) return set_error(c, "tab in indentation");
          return set_error(i, "\"" + key + "\" has no value");
        }
        value.kind = YamlNode::Kind::kMap;
        if (!parse_map(c, lines_[c].indent, depth + 1, value)) return false;
        next = pos_;
      } else {
        std::size_t line = i;
        if (!parse_inline_value(at, line, depth + 1, value)) return false;
        std::size_t e = lines_[line].end;
        skip_spaces(at, e);
        if (!rest_is_blank(at, e)) return set_error(line, "unexpected text after the value");
        next = next_content(line + 1);
      }
      map.names.push_back(std::move(key));
      map.items.push_back(std::move(value));
      i = next_content(next);
    }
    pos_ = i;
    return true;
  }

  void skip_spaces(std::size_t& at, std::size_t end) const {
    while (at < end && is_space(t_[at])) ++at;
  }
  bool rest_is_blank(std::size_t at, std::size_t end) const { return at >= end || t_[at] == '#'; }

  // A value after "key: " on line `line`, starting at offset `at`; a flow sequence may move `line` forward.
  bool parse_inline_value(std::size_t& at, std::size_t& line, int depth, YamlNode& out) {
    const char c = t_[at];
    if (c == '[') return parse_flow_seq(at, line, depth, out);
    if (c == '"' || c == '\'') return parse_quoted(at, line, out);
    if (c == '{') return set_error(line, "flow mappings ({...}) are not supported");
    if (c == '&' || c == '*') return set_error(line, "anchors and aliases are not supported");
    if (c == '|' || c == '>') return set_error(line, "block scalars are not supported");
    if (c == '-' && at + 1 < lines_[line].end && is_space(t_[at + 1]))
      return set_error(line, "block sequences (- item) are not supported");
    if (c == '@' || c == '`' || c == '%' || c == '?' || c == ',' || c == ']' || c == '}')
      return set_error(line, std::string("a value cannot start with ") + c);
    // Plain scalar: to the end of the line or a comment.
    const std::size_t end = lines_[line].end;
    std::size_t e = at;
    while (e < end && !(t_[e] == '#' && is_space(t_[e - 1]))) ++e;
    std::size_t last = e;
    while (last > at && is_space(t_[last - 1])) --last;
    const std::string_view v = t_.substr(at, last - at);
    if (v.find(": ") != std::string_view::npos || v.back() == ':')
      return set_error(line, "a mapping inside a value is not supported");
    if (v.size() > lim_.max_scalar) return set_error(line, "value longer than " + std::to_string(lim_.max_scalar));
    out.kind = YamlNode::Kind::kScalar;
    out.text = std::string(v);
    at = last;
    return true;
  }

  bool parse_quoted(std::size_t& at, std::size_t line, YamlNode& out) {
    const char q = t_[at];
    const std::size_t end = lines_[line].end;
    std::string v;
    ++at;
    for (;;) {
      if (at >= end) return set_error(line, "unterminated quoted string (must end on its line)");
      const char c = t_[at];
      if (c == q) {
        if (q == '\'' && at + 1 < end && t_[at + 1] == '\'') {
          v += '\'';
          at += 2;
          continue;
        }
        ++at;
        break;
      }
      if (q == '"' && c == '\\') {
        if (at + 1 >= end) return set_error(line, "unterminated escape");
        const char x = t_[at + 1];
        if (x == '"' || x == '\\' || x == '/') v += x;
        else if (x == 'n') v += '\n';
        else if (x == 't') v += '\t';
        else return set_error(line, std::string("unsupported escape \\") + x);
        at += 2;
        continue;
      }
      v += c;
      ++at;
      if (v.size() > lim_.max_scalar) return set_error(line, "value longer than " + std::to_string(lim_.max_scalar));
    }
    out.kind = YamlNode::Kind::kScalar;
    out.quoted = true;
    out.text = std::move(v);
    return true;
  }

  // Advances over spaces, line ends and comments inside a flow sequence, moving `line` along.
  bool flow_skip(std::size_t& at, std::size_t& line, std::size_t open_line) {
    for (;;) {
      const std::size_t end = lines_[line].end;
      skip_spaces(at, end);
      if (at < end && t_[at] == '#' && (at == 0 || is_space(t_[at - 1]) || t_[at - 1] == '\n')) at = end;
      if (at < end) return true;
      if (line + 1 >= lines_.size()) return set_error(open_line, "unterminated [ sequence");
      ++line;
      if (tab_indent_[line]) return set_error(line, "tab in indentation");
      at = lines_[line].begin;
    }
  }

  bool parse_flow_seq(std::size_t& at, std::size_t& line, int depth, YamlNode& out) {
    if (depth > lim_.max_depth) return set_error(line, "nested deeper than " + std::to_string(lim_.max_depth));
    out.kind = YamlNode::Kind::kSeq;
    const std::size_t open_line = line;
    ++at;  // '['
    bool need_sep = false;
    for (;;) {
      if (!flow_skip(at, line, open_line)) return false;
      const char c = t_[at];
      if (c == ']') {
        ++at;
        return true;
      }
      if (c == ',') {
        if (!need_sep) return set_error(line, "empty item in [ sequence");
        need_sep = false;
        ++at;
        continue;
      }
      if (need_sep) return set_error(line, "expected , or ] in [ sequence");
      YamlNode item;
      item.line = static_cast<int>(line + 1);
      if (!count_node()) return false;
      if (c == '[') {
        if (!parse_flow_seq(at, line, depth + 1, item)) return false;
      } else if (c == '"' || c == '\'') {
        if (!parse_quoted(at, line, item)) return false;
      } else if (c == '{' || c == '}' || c == '&' || c == '*' || c == '!' || c == '|' || c == '>') {
        return set_error(line, std::string("unsupported ") + c + " in [ sequence");
      } else {
        const std::size_t end = lines_[line].end;
        std::size_t e = at;
        while (e < end && t_[e] != ',' && t_[e] != ']' && t_[e] != '[' && t_[e] != '{' && t_[e] != '}' &&
               !(t_[e] == '#' && is_space(t_[e - 1])))
          ++e;
        std::size_t last = e;
        while (last > at && is_space(t_[last - 1])) --last;
        if (last - at > lim_.max_scalar) return set_error(line, "value longer than " + std::to_string(lim_.max_scalar));
        const std::string_view v = t_.substr(at, last - at);
        if (v.find(':') != std::string_view::npos) return set_error(line, "a mapping inside [ ] is not supported");
        item.kind = YamlNode::Kind::kScalar;
        item.text = std::string(v);
        at = e;
        if (e < end && (t_[e] == '[' || t_[e] == '{' || t_[e] == '}'))
          return set_error(line, "expected , or ] in [ sequence");
      }
      out.items.push_back(std::move(item));
      need_sep = true;
    }
  }

  std::string_view t_;
  YamlLimits lim_;
  std::vector<Line> lines_;
  std::vector<bool> tab_indent_;
  std::size_t pos_ = 0;
  std::size_t nodes_ = 0;
  YamlError err_;
};

}  // namespace

Expected<YamlNode, YamlError> parse_strict_yaml(std::string_view text, const YamlLimits& limits) {
  return Parser(text, limits).run();
}

}  // namespace safetyd::config

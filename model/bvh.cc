#include "model/bvh.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>

#include "model/error.h"
#include "model/file_util.h"

namespace charsim::model {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr double kRadToDeg = 180.0 / std::numbers::pi;

std::string Upper(std::string_view s) {
  std::string u(s);
  for (char& c : u) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return u;
}

std::string_view Trim(std::string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

std::vector<std::string_view> Split(std::string_view s) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    size_t j = i;
    while (j < s.size() && !std::isspace(static_cast<unsigned char>(s[j]))) ++j;
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

// Parses a finite number, allowing a leading '+'. Returns false on anything else.
bool ParseNumber(std::string_view token, double* value) {
  if (!token.empty() && token[0] == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  const auto [ptr, ec] = std::from_chars(token.data(), token.data() + token.size(), *value);
  return ec == std::errc() && ptr == token.data() + token.size() && std::isfinite(*value);
}

std::optional<ChannelType> ParseChannel(std::string_view token) {
  const std::string u = Upper(token);
  static const char* kNames[] = {"XPOSITION", "YPOSITION", "ZPOSITION",
                                 "XROTATION", "YROTATION", "ZROTATION"};
  for (int i = 0; i < 6; ++i) {
    if (u == kNames[i]) return static_cast<ChannelType>(i);
  }
  return std::nullopt;
}

std::string Quote(std::string_view s) {
  // Built by appending: GCC 12 warns (-Wrestrict, falsely) on "'" + std::string(...) + "'".
  std::string out;
  out.reserve(std::min<size_t>(s.size(), 40) + 5);
  out += '\'';
  out.append(s.substr(0, 40));
  if (s.size() > 40) out += "...";
  out += '\'';
  return out;
}

// Reads lines with their numbers, stripping CR and surrounding white space.
class LineReader {
 public:
  LineReader(std::istream& in, std::string source) : in_(in), source_(std::move(source)) {}
  // Next non-blank line; false at end of file.
  bool Next(std::string_view* line) {
    while (std::getline(in_, buffer_)) {
      ++line_number_;
      const std::string_view t = Trim(buffer_);
      if (!t.empty()) {
        *line = t;
        return true;
      }
    }
    return false;
  }
  int line() const { return line_number_; }
  [[noreturn]] void Fail(const std::string& what) const { throw InputError(source_, line_number_, what); }
  const std::string& source() const { return source_; }

 private:
  std::istream& in_;
  std::string source_;
  std::string buffer_;
  int line_number_ = 0;
};

// Rotation channels of a segment, as an Euler order plus how many were listed (0 to 3).
struct RotationSpec {
  int count = 0;
  int axes[3] = {0, 1, 2};
};

RotationSpec RotationsOf(const std::vector<ChannelType>& channels) {
  RotationSpec r;
  for (ChannelType c : channels) {
    if (IsRotation(c) && r.count < 3) r.axes[r.count++] = ChannelAxis(c);
  }
  return r;
}

// Completes a partial axis list into a full order (missing axes appended in X, Y, Z order).
EulerOrder CompleteOrder(const RotationSpec& r) {
  int axes[3];
  int n = 0;
  bool used[3] = {false, false, false};
  for (int i = 0; i < r.count; ++i) {
    axes[n++] = r.axes[i];
    used[r.axes[i]] = true;
  }
  for (int a = 0; a < 3 && n < 3; ++a) {
    if (!used[a]) axes[n++] = a;
  }
  return *EulerOrderFromAxes(axes[0], axes[1], axes[2]);
}

}  // namespace

void ChannelsToPosture(const Skeleton& skeleton, const BvhLayout& layout, const double* values,
                       Posture* out) {
  const int ns = skeleton.num_segments();
  out->joint_rotations.resize(skeleton.num_joints());
  bool any_joint_translation = false;
  for (int s = 1; s < ns; ++s) {
    for (ChannelType c : layout.channels[s]) any_joint_translation |= !IsRotation(c);
  }
  if (any_joint_translation) {
    out->joint_translations.resize(skeleton.num_joints());
  } else {
    out->joint_translations.clear();
  }
  int k = 0;
  for (int s = 0; s < ns; ++s) {
    Eigen::Vector3d translation =
        s == 0 ? skeleton.root_offset() : skeleton.joints()[s - 1].parent_attachment;
    Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
    for (ChannelType c : layout.channels[s]) {
      const double v = values[k++];
      if (IsRotation(c)) {
        q = q * Eigen::Quaterniond(Eigen::AngleAxisd(v * kDegToRad, Eigen::Vector3d::Unit(ChannelAxis(c))));
      } else {
        translation[ChannelAxis(c)] = v;
      }
    }
    q.normalize();
    if (s == 0) {
      out->root_position = translation;
      out->root_orientation = q;
    } else {
      out->joint_rotations[s - 1] = q;
      if (any_joint_translation) out->joint_translations[s - 1] = translation;
    }
  }
}

void PostureToChannels(const Skeleton& skeleton, const BvhLayout& layout, const Posture& posture,
                       const double* hint, double* values) {
  const int ns = skeleton.num_segments();
  const bool translated = posture.joint_translations.size() == posture.joint_rotations.size() &&
                          !posture.joint_translations.empty();
  int k = 0;
  for (int s = 0; s < ns; ++s) {
    const auto& channels = layout.channels[s];
    const Eigen::Quaterniond& q = s == 0 ? posture.root_orientation : posture.joint_rotations[s - 1];
    const Eigen::Vector3d translation =
        s == 0 ? posture.root_position
               : (translated ? posture.joint_translations[s - 1] : skeleton.joints()[s - 1].parent_attachment);
    const RotationSpec spec = RotationsOf(channels);
    Eigen::Vector3d angles = Eigen::Vector3d::Zero();  // radians, in the completed order
    Eigen::Vector3d hint_angles = Eigen::Vector3d::Zero();
    if (hint) {
      int r = 0;
      for (size_t i = 0; i < channels.size(); ++i) {
        if (IsRotation(channels[i]) && r < 3) hint_angles[r++] = hint[k + i] * kDegToRad;
      }
    }
    if (spec.count == 1) {
      // Twist about the single axis.
      const int a = spec.axes[0];
      Eigen::Quaterniond qn = q.normalized();
      double angle = 2.0 * std::atan2(qn.vec()[a], qn.w());
      angle += 2.0 * std::numbers::pi * std::round((hint_angles[0] - angle) / (2.0 * std::numbers::pi));
      angles[0] = angle;
    } else if (spec.count >= 2) {
      angles = QuaternionToEulerNear(q, CompleteOrder(spec), hint_angles);
    }
    int r = 0;
    for (ChannelType c : channels) {
      if (IsRotation(c)) {
        values[k++] = r < 3 ? angles[r++] * kRadToDeg : 0.0;
      } else {
        values[k++] = translation[ChannelAxis(c)];
      }
    }
  }
}

Clip ReadBvh(std::istream& in, const std::string& source, const BvhReadOptions& options,
             size_t size_hint) {
  LineReader reader(in, source);
  std::string_view line;
  if (!reader.Next(&line)) reader.Fail("expected HIERARCHY, got an empty file");
  if (Upper(Split(line)[0]) != "HIERARCHY") reader.Fail("expected HIERARCHY, got " + Quote(line));

  RawSkeleton raw;
  raw.source = source;
  BvhLayout layout;
  // Parse state: the stack of open nodes (index into raw.nodes, or -2 for an End Site).
  std::vector<int> stack;
  enum class Pending { kNone, kNode, kEndSite } pending = Pending::kNone;
  int pending_node = -1;
  bool seen_root = false;
  bool in_motion = false;
  std::vector<bool> has_offset, has_channels;

  auto open_node = [&](std::string_view rest, bool is_root) {
    std::string name(Trim(rest));
    bool brace = false;
    if (!name.empty() && name.back() == '{') {
      name.pop_back();
      name = std::string(Trim(name));
      brace = true;
    }
    if (name.empty()) reader.Fail(std::string("expected a name after ") + (is_root ? "ROOT" : "JOINT") + ", got nothing");
    if (static_cast<int>(raw.nodes.size()) >= options.max_joints) {
      reader.Fail(fmt::format("too many joints: more than {} are not supported", options.max_joints));
    }
    RawSkeleton::Node n;
    n.name = name;
    n.line = reader.line();
    n.parent = stack.empty() ? -1 : stack.back();
    raw.nodes.push_back(std::move(n));
    layout.channels.emplace_back();
    has_offset.push_back(false);
    has_channels.push_back(false);
    pending = Pending::kNode;
    pending_node = static_cast<int>(raw.nodes.size()) - 1;
    return brace;
  };
  auto open_brace = [&]() {
    if (pending == Pending::kNone) reader.Fail("expected ROOT, JOINT or End Site before '{'");
    if (static_cast<int>(stack.size()) >= options.max_depth) {
      reader.Fail(fmt::format("nesting deeper than {} levels is not supported", options.max_depth));
    }
    if (pending == Pending::kEndSite) {
      const int owner = stack.back();
      raw.nodes[owner].end_sites.push_back({raw.nodes[owner].name + "_end", Eigen::Vector3d::Zero()});
      stack.push_back(-2 - owner);  // End Site of `owner`
    } else {
      stack.push_back(pending_node);
    }
    pending = Pending::kNone;
  };

  while (reader.Next(&line)) {
    const std::vector<std::string_view> tok = Split(line);
    const std::string kw = Upper(tok[0]);
    if (pending != Pending::kNone && kw != "{") reader.Fail("expected '{', got " + Quote(line));
    if (kw == "ROOT") {
      if (seen_root) reader.Fail("multiple ROOT hierarchies are not supported");
      if (!stack.empty()) reader.Fail("expected JOINT inside a hierarchy, got ROOT");
      seen_root = true;
      if (open_node(line.substr(4), true)) open_brace();
    } else if (kw == "JOINT") {
      if (stack.empty()) reader.Fail("expected ROOT before JOINT");
      if (stack.back() < 0) reader.Fail("expected '}' closing the End Site, got JOINT");
      if (open_node(line.substr(5), false)) open_brace();
    } else if (kw == "END" || kw == "END_SITE" || kw == "ENDSITE") {
      if (stack.empty() || stack.back() < 0) reader.Fail("expected End Site inside a joint");
      if (kw == "END" && (tok.size() < 2 || Upper(tok[1]).rfind("SITE", 0) != 0)) {
        reader.Fail("expected 'End Site', got " + Quote(line));
      }
      pending = Pending::kEndSite;
      if (tok.back() == "{" || std::string(tok.back()).ends_with("{")) open_brace();
    } else if (kw == "{") {
      open_brace();
    } else if (kw == "}") {
      if (stack.empty()) reader.Fail("expected MOTION, got an unmatched '}'");
      stack.pop_back();
    } else if (kw == "OFFSET") {
      if (stack.empty()) reader.Fail("expected OFFSET inside a joint");
      if (tok.size() != 4) reader.Fail(fmt::format("expected 3 numbers after OFFSET, got {}", tok.size() - 1));
      Eigen::Vector3d v;
      for (int i = 0; i < 3; ++i) {
        if (!ParseNumber(tok[i + 1], &v[i])) reader.Fail("expected a number, got " + Quote(tok[i + 1]));
      }
      const int top = stack.back();
      if (top >= 0) {
        raw.nodes[top].offset = v;
        has_offset[top] = true;
      } else {
        raw.nodes[-2 - top].end_sites.back().offset = v;
      }
    } else if (kw == "CHANNELS") {
      if (stack.empty() || stack.back() < 0) reader.Fail("expected CHANNELS inside a ROOT or JOINT");
      const int top = stack.back();
      if (has_channels[top]) reader.Fail("duplicate CHANNELS for '" + raw.nodes[top].name + "'");
      double count_d;
      if (tok.size() < 2 || !ParseNumber(tok[1], &count_d) || count_d != std::floor(count_d) ||
          count_d < 0 || count_d > 6) {
        reader.Fail("expected a channel count from 0 to 6, got " + Quote(tok.size() < 2 ? "" : tok[1]));
      }
      const int count = static_cast<int>(count_d);
      if (static_cast<int>(tok.size()) - 2 != count) {
        reader.Fail(fmt::format("expected {} channel names, got {}", count, tok.size() - 2));
      }
      bool seen[6] = {false, false, false, false, false, false};
      for (int i = 0; i < count; ++i) {
        const auto c = ParseChannel(tok[i + 2]);
        if (!c) reader.Fail("expected a channel name (Xposition ... Zrotation), got " + Quote(tok[i + 2]));
        if (seen[static_cast<int>(*c)]) reader.Fail("duplicate channel " + Quote(tok[i + 2]));
        seen[static_cast<int>(*c)] = true;
        layout.channels[top].push_back(*c);
      }
      has_channels[top] = true;
    } else if (kw == "MOTION") {
      if (!stack.empty()) reader.Fail(fmt::format("expected '}}' ({} still open), got MOTION", stack.size()));
      in_motion = true;
      break;
    } else {
      reader.Fail("expected ROOT, JOINT, End Site, OFFSET, CHANNELS, '{', '}' or MOTION, got " + Quote(tok[0]));
    }
  }
  if (!seen_root) reader.Fail("expected ROOT, got end of file");
  if (!stack.empty()) reader.Fail(fmt::format("unexpected end of file: expected '}}' ({} still open)", stack.size()));
  for (size_t i = 0; i < raw.nodes.size(); ++i) {
    if (!has_offset[i]) throw InputError(source, raw.nodes[i].line, "expected OFFSET for '" + raw.nodes[i].name + "'");
  }

  // Joint data from the channels: rotation channel count decides the DoF.
  for (size_t i = 0; i < raw.nodes.size(); ++i) {
    const RotationSpec r = RotationsOf(layout.channels[i]);
    RawSkeleton::Node& n = raw.nodes[i];
    n.euler_order = CompleteOrder(r);
    if (r.count == 0) {
      n.dof = 0;
    } else if (r.count == 1) {
      n.dof = 1;
      n.axis = Eigen::Vector3d::Unit(r.axes[0]);
    } else {
      n.dof = 3;
    }
  }

  Clip clip;
  clip.source = source;
  clip.skeleton = Skeleton::Build(raw);
  clip.layout = std::move(layout);
  const int nc = clip.layout.num_channels();

  if (in_motion) {
    // "Frames: N" then "Frame Time: dt".
    auto header_value = [&](const char* key, const char* expected) -> std::string_view {
      if (!reader.Next(&line)) reader.Fail(std::string("expected '") + expected + "', got end of file");
      const size_t colon = line.find(':');
      std::string head = Upper(Trim(line.substr(0, colon == std::string_view::npos ? line.size() : colon)));
      std::string compact;
      for (char c : head) {
        if (!std::isspace(static_cast<unsigned char>(c))) compact += c;
      }
      if (colon == std::string_view::npos || compact != key) {
        reader.Fail(std::string("expected '") + expected + "', got " + Quote(line));
      }
      return Trim(line.substr(colon + 1));
    };
    double frames_d;
    const std::string_view frames_text = header_value("FRAMES", "Frames: N");
    if (!ParseNumber(frames_text, &frames_d) || frames_d < 0 || frames_d != std::floor(frames_d)) {
      reader.Fail("expected a whole number of frames, got " + Quote(frames_text));
    }
    double frame_time;
    const std::string_view time_text = header_value("FRAMETIME", "Frame Time: seconds");
    if (!ParseNumber(time_text, &frame_time) || !(frame_time > 0)) {
      reader.Fail("expected a positive frame time, got " + Quote(time_text));
    }
    clip.motion.frame_time = frame_time;
    // Reserve no more frames than the rest of the file could hold (two bytes per value at least).
    const double max_by_size = size_hint > 0 ? static_cast<double>(size_hint) / std::max(1, 2 * nc) + 1 : 1e5;
    const size_t reserve = static_cast<size_t>(std::min({frames_d, max_by_size, 1e7}));
    clip.motion.frames.reserve(reserve);
    clip.raw_channels.reserve(reserve * nc);
    std::vector<double> values(nc);
    const double frames_total = frames_d;
    for (double f = 0; f < frames_total; ++f) {
      if (!reader.Next(&line)) {
        reader.Fail(fmt::format("unexpected end of file: expected {} frames, got {}", frames_total,
                                clip.motion.frames.size()));
      }
      // Fast split of the row into numbers.
      int count = 0;
      size_t i = 0;
      while (i < line.size()) {
        while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
        if (i >= line.size()) break;
        size_t j = i;
        while (j < line.size() && !std::isspace(static_cast<unsigned char>(line[j]))) ++j;
        if (count >= nc) {
          reader.Fail(fmt::format("expected {} values in frame {}, got more", nc, clip.motion.frames.size()));
        }
        if (!ParseNumber(line.substr(i, j - i), &values[count])) {
          reader.Fail("expected a number, got " + Quote(line.substr(i, j - i)));
        }
        ++count;
        i = j;
      }
      if (count != nc) {
        reader.Fail(fmt::format("expected {} values in frame {}, got {}", nc, clip.motion.frames.size(), count));
      }
      Posture p;
      ChannelsToPosture(clip.skeleton, clip.layout, values.data(), &p);
      clip.motion.frames.push_back(std::move(p));
      for (double v : values) clip.raw_channels.push_back(v);
    }
    int extra = 0;
    while (reader.Next(&line)) ++extra;
    if (extra > 0) {
      clip.warnings.push_back(fmt::format("{}: declares {} frames but has {} more data rows; they were ignored",
                                          source, frames_total, extra));
    }
  }

  const Posture first = clip.motion.frames.empty() ? Posture::Rest(clip.skeleton.num_joints())
                                                   : clip.motion.frames.front();
  clip.units = DetectUnits(clip.skeleton, first);
  if (options.up_axis) {
    clip.units.up_axis = *options.up_axis;
    clip.units.detected = false;
  }
  if (!options.unit.empty()) {
    const auto m = MetresPerUnit(options.unit);
    if (!m) throw InputError(fmt::format("unknown unit '{}': expected m, cm, mm, inch or cmu", options.unit));
    clip.units.metres_per_unit = *m;
    clip.units.name = options.unit;
    clip.units.detected = false;
  }
  if (options.translation_scale) {
    if (!(*options.translation_scale > 0) || !std::isfinite(*options.translation_scale)) {
      throw InputError(fmt::format("expected a positive translation scale, got {}", *options.translation_scale));
    }
    clip.units.translation_scale = *options.translation_scale;
  } else {
    const TranslationScaleFit fit = FitTranslationScale(clip.skeleton, clip.motion, clip.units.up_axis);
    if (fit.confident) {
      clip.units.translation_scale = fit.scale;
      clip.warnings.push_back(fmt::format(
          "{}: the root's translation is in other units than the OFFSETs: scaled by {:.4g}, a foot is still in {:.0f} % of "
          "the frames (as written: {:.0f} %); character.translation_scale: 1 keeps it as written",
          source, fit.scale, 100 * fit.still_scaled, 100 * fit.still_as_written));
    }
  }
  if (clip.units.translation_scale != 1.0) ScaleRootTranslation(clip.units.translation_scale, &clip.motion);
  return clip;
}

Clip ReadBvhFile(const std::string& path, const BvhReadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, "cannot open file");
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  return ReadBvh(in, path, options, ec ? 0 : static_cast<size_t>(size));
}

void WriteBvh(std::ostream& out, const Skeleton& skeleton, const BvhLayout& layout,
              const Motion& motion, const BvhWriteOptions& options) {
  std::string buf;
  buf.reserve(1 << 16);
  auto indent = [&](int depth) { buf.append(static_cast<size_t>(depth), '\t'); };
  auto vec = [&](const Eigen::Vector3d& v) {
    fmt::format_to(std::back_inserter(buf), "{:.{}g} {:.{}g} {:.{}g}", v.x(), options.precision, v.y(),
                   options.precision, v.z(), options.precision);
  };
  buf += "HIERARCHY\n";
  // Depth-first output; children of a segment are its child joints in order.
  struct Item {
    int segment;
    int depth;
    bool close;
  };
  std::vector<Item> todo = {{0, 0, false}};
  while (!todo.empty()) {
    const Item it = todo.back();
    todo.pop_back();
    if (it.close) {
      indent(it.depth);
      buf += "}\n";
      continue;
    }
    const Segment& seg = skeleton.segments()[it.segment];
    indent(it.depth);
    buf += it.segment == 0 ? "ROOT " : "JOINT ";
    buf += seg.name;
    buf += '\n';
    indent(it.depth);
    buf += "{\n";
    indent(it.depth + 1);
    buf += "OFFSET ";
    vec(it.segment == 0 ? skeleton.root_offset() : skeleton.joints()[it.segment - 1].parent_attachment);
    buf += '\n';
    indent(it.depth + 1);
    fmt::format_to(std::back_inserter(buf), "CHANNELS {}", layout.channels[it.segment].size());
    for (ChannelType c : layout.channels[it.segment]) {
      buf += ' ';
      buf += ChannelName(c);
    }
    buf += '\n';
    for (const EndSite& e : seg.end_sites) {
      indent(it.depth + 1);
      buf += "End Site\n";
      indent(it.depth + 1);
      buf += "{\n";
      indent(it.depth + 2);
      buf += "OFFSET ";
      vec(e.offset);
      buf += '\n';
      indent(it.depth + 1);
      buf += "}\n";
    }
    todo.push_back({it.segment, it.depth, true});
    for (auto j = seg.child_joints.rbegin(); j != seg.child_joints.rend(); ++j) {
      todo.push_back({skeleton.joints()[j->value()].child.value(), it.depth + 1, false});
    }
  }
  buf += "MOTION\n";
  fmt::format_to(std::back_inserter(buf), "Frames: {}\nFrame Time: {}\n", motion.frames.size(), motion.frame_time);
  out.write(buf.data(), static_cast<std::streamsize>(buf.size()));

  const int nc = layout.num_channels();
  std::vector<double> values(nc), hint(nc, 0.0);
  const bool have_hints = options.hint_channels && !options.hint_channels->empty() && nc > 0;
  const size_t hint_frames = have_hints ? options.hint_channels->size() / nc : 0;
  Posture scaled;
  for (size_t f = 0; f < motion.frames.size(); ++f) {
    if (have_hints) {
      const double t = f * motion.frame_time;
      const double ht = options.hint_frame_time > 0 ? options.hint_frame_time : motion.frame_time;
      const size_t hf = std::min(hint_frames - 1, static_cast<size_t>(std::llround(t / ht)));
      for (int c = 0; c < nc; ++c) hint[c] = (*options.hint_channels)[hf * nc + c];
    }
    if (options.translation_scale != 1.0) {
      scaled = motion.frames[f];
      scaled.root_position /= options.translation_scale;
    }
    PostureToChannels(skeleton, layout, options.translation_scale != 1.0 ? scaled : motion.frames[f], &hint[0], values.data());
    if (!have_hints) hint = values;
    buf.clear();
    for (int c = 0; c < nc; ++c) {
      if (c) buf += ' ';
      // Normalise negative zero so outputs do not differ by sign bits of zero.
      const double v = values[c] == 0.0 ? 0.0 : values[c];
      fmt::format_to(std::back_inserter(buf), "{:.{}g}", v, options.precision);
    }
    buf += '\n';
    out.write(buf.data(), static_cast<std::streamsize>(buf.size()));
  }
}

void WriteBvhFile(const std::string& path, const Skeleton& skeleton, const BvhLayout& layout,
                  const Motion& motion, const BvhWriteOptions& options) {
  WriteFileAtomically(path, [&](std::ostream& out) { WriteBvh(out, skeleton, layout, motion, options); });
}

}  // namespace charsim::model

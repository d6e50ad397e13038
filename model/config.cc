#include "model/config.h"

#include <fmt/format.h>

#include "model/embedded.h"
#include "model/error.h"
#include "model/yaml_util.h"

namespace charsim {
namespace {

std::string Join(const std::string& path, const std::string& key) { return path.empty() ? key : path + "." + key; }

const char* KindName(const YAML::Node& n) {
  if (n.IsMap()) return "a map";
  if (n.IsSequence()) return "a list";
  if (n.IsNull()) return "nothing";
  return "a value";
}

enum class ScalarKind { kNumber, kBool, kString };

ScalarKind KindOf(const YAML::Node& n) {
  const std::string& s = n.Scalar();
  if (s == "true" || s == "false") return ScalarKind::kBool;
  try {
    (void)n.as<double>();
    return ScalarKind::kNumber;
  } catch (const YAML::Exception&) {
    return ScalarKind::kString;
  }
}

// Checks `value` against the template `tmpl` without merging (used for "*" entries).
void CheckAgainst(const YAML::Node& tmpl, const YAML::Node& value, const std::string& file, const std::string& path);

void CheckScalar(const YAML::Node& tmpl, const YAML::Node& value, const std::string& file, const std::string& path) {
  if (!value.IsScalar()) {
    throw InputError(file, LineOf(value), fmt::format("expected a value for '{}', got {}", path, KindName(value)));
  }
  const ScalarKind want = KindOf(tmpl);
  const ScalarKind got = KindOf(value);
  if (want == ScalarKind::kString) return;  // any scalar reads as text
  if (want != got) {
    throw InputError(file, LineOf(value),
                     fmt::format("expected {} for '{}', got '{}'", want == ScalarKind::kBool ? "true or false" : "a number",
                                 path, value.Scalar()));
  }
}

void CheckAgainst(const YAML::Node& tmpl, const YAML::Node& value, const std::string& file, const std::string& path) {
  if (tmpl.IsMap()) {
    if (!value.IsMap()) throw InputError(file, LineOf(value), fmt::format("expected a map for '{}', got {}", path, KindName(value)));
    std::vector<std::string> keys;
    for (const auto& kv : tmpl) keys.push_back(kv.first.Scalar());
    const YAML::Node star = tmpl["<any>"];
    for (const auto& kv : value) {
      const std::string key = kv.first.Scalar();
      if (tmpl[key]) {
        CheckAgainst(tmpl[key], kv.second, file, Join(path, key));
      } else if (star) {
        CheckAgainst(star, kv.second, file, Join(path, key));
      } else {
        const std::string near = NearestName(key, keys);
        throw InputError(file, LineOf(kv.first),
                         fmt::format("unknown key '{}'{}", Join(path, key), near.empty() ? "" : " (did you mean '" + Join(path, near) + "'?)"));
      }
    }
  } else if (tmpl.IsSequence()) {
    if (!value.IsSequence()) throw InputError(file, LineOf(value), fmt::format("expected a list for '{}', got {}", path, KindName(value)));
    if (tmpl.size() > 0) {
      for (const auto& v : value) CheckAgainst(tmpl[0], v, file, path + "[]");
    }
  } else if (tmpl.IsScalar()) {
    CheckScalar(tmpl, value, file, path);
  }
}

}  // namespace

YAML::Node DefaultConfig() {
  const auto text = FindEmbedded("configs/defaults.yaml");
  return ParseYaml(std::string(*text), "configs/defaults.yaml");
}

void MergeConfig(YAML::Node base, const YAML::Node& overlay, const std::string& file, const std::string& path) {
  if (!overlay || overlay.IsNull()) return;
  if (!base.IsMap()) {
    CheckAgainst(base, overlay, file, path);
    return;
  }
  if (!overlay.IsMap()) throw InputError(file, LineOf(overlay), fmt::format("expected a map for '{}', got {}", path.empty() ? "the config" : path, KindName(overlay)));
  std::vector<std::string> keys;
  for (const auto& kv : base) keys.push_back(kv.first.Scalar());
  const YAML::Node& const_base = base;
  const YAML::Node star = const_base["<any>"];
  for (const auto& kv : overlay) {
    const std::string key = kv.first.Scalar();
    const std::string full = Join(path, key);
    if (key != "<any>" && const_base[key]) {
      YAML::Node target = base[key];
      if (target.IsMap()) {
        MergeConfig(target, kv.second, file, full);
      } else {
        CheckAgainst(target, kv.second, file, full);
        base[key] = kv.second;  // shared, not cloned: a clone loses the file line marks
      }
    } else if (star) {
      CheckAgainst(star, kv.second, file, full);
      base[key] = kv.second;  // shared, not cloned: a clone loses the file line marks
    } else {
      const std::string near = NearestName(key, keys);
      throw InputError(file, LineOf(kv.first),
                       fmt::format("unknown key '{}'{}", full, near.empty() ? "" : " (did you mean '" + Join(path, near) + "'?)"));
    }
  }
}

void SetConfigValue(YAML::Node base, const std::string& assignment) {
  const size_t eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw InputError("--set", 0, "expected key.path=value, got '" + assignment + "'");
  }
  const std::string key = assignment.substr(0, eq);
  const std::string value_text = assignment.substr(eq + 1);
  YAML::Node value;
  try {
    value = YAML::Load(value_text);
  } catch (const YAML::Exception&) {
    value = YAML::Node(value_text);
  }
  // Build the nested overlay {a: {b: {c: value}}}.
  std::vector<std::string> parts;
  size_t start = 0;
  while (true) {
    const size_t dot = key.find('.', start);
    parts.push_back(key.substr(start, dot == std::string::npos ? std::string::npos : dot - start));
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  YAML::Node overlay = value;
  for (auto it = parts.rbegin(); it != parts.rend(); ++it) {
    YAML::Node m(YAML::NodeType::Map);
    m[*it] = overlay;
    overlay.reset(m);  // rebind: plain assignment would overwrite the referenced node
  }
  try {
    MergeConfig(base, overlay, "--set " + key, "");
  } catch (const InputError& e) {
    throw InputError(e.file(), 0, e.message());  // a line of the one-line value says nothing
  }
}

YAML::Node ConfigAt(const YAML::Node& root, const std::string& path, bool required) {
  YAML::Node n;
  n.reset(root);
  size_t start = 0;
  while (true) {
    const size_t dot = path.find('.', start);
    const std::string part = path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (!n.IsMap() || !static_cast<const YAML::Node&>(n)[part]) {
      if (required) throw InputError("config", 0, "missing key '" + path + "'");
      return YAML::Node();
    }
    n.reset(n[part]);
    if (dot == std::string::npos) return n;
    start = dot + 1;
  }
}

std::string DumpConfig(const YAML::Node& root) {
  YAML::Emitter out;
  out << YAML::Block << root;
  return std::string(out.c_str()) + "\n";
}

std::string ConfigHash(const YAML::Node& root) {
  const std::string text = DumpConfig(root);
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return fmt::format("{:016x}", h);
}

}  // namespace charsim

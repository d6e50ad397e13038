#include "model/yaml_util.h"

#include <fmt/format.h>

#include <cmath>

#include "model/error.h"

namespace charsim {

YAML::Node ParseYaml(const std::string& text, const std::string& file) {
  try {
    return YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InputError(file, e.mark.line >= 0 ? e.mark.line + 1 : 0, "YAML syntax error: " + e.msg);
  }
}

void CheckKeys(const YAML::Node& map, const std::vector<std::string>& allowed, const std::string& file,
               const std::string& where) {
  if (!map.IsMap()) throw InputError(file, LineOf(map), "expected a map for " + where);
  for (const auto& kv : map) {
    const std::string key = kv.first.Scalar();
    bool ok = false;
    for (const std::string& a : allowed) ok |= (a == key);
    if (!ok) {
      const std::string near = NearestName(key, allowed);
      throw InputError(file, LineOf(kv.first),
                       fmt::format("unknown key '{}' in {}{}", key, where,
                                   near.empty() ? "" : " (did you mean '" + near + "'?)"));
    }
  }
}

double ReadDouble(const YAML::Node& node, const std::string& file, const std::string& what) {
  if (node.IsScalar()) {
    try {
      const double v = node.as<double>();
      if (std::isfinite(v)) return v;
    } catch (const YAML::Exception&) {
    }
  }
  throw InputError(file, LineOf(node),
                   fmt::format("expected a number for {}, got '{}'", what, node.IsScalar() ? node.Scalar() : "a non-scalar"));
}

int ReadInt(const YAML::Node& node, const std::string& file, const std::string& what) {
  const double v = ReadDouble(node, file, what);
  if (v != std::floor(v) || std::abs(v) > 2e9) {
    throw InputError(file, LineOf(node), fmt::format("expected a whole number for {}, got '{}'", what, node.Scalar()));
  }
  return static_cast<int>(v);
}

bool ReadBool(const YAML::Node& node, const std::string& file, const std::string& what) {
  if (node.IsScalar()) {
    const std::string& s = node.Scalar();
    if (s == "true" || s == "True" || s == "yes" || s == "on") return true;
    if (s == "false" || s == "False" || s == "no" || s == "off") return false;
  }
  throw InputError(file, LineOf(node), fmt::format("expected true or false for {}, got '{}'", what,
                                                    node.IsScalar() ? node.Scalar() : "a non-scalar"));
}

std::string ReadString(const YAML::Node& node, const std::string& file, const std::string& what) {
  if (!node.IsScalar()) throw InputError(file, LineOf(node), "expected a string for " + what);
  return node.Scalar();
}

std::vector<double> ReadNumbers(const YAML::Node& node, int n, const std::string& file, const std::string& what) {
  if (!node.IsSequence() || (n >= 0 && static_cast<int>(node.size()) != n)) {
    throw InputError(file, LineOf(node),
                     n >= 0 ? fmt::format("expected a list of {} numbers for {}", n, what)
                            : "expected a list of numbers for " + what);
  }
  std::vector<double> out;
  for (const auto& v : node) out.push_back(ReadDouble(v, file, what));
  return out;
}

Eigen::Vector3d ReadVector3(const YAML::Node& node, const std::string& file, const std::string& what) {
  const auto v = ReadNumbers(node, 3, file, what);
  return {v[0], v[1], v[2]};
}

}  // namespace charsim

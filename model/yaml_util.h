// Strict YAML reading helpers: every error names file and line, unknown keys suggest the nearest.
#pragma once

#include <yaml-cpp/yaml.h>

#include <Eigen/Core>
#include <string>
#include <vector>

namespace charsim {

// 1-based line of a node (0 if unknown).
inline int LineOf(const YAML::Node& node) { return node.Mark().line >= 0 ? node.Mark().line + 1 : 0; }

// Parses YAML text; a syntax error becomes InputError(file:line: ...).
YAML::Node ParseYaml(const std::string& text, const std::string& file);

// Throws InputError when `map` is not a map or has a key outside `allowed`
// ("unknown key 'kpp' (did you mean 'kp'?)").
void CheckKeys(const YAML::Node& map, const std::vector<std::string>& allowed, const std::string& file,
               const std::string& where);

// Typed reads that throw InputError "file:line: expected X, got Y".
double ReadDouble(const YAML::Node& node, const std::string& file, const std::string& what);
int ReadInt(const YAML::Node& node, const std::string& file, const std::string& what);
bool ReadBool(const YAML::Node& node, const std::string& file, const std::string& what);
std::string ReadString(const YAML::Node& node, const std::string& file, const std::string& what);
// A sequence of exactly `n` numbers (n = -1: any length).
std::vector<double> ReadNumbers(const YAML::Node& node, int n, const std::string& file, const std::string& what);
Eigen::Vector3d ReadVector3(const YAML::Node& node, const std::string& file, const std::string& what);

}  // namespace charsim

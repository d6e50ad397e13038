// Strict configuration trees: defaults from configs/defaults.yaml, overlaid by files and
// key.path=value overrides, every key and type checked against the defaults (Drake-style strict
// YAML). The effective tree is what reports record and hash.
#pragma once

#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <string>

namespace charsim {

// The embedded defaults (configs/defaults.yaml), freshly parsed.
YAML::Node DefaultConfig();

// Overlays `overlay` (read from `file`) onto `base` at `path` ("" for the root, "character" for a
// character file). Every key must exist in `base` (or the map has an "<any>" template entry), and every value
// must have the type of its default (number, bool, string, list, map). Throws InputError
// "file:line: unknown key 'control.kpscale' (did you mean 'control.kp_scale'?)".
void MergeConfig(YAML::Node base, const YAML::Node& overlay, const std::string& file, const std::string& path);

// Applies one "key.path=value" override (value parsed as YAML: 0.5, true, [1, 2], text).
void SetConfigValue(YAML::Node base, const std::string& assignment);

// The node at "a.b.c", or an invalid node; throws InputError when the key does not exist and
// `required` is set.
YAML::Node ConfigAt(const YAML::Node& root, const std::string& path, bool required = true);

// Deterministic YAML text of a tree (block style, keys in the defaults' order).
std::string DumpConfig(const YAML::Node& root);

// 64-bit FNV-1a hash of DumpConfig, as 16 hex digits.
std::string ConfigHash(const YAML::Node& root);

}  // namespace charsim

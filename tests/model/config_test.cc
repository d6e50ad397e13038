// Strict config trees: unknown keys, wrong types, --set overrides, hashing.
#include <gtest/gtest.h>

#include "model/config.h"
#include "model/error.h"
#include "model/yaml_util.h"

namespace charsim {
namespace {

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "no error";
}

TEST(Config, DefaultsCarryEveryDocumentedSection) {
  const YAML::Node c = DefaultConfig();
  for (const char* k : {"seed", "sim", "control", "fall", "output", "character"}) EXPECT_TRUE(c[k]) << k;
  EXPECT_EQ(c["control"]["tracker"].as<std::string>(), "spd");
  EXPECT_EQ(c["control"]["assist"]["enabled"].as<bool>(), false);
}

TEST(Config, SetOverridesAndChecksTypes) {
  YAML::Node c = DefaultConfig();
  SetConfigValue(c, "control.kp_scale=0.5");
  SetConfigValue(c, "control.assist.enabled=true");
  SetConfigValue(c, "character.joints.Left*={dof: hinge}");
  EXPECT_DOUBLE_EQ(c["control"]["kp_scale"].as<double>(), 0.5);
  EXPECT_TRUE(c["control"]["assist"]["enabled"].as<bool>());
  EXPECT_EQ(c["character"]["joints"]["Left*"]["dof"].as<std::string>(), "hinge");
  EXPECT_EQ(ErrorOf([&] { SetConfigValue(c, "control.kpscale=1"); }), "--set control.kpscale: unknown key 'control.kpscale' (did you mean 'control.kp_scale'?)");
  EXPECT_EQ(ErrorOf([&] { SetConfigValue(c, "control.kp_scale=big"); }), "--set control.kp_scale: expected a number for 'control.kp_scale', got 'big'");
  EXPECT_EQ(ErrorOf([&] { SetConfigValue(c, "control.assist.enabled=3"); }), "--set control.assist.enabled: expected true or false for 'control.assist.enabled', got '3'");
  EXPECT_EQ(ErrorOf([&] { SetConfigValue(c, "character.joints.X={dofs: 1}"); }), "--set character.joints.X: unknown key 'character.joints.X.dofs' (did you mean 'character.joints.X.dof'?)");
  EXPECT_EQ(ErrorOf([&] { SetConfigValue(c, "noequals"); }), "--set: expected key.path=value, got 'noequals'");
}

TEST(Config, FilesMergeStrictlyWithLines) {
  YAML::Node c = DefaultConfig();
  MergeConfig(c, ParseYaml("sim:\n  timestep: 0.002\n", "a.yaml"), "a.yaml", "");
  EXPECT_DOUBLE_EQ(c["sim"]["timestep"].as<double>(), 0.002);
  EXPECT_EQ(ErrorOf([&] { MergeConfig(c, ParseYaml("sim:\n  timestpe: 0.002\n", "b.yaml"), "b.yaml", ""); }),
            "b.yaml:2: unknown key 'sim.timestpe' (did you mean 'sim.timestep'?)");
  EXPECT_EQ(ErrorOf([&] { MergeConfig(c, ParseYaml("sim: 3\n", "c.yaml"), "c.yaml", ""); }), "c.yaml:1: expected a map for 'sim', got a value");
}

TEST(Config, HashFollowsContent) {
  YAML::Node a = DefaultConfig(), b = DefaultConfig();
  EXPECT_EQ(ConfigHash(a), ConfigHash(b));
  EXPECT_EQ(DumpConfig(a), DumpConfig(b));
  SetConfigValue(b, "seed=1");
  EXPECT_NE(ConfigHash(a), ConfigHash(b));
  EXPECT_EQ(ConfigHash(a).size(), 16u);
}

}  // namespace
}  // namespace charsim

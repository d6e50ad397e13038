// Helpers shared by the tests: paths, seeded random postures, tolerance matchers.
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "model/clip.h"
#include "model/posture.h"
#include "model/skeleton.h"

namespace charsim::testing {

// ../shared next to the repository (may be absent).
std::string SharedDir();
// Train and edge BVH files, sorted; empty when ../shared is absent.
std::vector<std::string> TrainClips();
std::vector<std::string> EdgeClips();
// The repository root and the built charsim binary.
std::string SourceDir();
std::string CharsimBinary();

// Skips the current test with a clear message when ../shared/mocap is absent.
#define CHARSIM_REQUIRE_SHARED()                                                                 \
  do {                                                                                           \
    if (::charsim::testing::TrainClips().empty())                                                \
      GTEST_SKIP() << "../shared/mocap/train is absent: skipping the tests on real mocap clips"; \
  } while (0)

// Skips a long quality test (minutes under ASan) in the sanitized build, where it would only
// repeat, far slower, the code paths that the shorter tests already run; `make test` runs it.
#ifdef CHARSIM_TEST_SANITIZED
#define CHARSIM_SKIP_WHEN_SANITIZED() \
  GTEST_SKIP() << "a long quality test: run by `make test` (Release), skipped in the sanitized build"
#else
#define CHARSIM_SKIP_WHEN_SANITIZED() \
  do {                                \
  } while (0)
#endif

// A random unit quaternion from `rng` (uniform over rotations).
Eigen::Quaterniond RandomRotation(std::mt19937_64& rng);
// A posture with random joint rotations of up to `max_angle` radians and a random root.
model::Posture RandomPosture(const model::Skeleton& skeleton, std::mt19937_64& rng, double max_angle);

// Rotations equal up to sign, within `tol` radians.
::testing::AssertionResult SameRotation(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b, double tol);
::testing::AssertionResult NearVector(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double tol);

// Runs a shell command, returning its exit code; stdout+stderr into `output` if given.
int RunCommand(const std::string& command, std::string* output = nullptr);

// A fresh empty temporary directory, removed at destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  const std::filesystem::path& path() const { return path_; }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

// Writes `text` to `path`.
void WriteText(const std::string& path, const std::string& text);
std::string ReadText(const std::string& path);

// Writes the embedded keyframed walk to `path` as BVH with its root moving 8 times too little for
// its OFFSETs (a file re-exported with a scale on its bones only). Returns the motion written.
model::Motion WriteShrunkWalk(const std::string& path);

}  // namespace charsim::testing

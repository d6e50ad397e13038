#include "tests/test_support.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <sys/wait.h>
#include <unistd.h>

#include "model/bvh.h"
#include "model/keyframe_io.h"
#include "model/rotation.h"

namespace charsim::testing {
namespace {

std::vector<std::string> ListBvh(const std::string& dir) {
  std::vector<std::string> out;
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) return out;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() == ".bvh") out.push_back(e.path().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

std::string SharedDir() { return CHARSIM_SHARED_DIR; }
std::vector<std::string> TrainClips() { return ListBvh(SharedDir() + "/mocap/train"); }
std::vector<std::string> EdgeClips() { return ListBvh(SharedDir() + "/mocap/edge"); }
std::string SourceDir() { return CHARSIM_SOURCE_DIR; }
std::string CharsimBinary() { return CHARSIM_BINARY; }

Eigen::Quaterniond RandomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized();
}

model::Posture RandomPosture(const model::Skeleton& skeleton, std::mt19937_64& rng, double max_angle) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  model::Posture p = model::Posture::Rest(skeleton.num_joints());
  p.root_position = Eigen::Vector3d(u(rng), u(rng) + 1.0, u(rng));
  p.root_orientation = RandomRotation(rng);
  for (int j = 0; j < skeleton.num_joints(); ++j) {
    const model::Joint& joint = skeleton.joints()[j];
    if (joint.dof == 0) continue;
    if (joint.dof == 1) {
      p.joint_rotations[j] = Eigen::AngleAxisd(max_angle * u(rng), joint.axis);
    } else {
      p.joint_rotations[j] = model::EulerToQuaternion(Eigen::Vector3d(u(rng), u(rng), u(rng)) * max_angle, joint.euler_order);
    }
  }
  return p;
}

::testing::AssertionResult SameRotation(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b, double tol) {
  const double angle = model::AngleBetween(a, b);
  if (angle <= tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << fmt::format("rotations differ by {:.3g} rad (tol {:.3g}): ({} {} {} {}) vs ({} {} {} {})", angle, tol, a.w(),
                                                      a.x(), a.y(), a.z(), b.w(), b.x(), b.y(), b.z());
}

::testing::AssertionResult NearVector(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double tol) {
  const double d = (a - b).norm();
  if (d <= tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << fmt::format("({:.9g}, {:.9g}, {:.9g}) vs ({:.9g}, {:.9g}, {:.9g}): distance {:.3g} > {:.3g}", a.x(), a.y(),
                                                      a.z(), b.x(), b.y(), b.z(), d, tol);
}

int RunCommand(const std::string& command, std::string* output) {
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buf;
  std::string out;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) out.append(buf.data(), n);
  const int status = pclose(pipe);
  if (output) *output = out;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TempDir::TempDir() {
  static int counter = 0;
  path_ = std::filesystem::temp_directory_path() / fmt::format("charsim_test_{}_{}", ::getpid(), counter++);
  std::filesystem::remove_all(path_);
  std::filesystem::create_directories(path_);
}

TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

model::Motion WriteShrunkWalk(const std::string& path) {
  const model::Clip walk = model::ReadMotionFile("configs/motions/walk.yaml");
  model::Motion shrunk = walk.motion;
  model::ScaleRootTranslation(1.0 / 8, &shrunk);
  model::WriteBvhFile(path, walk.skeleton, walk.layout, shrunk);
  return shrunk;
}

}  // namespace charsim::testing

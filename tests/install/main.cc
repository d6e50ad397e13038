// A project outside charsim that finds it with find_package(charsim) and links charsim::model.
#include <iostream>
#include <model/keyframe_io.h>
#include <model/kinematics.h>

int main() {
  const auto clip = charsim::model::ReadMotionFile("configs/motions/walk.yaml");
  charsim::model::SkeletonPose pose;
  charsim::model::ForwardKinematics(clip.skeleton, clip.motion.frames.back(), &pose);
  std::cout << clip.skeleton.num_segments() << " segments, " << clip.motion.num_frames() << " frames\n";
  return clip.skeleton.num_segments() == 21 ? 0 : 1;
}

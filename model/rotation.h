// Rotations: Euler angles in the six Tait-Bryan orders <-> quaternion <-> matrix.
//
// Convention (BVH's): an order names the axes in channel order, and the rotation is intrinsic,
// R = R_first(a0) * R_second(a1) * R_third(a2), applied to column vectors. All angles in radians.
#pragma once

#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <vector>

namespace charsim::model {

// The six Tait-Bryan axis orders, named by the axes in channel order.
enum class EulerOrder { kXYZ, kXZY, kYXZ, kYZX, kZXY, kZYX };

// The three axis indices (0 = X, 1 = Y, 2 = Z) of `order`, in channel order.
Eigen::Vector3i AxesOf(EulerOrder order);

// "XYZ", "ZXY", ... for `order`.
std::string ToString(EulerOrder order);

// Parses "XYZ", "zxy", ... ; nullopt for anything else.
std::optional<EulerOrder> ParseEulerOrder(const std::string& text);

// The order whose axes are `axes` (a permutation of 0, 1, 2), or nullopt.
std::optional<EulerOrder> EulerOrderFromAxes(int a0, int a1, int a2);

// Rotation for Euler angles `angles` (radians, in channel order) of `order`.
Eigen::Quaterniond EulerToQuaternion(const Eigen::Vector3d& angles, EulerOrder order);

// Euler angles (radians, channel order) of rotation matrix `r` in `order`. The middle angle is in
// [-pi/2, pi/2], the others in (-pi, pi]. At gimbal lock (|middle| = pi/2) the third angle is 0
// and the first carries the whole remaining rotation.
Eigen::Vector3d MatrixToEuler(const Eigen::Matrix3d& r, EulerOrder order);

// As MatrixToEuler for a unit quaternion.
Eigen::Vector3d QuaternionToEuler(const Eigen::Quaterniond& q, EulerOrder order);

// Of the Euler angle sets that give the same rotation as `q` in `order` (the two branches,
// each angle shifted by multiples of 2*pi), the one nearest to `hint` (radians). Used to keep
// exported curves continuous and to reproduce a file's own angle conventions.
Eigen::Vector3d QuaternionToEulerNear(const Eigen::Quaterniond& q, EulerOrder order,
                                      const Eigen::Vector3d& hint);

// Rotation vector (axis * angle, radians, angle in [0, pi]) of a unit quaternion: the
// quaternion logarithm times two, taking the shortest arc.
Eigen::Vector3d QuaternionToRotationVector(const Eigen::Quaterniond& q);

// Inverse of QuaternionToRotationVector.
Eigen::Quaterniond RotationVectorToQuaternion(const Eigen::Vector3d& v);

// Angle (radians, [0, pi]) between two rotations.
double AngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

// Mean of rotations: the normalized sum of the quaternions, each taken on the first one's side
// (q and -q are one rotation); for rotations that stay within a few tens of degrees of each other
// it is the rotation nearest to all of them. Identity for none; the first when the sum vanishes.
Eigen::Quaterniond MeanRotation(const std::vector<Eigen::Quaterniond>& rotations);

}  // namespace charsim::model

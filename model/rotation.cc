#include "model/rotation.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <numbers>

namespace charsim::model {
namespace {

constexpr double kPi = std::numbers::pi;

// Even permutations of (X, Y, Z) give +1, odd ones -1.
double Parity(const Eigen::Vector3i& axes) {
  return ((axes[1] - axes[0] + 3) % 3 == 1) ? 1.0 : -1.0;
}

// `a` shifted by a multiple of 2*pi to lie nearest to `target`.
double WrapNear(double a, double target) {
  return a + 2.0 * kPi * std::round((target - a) / (2.0 * kPi));
}

}  // namespace

Eigen::Vector3i AxesOf(EulerOrder order) {
  switch (order) {
    case EulerOrder::kXYZ: return {0, 1, 2};
    case EulerOrder::kXZY: return {0, 2, 1};
    case EulerOrder::kYXZ: return {1, 0, 2};
    case EulerOrder::kYZX: return {1, 2, 0};
    case EulerOrder::kZXY: return {2, 0, 1};
    case EulerOrder::kZYX: return {2, 1, 0};
  }
  return {0, 1, 2};
}

std::string ToString(EulerOrder order) {
  const Eigen::Vector3i a = AxesOf(order);
  std::string s;
  for (int i = 0; i < 3; ++i) s += static_cast<char>('X' + a[i]);
  return s;
}

std::optional<EulerOrder> ParseEulerOrder(const std::string& text) {
  if (text.size() != 3) return std::nullopt;
  int axes[3];
  for (int i = 0; i < 3; ++i) {
    const char c = static_cast<char>(std::toupper(static_cast<unsigned char>(text[i])));
    if (c < 'X' || c > 'Z') return std::nullopt;
    axes[i] = c - 'X';
  }
  return EulerOrderFromAxes(axes[0], axes[1], axes[2]);
}

std::optional<EulerOrder> EulerOrderFromAxes(int a0, int a1, int a2) {
  for (EulerOrder o : {EulerOrder::kXYZ, EulerOrder::kXZY, EulerOrder::kYXZ, EulerOrder::kYZX,
                       EulerOrder::kZXY, EulerOrder::kZYX}) {
    if (AxesOf(o) == Eigen::Vector3i(a0, a1, a2)) return o;
  }
  return std::nullopt;
}

Eigen::Quaterniond EulerToQuaternion(const Eigen::Vector3d& angles, EulerOrder order) {
  const Eigen::Vector3i axes = AxesOf(order);
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  for (int i = 0; i < 3; ++i) {
    q = q * Eigen::Quaterniond(Eigen::AngleAxisd(angles[i], Eigen::Vector3d::Unit(axes[i])));
  }
  return q.normalized();
}

Eigen::Vector3d MatrixToEuler(const Eigen::Matrix3d& r, EulerOrder order) {
  const Eigen::Vector3i axes = AxesOf(order);
  const int i = axes[0], j = axes[1], k = axes[2];
  const double s = Parity(axes);
  // For R = R_i(a) R_j(b) R_k(c): R(i,k) = s sin b, R(j,k) = -s sin a cos b,
  // R(k,k) = cos a cos b, R(i,j) = -s cos b sin c, R(i,i) = cos b cos c.
  const double sin_b = s * r(i, k);
  const double cos_b = std::hypot(r(i, i), r(i, j));
  Eigen::Vector3d out;
  out[1] = std::atan2(sin_b, cos_b);
  if (cos_b > 1e-9) {
    out[0] = std::atan2(-s * r(j, k), r(k, k));
    out[2] = std::atan2(-s * r(i, j), r(i, i));
  } else {
    // Gimbal lock: R = R_i(a) R_j(b) with c = 0; column j of R is R_i(a) e_j.
    out[0] = std::atan2(s * r(k, j), r(j, j));
    out[2] = 0.0;
  }
  return out;
}

Eigen::Vector3d QuaternionToEuler(const Eigen::Quaterniond& q, EulerOrder order) {
  return MatrixToEuler(q.normalized().toRotationMatrix(), order);
}

Eigen::Vector3d QuaternionToEulerNear(const Eigen::Quaterniond& q, EulerOrder order,
                                      const Eigen::Vector3d& hint) {
  const Eigen::Matrix3d r = q.normalized().toRotationMatrix();
  Eigen::Vector3d a = MatrixToEuler(r, order);
  if (std::abs(std::abs(a[1]) - kPi / 2) < 1e-6) {
    // Near gimbal lock only a0 +/- a2 is defined: keep the hint's third angle and solve the first
    // from R * R_k(-c) = R_i(a0) R_j(a1).
    const int k = AxesOf(order)[2];
    const Eigen::Matrix3d rk = Eigen::AngleAxisd(-hint[2], Eigen::Vector3d::Unit(k)).toRotationMatrix();
    a = MatrixToEuler(r * rk, order);
    a[2] += hint[2];
  }
  // The other branch: (a0 + pi, pi - a1, a2 + pi) is the same rotation.
  const Eigen::Vector3d b(a[0] + kPi, kPi - a[1], a[2] + kPi);
  Eigen::Vector3d best;
  double best_distance = INFINITY;
  for (const Eigen::Vector3d& candidate : {a, b}) {
    Eigen::Vector3d c;
    for (int i = 0; i < 3; ++i) c[i] = WrapNear(candidate[i], hint[i]);
    const double d = (c - hint).squaredNorm();
    if (d < best_distance) {
      best_distance = d;
      best = c;
    }
  }
  return best;
}

Eigen::Vector3d QuaternionToRotationVector(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const double sin_half = q.vec().norm();
  if (sin_half < 1e-12) return 2.0 * q.vec();  // first order; exact limit at identity
  const double angle = 2.0 * std::atan2(sin_half, q.w());
  return q.vec() * (angle / sin_half);
}

Eigen::Quaterniond RotationVectorToQuaternion(const Eigen::Vector3d& v) {
  const double angle = v.norm();
  if (angle < 1e-12) return Eigen::Quaterniond(1.0, 0.5 * v.x(), 0.5 * v.y(), 0.5 * v.z()).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, v / angle));
}

double AngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  // atan2 of the relative rotation keeps full precision near zero (acos of the dot does not).
  const Eigen::Quaterniond r = a.normalized().conjugate() * b.normalized();
  return 2.0 * std::atan2(r.vec().norm(), std::abs(r.w()));
}

Eigen::Quaterniond MeanRotation(const std::vector<Eigen::Quaterniond>& rotations) {
  if (rotations.empty()) return Eigen::Quaterniond::Identity();
  const Eigen::Vector4d first = rotations.front().normalized().coeffs();
  Eigen::Vector4d sum = Eigen::Vector4d::Zero();
  for (const Eigen::Quaterniond& q : rotations) {
    const Eigen::Vector4d v = q.normalized().coeffs();
    sum += v.dot(first) < 0 ? Eigen::Vector4d(-v) : v;
  }
  if (sum.norm() < 1e-12) return rotations.front().normalized();
  return Eigen::Quaterniond(sum.normalized());
}

}  // namespace charsim::model

#include "model/skin.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include "model/error.h"

namespace charsim::model {

using Eigen::Vector3d;
using Eigen::Vector3f;

namespace {

Eigen::Isometry3d SegmentTransform(const SkeletonPose& pose, int s) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = pose.segment_orientations[s].toRotationMatrix();
  t.translation() = pose.segment_positions[s];
  return t;
}

double SegmentDistance(const Vector3d& p, const Vector3d& a, const Vector3d& b) {
  const Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - (a + t * ab)).norm();
}

// Polynomial smooth minimum (blends within k).
double SmoothMin(double a, double b, double k) {
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - h * h * k * 0.25;
}

}  // namespace

void SkinModel::Check() const {
  if (weights_.size() != mesh_.positions.size() || mesh_.normals.size() != mesh_.positions.size()) {
    throw InputError("skin", 0, fmt::format("expected one normal and one weight set per vertex: {} vertices, {} normals, {} weights",
                                            mesh_.positions.size(), mesh_.normals.size(), weights_.size()));
  }
  for (const auto& tri : mesh_.triangles) {
    for (uint32_t v : tri) {
      if (v >= mesh_.positions.size()) throw InputError("skin", 0, fmt::format("triangle vertex {} out of range", v));
    }
  }
  for (size_t v = 0; v < weights_.size(); ++v) {
    double sum = 0;
    for (int k = 0; k < 4; ++k) {
      if (weights_[v].weight[k] < 0 || weights_[v].segment[k] >= skeleton_->num_segments()) {
        throw InputError("skin", 0, fmt::format("vertex {}: bad segment or negative weight", v));
      }
      sum += weights_[v].weight[k];
    }
    if (std::abs(sum - 1.0) > 1e-4) throw InputError("skin", 0, fmt::format("vertex {}: weights sum to {}, expected 1", v, sum));
  }
}

SkinModel::SkinModel(const Skeleton& skeleton, SkinMesh mesh, std::vector<VertexWeights> weights, const Posture& bind)
    : skeleton_(&skeleton), mesh_(std::move(mesh)), weights_(std::move(weights)), bind_(bind) {
  Check();
  ForwardKinematics(skeleton, bind_, &bind_pose_);
  inverse_bind_.resize(skeleton.num_segments());
  for (int s = 0; s < skeleton.num_segments(); ++s) inverse_bind_[s] = Eigen::Affine3d(SegmentTransform(bind_pose_, s).inverse().matrix());
  skinning_.resize(skeleton.num_segments());
}

SkinModel::SkinModel(const Skeleton& skeleton, SkinMesh mesh, std::vector<VertexWeights> weights, std::vector<Eigen::Affine3d> inverse_bind)
    : skeleton_(&skeleton),
      mesh_(std::move(mesh)),
      weights_(std::move(weights)),
      bind_(Posture::Rest(skeleton.num_joints())),
      inverse_bind_(std::move(inverse_bind)),
      explicit_bind_(true) {
  Check();
  if (static_cast<int>(inverse_bind_.size()) != skeleton.num_segments()) {
    throw InputError("skin", 0, fmt::format("expected {} inverse bind transforms, got {}", skeleton.num_segments(), inverse_bind_.size()));
  }
  ForwardKinematics(skeleton, bind_, &bind_pose_);
  skinning_.resize(skeleton.num_segments());
}

void SkinModel::Skin(const SkeletonPose& pose, SkinMesh* out) const {
  const int ns = skeleton_->num_segments();
  // A segment exactly where it was bound moves its vertices not at all: copied, not multiplied
  // (so the bind posture reproduces the bind mesh bit for bit).
  unchanged_.resize(ns);
  for (int s = 0; s < ns; ++s) {
    unchanged_[s] = !explicit_bind_ && pose.segment_positions[s] == bind_pose_.segment_positions[s] &&
                    pose.segment_orientations[s].coeffs() == bind_pose_.segment_orientations[s].coeffs();
    skinning_[s] = (SegmentTransform(pose, s) * inverse_bind_[s]).matrix().topRows<3>();
  }
  const size_t n = mesh_.positions.size();
  out->positions.resize(n);
  out->normals.resize(n);
  if (out->triangles.size() != mesh_.triangles.size()) out->triangles = mesh_.triangles;
  for (size_t v = 0; v < n; ++v) {
    const VertexWeights& w = weights_[v];
    bool still = true;
    for (int k = 0; k < 4 && still; ++k) still = w.weight[k] == 0.0f || unchanged_[w.segment[k]];
    if (still) {
      out->positions[v] = mesh_.positions[v];
      out->normals[v] = mesh_.normals[v];
      continue;
    }
    Eigen::Matrix<double, 3, 4> m = w.weight[0] * skinning_[w.segment[0]];
    for (int k = 1; k < 4; ++k) {
      if (w.weight[k] != 0.0f) m += w.weight[k] * skinning_[w.segment[k]];
    }
    const Vector3d p = mesh_.positions[v].cast<double>();
    out->positions[v] = (m.leftCols<3>() * p + m.col(3)).cast<float>();
    const Vector3d nrm = m.leftCols<3>() * mesh_.normals[v].cast<double>();
    const double len = nrm.norm();
    out->normals[v] = (len > 0 ? Vector3d(nrm / len) : nrm).cast<float>();
  }
}

std::vector<Capsule> BoneCapsules(const Skeleton& skeleton, const Posture& bind, double radius_fraction) {
  SkeletonPose pose;
  ForwardKinematics(skeleton, bind, &pose);
  Vector3d lo = Vector3d::Constant(INFINITY), hi = -lo;
  for (const auto& p : pose.joint_positions) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  for (const auto& p : pose.end_site_positions) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const double height = std::isfinite(lo.x()) ? (hi - lo).maxCoeff() : 1.0;
  const double r = radius_fraction * height;
  // Bones nearer the trunk carry more of the body: thicker by the share of segments below them.
  std::vector<int> below(skeleton.num_segments(), 1);
  for (int s = skeleton.num_segments() - 1; s > 0; --s) {
    below[skeleton.joint(skeleton.segment(SegmentIndex(s)).parent_joint).parent.value()] += below[s];
  }
  std::vector<Capsule> out;
  for (int s = 0; s < skeleton.num_segments(); ++s) {
    const double share = static_cast<double>(below[s]) / skeleton.num_segments();
    const Segment& seg = skeleton.segment(SegmentIndex(s));
    std::vector<Vector3d> ends;
    for (JointIndex j : seg.child_joints) ends.push_back(skeleton.joint(j).parent_attachment);
    for (const EndSite& e : seg.end_sites) ends.push_back(e.offset);
    for (const Vector3d& e : ends) {
      const double len = e.norm();
      if (len < 1e-9 * height) continue;
      // Short bones (fingers, toes) get thinner capsules.
      out.push_back({s, Vector3d::Zero(), e, std::min(r * (0.7 + 1.6 * std::sqrt(share)), 0.45 * len)});
    }
  }
  return out;
}

SkinModel GenerateSkin(const Skeleton& skeleton, const Posture& bind, const std::vector<Capsule>& capsules, int cells) {
  if (capsules.empty()) throw InputError("skin", 0, "expected at least one capsule");
  if (cells < 4 || cells > 512) throw InputError("skin", 0, "expected 4..512 cells");
  SkeletonPose pose;
  ForwardKinematics(skeleton, bind, &pose);
  // Capsules in world coordinates (bind posture).
  struct WorldCapsule {
    int segment;
    Vector3d a, b;
    double r;
  };
  std::vector<WorldCapsule> caps;
  Vector3d lo = Vector3d::Constant(INFINITY), hi = -lo;
  double r_mean = 0;
  for (const Capsule& c : capsules) {
    const Eigen::Isometry3d t = SegmentTransform(pose, c.segment);
    WorldCapsule w{c.segment, t * c.a, t * c.b, c.radius};
    caps.push_back(w);
    lo = lo.cwiseMin(w.a - Vector3d::Constant(c.radius)).cwiseMin(w.b - Vector3d::Constant(c.radius));
    hi = hi.cwiseMax(w.a + Vector3d::Constant(c.radius)).cwiseMax(w.b + Vector3d::Constant(c.radius));
    r_mean += c.radius;
  }
  r_mean /= caps.size();
  const double blend = 0.6 * r_mean;  // smooth-union width
  const double h = (hi - lo).maxCoeff() / cells;
  lo -= Vector3d::Constant(2 * h);
  hi += Vector3d::Constant(2 * h);
  const Eigen::Vector3i n = ((hi - lo) / h).array().ceil().cast<int>();
  auto field = [&](const Vector3d& p) {
    double f = INFINITY;
    for (const WorldCapsule& c : caps) {
      const double d = SegmentDistance(p, c.a, c.b) - c.r;
      f = std::isfinite(f) ? SmoothMin(f, d, blend) : d;
    }
    return f;
  };
  const int nx = n.x() + 1, ny = n.y() + 1, nz = n.z() + 1;
  auto index = [&](int x, int y, int z) { return (static_cast<int64_t>(z) * ny + y) * nx + x; };
  auto point = [&](int64_t i) {
    const int x = static_cast<int>(i % nx), y = static_cast<int>((i / nx) % ny), z = static_cast<int>(i / (static_cast<int64_t>(nx) * ny));
    return Vector3d(lo + h * Vector3d(x, y, z));
  };
  std::vector<double> values(static_cast<size_t>(nx) * ny * nz);
  for (int z = 0; z < nz; ++z) {
    for (int y = 0; y < ny; ++y) {
      for (int x = 0; x < nx; ++x) values[index(x, y, z)] = field(lo + h * Vector3d(x, y, z));
    }
  }
  auto gradient = [&](const Vector3d& p) {
    const double e = 0.05 * h;
    Vector3d g;
    for (int k = 0; k < 3; ++k) {
      Vector3d d = Vector3d::Zero();
      d[k] = e;
      g[k] = field(p + d) - field(p - d);
    }
    return g;
  };

  SkinMesh mesh;
  std::unordered_map<uint64_t, uint32_t> edge_vertex;
  const uint64_t npoints = values.size();
  auto vertex_on = [&](int64_t a, int64_t b) {
    if (a > b) std::swap(a, b);
    const uint64_t key = static_cast<uint64_t>(a) * npoints + static_cast<uint64_t>(b);
    const auto it = edge_vertex.find(key);
    if (it != edge_vertex.end()) return it->second;
    const double fa = values[a], fb = values[b];
    const double t = fa / (fa - fb);
    const Vector3d p = point(a) + t * (point(b) - point(a));
    const uint32_t id = static_cast<uint32_t>(mesh.positions.size());
    mesh.positions.push_back(p.cast<float>());
    mesh.normals.push_back(gradient(p).normalized().cast<float>());
    edge_vertex.emplace(key, id);
    return id;
  };
  // Cube corners and the six tetrahedra around the 0-6 diagonal.
  static const int corner[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
  static const int tets[6][4] = {{0, 5, 1, 6}, {0, 1, 2, 6}, {0, 2, 3, 6}, {0, 3, 7, 6}, {0, 7, 4, 6}, {0, 4, 5, 6}};
  for (int z = 0; z < n.z(); ++z) {
    for (int y = 0; y < n.y(); ++y) {
      for (int x = 0; x < n.x(); ++x) {
        int64_t ids[8];
        for (int c = 0; c < 8; ++c) ids[c] = index(x + corner[c][0], y + corner[c][1], z + corner[c][2]);
        for (const auto& tet : tets) {
          int in[4], out[4], ni = 0, no = 0;
          for (int k = 0; k < 4; ++k) {
            if (values[ids[tet[k]]] < 0) in[ni++] = tet[k];
            else out[no++] = tet[k];
          }
          if (ni == 0 || ni == 4) continue;
          // Orientation from the tetrahedron's corners (exact on the grid), not from the
          // interpolated vertices, which can be slivers: with (a, b, c, d) positively oriented,
          // the triangle on edges a-b, a-c, a-d faces away from a.
          auto positive = [&](int a, int b, int c, int d) {
            const Eigen::Vector3i pa(corner[a][0], corner[a][1], corner[a][2]);
            const Eigen::Vector3i u = Eigen::Vector3i(corner[b][0], corner[b][1], corner[b][2]) - pa;
            const Eigen::Vector3i v = Eigen::Vector3i(corner[c][0], corner[c][1], corner[c][2]) - pa;
            const Eigen::Vector3i w = Eigen::Vector3i(corner[d][0], corner[d][1], corner[d][2]) - pa;
            return u.dot(v.cross(w)) > 0;
          };
          if (ni == 1 || ni == 3) {
            const int apex = ni == 1 ? in[0] : out[0];
            const int* o = ni == 1 ? out : in;
            const uint32_t a = vertex_on(ids[apex], ids[o[0]]), b = vertex_on(ids[apex], ids[o[1]]), c = vertex_on(ids[apex], ids[o[2]]);
            // Faces away from the apex: outwards when the apex is inside.
            const bool away = positive(apex, o[0], o[1], o[2]);
            if (away == (ni == 1)) mesh.triangles.push_back({a, b, c});
            else mesh.triangles.push_back({a, c, b});
          } else {
            const uint32_t a = vertex_on(ids[in[0]], ids[out[0]]), b = vertex_on(ids[in[0]], ids[out[1]]);
            const uint32_t c = vertex_on(ids[in[1]], ids[out[1]]), d = vertex_on(ids[in[1]], ids[out[0]]);
            if (positive(in[0], in[1], out[0], out[1])) {
              mesh.triangles.push_back({a, b, c});
              mesh.triangles.push_back({a, c, d});
            } else {
              mesh.triangles.push_back({a, c, b});
              mesh.triangles.push_back({a, d, c});
            }
          }
        }
      }
    }
  }

  // Weights: by each segment's distance to its own capsules, falling off over about a radius.
  std::vector<VertexWeights> weights(mesh.positions.size());
  const double falloff = 0.35 * r_mean;
  std::vector<double> seg_dist(skeleton.num_segments());
  std::vector<int> order(skeleton.num_segments());
  for (size_t v = 0; v < mesh.positions.size(); ++v) {
    std::fill(seg_dist.begin(), seg_dist.end(), INFINITY);
    const Vector3d p = mesh.positions[v].cast<double>();
    for (const WorldCapsule& c : caps) seg_dist[c.segment] = std::min(seg_dist[c.segment], SegmentDistance(p, c.a, c.b) - c.r);
    std::iota(order.begin(), order.end(), 0);
    std::partial_sort(order.begin(), order.begin() + std::min<int>(4, order.size()), order.end(),
                      [&](int a, int b) { return seg_dist[a] < seg_dist[b] || (seg_dist[a] == seg_dist[b] && a < b); });
    VertexWeights& w = weights[v];
    double wsum = 0;
    std::array<double, 4> raw{0, 0, 0, 0};
    for (int k = 0; k < std::min<int>(4, order.size()); ++k) {
      if (!std::isfinite(seg_dist[order[k]])) break;
      raw[k] = std::exp(-(seg_dist[order[k]] - seg_dist[order[0]]) / falloff);
      if (raw[k] < 1e-3) raw[k] = 0;
      wsum += raw[k];
    }
    for (int k = 0; k < 4; ++k) {
      w.segment[k] = static_cast<uint16_t>(raw[k] > 0 ? order[k] : order[0]);
      w.weight[k] = static_cast<float>(raw[k] / wsum);
    }
    // Exact unit sum in float.
    float fsum = 0;
    for (int k = 1; k < 4; ++k) fsum += w.weight[k];
    w.weight[0] = 1.0f - fsum;
  }
  return SkinModel(skeleton, std::move(mesh), std::move(weights), bind);
}

}  // namespace charsim::model

#include "model/assimp_io.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <set>

#include "model/error.h"

#ifdef CHARSIM_HAVE_ASSIMP
#include <assimp/Importer.hpp>
#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#endif

namespace charsim::model {

#ifndef CHARSIM_HAVE_ASSIMP

bool HaveAssimp() { return false; }
Clip ReadAssimpFile(const std::string& path) {
  throw InputError(path, 0, "this charsim was built without Assimp (Debian package libassimp-dev): FBX and Collada cannot be read");
}
std::optional<SkinModel> ReadAssimpSkin(const std::string& path, const Skeleton&) { return ReadAssimpFile(path), std::nullopt; }

#else

namespace {

using Eigen::Matrix4d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

Matrix4d ToEigen(const aiMatrix4x4& m) {
  Matrix4d out;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) out(r, c) = m[r][c];
  }
  return out;
}

// The rotation of a transform with uniform or non-uniform scale (columns normalized, then
// orthogonalized through a quaternion).
Quaterniond RotationOf(const Matrix4d& m) {
  Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
  for (int c = 0; c < 3; ++c) r.col(c).normalize();
  return Quaterniond(r).normalized();
}

template <typename Key>
double KeyTime(const Key& k) {
  return k.mTime;
}

// Linear (vectors) or spherical (quaternions) interpolation of a key track at time t (ticks).
Vector3d SampleVector(const aiVectorKey* keys, unsigned n, double t, const Vector3d& fallback) {
  if (n == 0) return fallback;
  if (t <= keys[0].mTime) return Vector3d(keys[0].mValue.x, keys[0].mValue.y, keys[0].mValue.z);
  for (unsigned i = 1; i < n; ++i) {
    if (t <= keys[i].mTime) {
      const double a = (t - keys[i - 1].mTime) / std::max(1e-12, keys[i].mTime - keys[i - 1].mTime);
      const Vector3d p(keys[i - 1].mValue.x, keys[i - 1].mValue.y, keys[i - 1].mValue.z), q(keys[i].mValue.x, keys[i].mValue.y, keys[i].mValue.z);
      return (1 - a) * p + a * q;
    }
  }
  return Vector3d(keys[n - 1].mValue.x, keys[n - 1].mValue.y, keys[n - 1].mValue.z);
}

Quaterniond SampleRotation(const aiQuatKey* keys, unsigned n, double t, const Quaterniond& fallback) {
  auto q = [&](unsigned i) { return Quaterniond(keys[i].mValue.w, keys[i].mValue.x, keys[i].mValue.y, keys[i].mValue.z).normalized(); };
  if (n == 0) return fallback;
  if (t <= keys[0].mTime) return q(0);
  for (unsigned i = 1; i < n; ++i) {
    if (t <= keys[i].mTime) {
      const double a = (t - keys[i - 1].mTime) / std::max(1e-12, keys[i].mTime - keys[i - 1].mTime);
      return q(i - 1).slerp(a, q(i));
    }
  }
  return q(n - 1);
}

}  // namespace

bool HaveAssimp() { return true; }

Clip ReadAssimpFile(const std::string& path) {
  Assimp::Importer importer;
  // Collapse FBX pivot helper nodes into their joints.
  importer.SetPropertyBool(AI_CONFIG_IMPORT_FBX_PRESERVE_PIVOTS, false);
  const aiScene* scene = importer.ReadFile(path, 0);
  if (!scene || !scene->mRootNode) throw InputError(path, 0, std::string("cannot read: ") + importer.GetErrorString());
  if (scene->mNumAnimations == 0) throw InputError(path, 0, "expected an animation, the file has none");
  const aiAnimation* anim = scene->mAnimations[0];
  std::map<std::string, const aiNodeAnim*> channel;
  for (unsigned i = 0; i < anim->mNumChannels; ++i) channel[anim->mChannels[i]->mNodeName.C_Str()] = anim->mChannels[i];
  if (channel.empty()) throw InputError(path, 0, "the first animation has no node channels");

  // Parents, and the animated nodes.
  std::map<const aiNode*, const aiNode*> parent;
  std::vector<const aiNode*> animated;
  std::function<void(const aiNode*)> walk = [&](const aiNode* n) {
    if (channel.count(n->mName.C_Str())) animated.push_back(n);
    for (unsigned i = 0; i < n->mNumChildren; ++i) {
      parent[n->mChildren[i]] = n;
      walk(n->mChildren[i]);
    }
  };
  walk(scene->mRootNode);
  if (animated.empty()) throw InputError(path, 0, "no node of the scene matches the animation's channels");
  auto ancestors = [&](const aiNode* n) {
    std::vector<const aiNode*> chain;
    for (; n; n = parent.count(n) ? parent[n] : nullptr) chain.push_back(n);
    std::reverse(chain.begin(), chain.end());
    return chain;
  };
  // The lowest common ancestor of the animated nodes, or the single animated root itself.
  std::vector<const aiNode*> common = ancestors(animated[0]);
  for (const aiNode* n : animated) {
    const auto c = ancestors(n);
    size_t k = 0;
    while (k < common.size() && k < c.size() && common[k] == c[k]) ++k;
    common.resize(k);
  }
  if (common.empty()) throw InputError(path, 0, "the animated nodes share no ancestor");
  const aiNode* root = common.back();
  // A common ancestor that is not itself animated and has one animated child path: start at the
  // first animated node below it (armature objects are not bones).
  while (!channel.count(root->mName.C_Str())) {
    const aiNode* next = nullptr;
    int branches = 0;
    for (unsigned i = 0; i < root->mNumChildren; ++i) {
      const aiNode* c = root->mChildren[i];
      bool has = false;
      for (const aiNode* a : animated) {
        for (const aiNode* x = a; x && !has; x = parent.count(x) ? parent[x] : nullptr) has = x == c;
      }
      if (has) {
        next = c;
        ++branches;
      }
    }
    if (branches != 1) break;
    root = next;
  }
  std::set<const aiNode*> keep;
  for (const aiNode* a : animated) {
    for (const aiNode* x = a; x; x = parent.count(x) ? parent[x] : nullptr) {
      keep.insert(x);
      if (x == root) break;
    }
  }
  // Depth-first order from the root.
  std::vector<const aiNode*> order;
  std::map<const aiNode*, int> index;
  std::function<void(const aiNode*)> collect = [&](const aiNode* n) {
    index[n] = static_cast<int>(order.size());
    order.push_back(n);
    for (unsigned i = 0; i < n->mNumChildren; ++i) {
      if (keep.count(n->mChildren[i])) collect(n->mChildren[i]);
    }
  };
  collect(root);
  Matrix4d above = Matrix4d::Identity();  // the static transform above the skeleton's root
  for (const aiNode* x = parent.count(root) ? parent[root] : nullptr; x; x = parent.count(x) ? parent[x] : nullptr) above = ToEigen(x->mTransformation) * above;

  const size_t nn = order.size();
  // Global transforms of the kept nodes for given local transforms.
  auto globals = [&](const std::vector<Matrix4d>& local, std::vector<Matrix4d>* out) {
    out->resize(nn);
    for (size_t i = 0; i < nn; ++i) {
      const Matrix4d& p = i == 0 ? above : (*out)[index[parent[order[i]]]];
      (*out)[i] = p * local[i];
    }
  };
  std::vector<Matrix4d> local(nn), rest_global, global;
  for (size_t i = 0; i < nn; ++i) local[i] = ToEigen(order[i]->mTransformation);
  globals(local, &rest_global);
  std::vector<Quaterniond> rest_rot(nn);
  for (size_t i = 0; i < nn; ++i) rest_rot[i] = RotationOf(rest_global[i]);

  RawSkeleton raw;
  raw.source = path;
  std::set<std::string> names;
  for (size_t i = 0; i < nn; ++i) {
    RawSkeleton::Node n;
    n.name = order[i]->mName.C_Str();
    if (n.name.empty() || names.count(n.name)) n.name = fmt::format("node{}", i);
    names.insert(n.name);
    n.parent = i == 0 ? -1 : index[parent[order[i]]];
    const Vector3d p = rest_global[i].topRightCorner<3, 1>();
    n.offset = i == 0 ? p : Vector3d(p - rest_global[n.parent].topRightCorner<3, 1>());
    raw.nodes.push_back(n);
  }
  Clip clip;
  clip.source = path;
  clip.skeleton = Skeleton::Build(raw);

  // Frames: evenly spaced over the animation, as many as its densest channel has keys.
  const double tps = anim->mTicksPerSecond > 0 ? anim->mTicksPerSecond : 25.0;
  unsigned most = 2;
  for (const auto& [name, ch] : channel) most = std::max({most, ch->mNumPositionKeys, ch->mNumRotationKeys});
  const double duration_ticks = anim->mDuration;
  const int frames = duration_ticks > 0 ? static_cast<int>(most) : 1;
  clip.motion.frame_time = frames > 1 ? duration_ticks / tps / (frames - 1) : 1.0 / 30;
  const int nj = clip.skeleton.num_joints();
  bool moves = false;
  std::vector<Posture> postures;
  for (int f = 0; f < frames; ++f) {
    const double t = frames > 1 ? duration_ticks * f / (frames - 1) : 0.0;
    for (size_t i = 0; i < nn; ++i) {
      const auto it = channel.find(order[i]->mName.C_Str());
      if (it == channel.end()) {
        local[i] = ToEigen(order[i]->mTransformation);
        continue;
      }
      const aiNodeAnim* ch = it->second;
      aiVector3D rs, rp;
      aiQuaternion rq;
      order[i]->mTransformation.Decompose(rs, rq, rp);
      const Vector3d pos = SampleVector(ch->mPositionKeys, ch->mNumPositionKeys, t, Vector3d(rp.x, rp.y, rp.z));
      const Quaterniond rot = SampleRotation(ch->mRotationKeys, ch->mNumRotationKeys, t, Quaterniond(rq.w, rq.x, rq.y, rq.z));
      const Vector3d scl = SampleVector(ch->mScalingKeys, ch->mNumScalingKeys, t, Vector3d(rs.x, rs.y, rs.z));
      Eigen::Affine3d a = Eigen::Affine3d::Identity();
      a.translate(pos);
      a.rotate(rot);
      a.scale(scl);
      local[i] = a.matrix();
    }
    globals(local, &global);
    Posture p = Posture::Rest(nj);
    p.joint_translations.resize(nj);
    std::vector<Quaterniond> orient(nn);
    for (size_t i = 0; i < nn; ++i) orient[i] = (RotationOf(global[i]) * rest_rot[i].conjugate()).normalized();
    p.root_position = global[0].topRightCorner<3, 1>();
    p.root_orientation = orient[0];
    for (size_t i = 1; i < nn; ++i) {
      const int pi = raw.nodes[i].parent;
      p.joint_rotations[i - 1] = (orient[pi].conjugate() * orient[i]).normalized();
      const Vector3d attach = orient[pi].conjugate() * Vector3d(global[i].topRightCorner<3, 1>() - global[pi].topRightCorner<3, 1>());
      p.joint_translations[i - 1] = attach;
      const Vector3d rest = clip.skeleton.joint(JointIndex(static_cast<int>(i) - 1)).parent_attachment;
      if ((attach - rest).norm() > 1e-6 * (1 + rest.norm())) moves = true;
    }
    postures.push_back(std::move(p));
  }
  if (!moves) {
    for (Posture& p : postures) p.joint_translations.clear();
  }
  clip.motion.frames = std::move(postures);
  clip.units = DetectUnits(clip.skeleton, clip.motion.frames[0]);
  clip.layout = DefaultLayout(clip.skeleton);
  if (moves) clip.warnings.push_back(path + ": some joints translate; they are written with position channels");
  return clip;
}

std::optional<SkinModel> ReadAssimpSkin(const std::string& path, const Skeleton& skeleton) {
  Assimp::Importer importer;
  importer.SetPropertyBool(AI_CONFIG_IMPORT_FBX_PRESERVE_PIVOTS, false);
  const aiScene* scene = importer.ReadFile(path, aiProcess_Triangulate | aiProcess_GenSmoothNormals | aiProcess_JoinIdenticalVertices);
  if (!scene || !scene->mRootNode) throw InputError(path, 0, std::string("cannot read: ") + importer.GetErrorString());
  // The node that carries the first skinned mesh, and its rest global transform.
  int mesh_id = -1;
  for (unsigned i = 0; i < scene->mNumMeshes && mesh_id < 0; ++i) {
    if (scene->mMeshes[i]->mNumBones > 0) mesh_id = static_cast<int>(i);
  }
  if (mesh_id < 0) return std::nullopt;
  Matrix4d mesh_global = Matrix4d::Identity();
  std::function<bool(const aiNode*, const Matrix4d&)> find = [&](const aiNode* n, const Matrix4d& parent_global) {
    const Matrix4d g = parent_global * ToEigen(n->mTransformation);
    for (unsigned i = 0; i < n->mNumMeshes; ++i) {
      if (static_cast<int>(n->mMeshes[i]) == mesh_id) {
        mesh_global = g;
        return true;
      }
    }
    for (unsigned i = 0; i < n->mNumChildren; ++i) {
      if (find(n->mChildren[i], g)) return true;
    }
    return false;
  };
  find(scene->mRootNode, Matrix4d::Identity());
  const aiMesh* mesh = scene->mMeshes[mesh_id];
  SkinMesh m;
  const Eigen::Matrix3d normal_matrix = mesh_global.topLeftCorner<3, 3>().inverse().transpose();
  for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
    const Eigen::Vector4d p(mesh->mVertices[v].x, mesh->mVertices[v].y, mesh->mVertices[v].z, 1.0);
    m.positions.push_back((mesh_global * p).head<3>().cast<float>());
    Vector3d n = mesh->HasNormals() ? Vector3d(mesh->mNormals[v].x, mesh->mNormals[v].y, mesh->mNormals[v].z) : Vector3d::UnitZ();
    m.normals.push_back((normal_matrix * n).normalized().cast<float>());
  }
  for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
    const aiFace& face = mesh->mFaces[f];
    if (face.mNumIndices == 3) m.triangles.push_back({face.mIndices[0], face.mIndices[1], face.mIndices[2]});
  }
  // Per vertex, every (segment, weight); then the four largest, renormalised.
  std::vector<std::vector<std::pair<float, uint16_t>>> influence(mesh->mNumVertices);
  for (unsigned b = 0; b < mesh->mNumBones; ++b) {
    const aiBone* bone = mesh->mBones[b];
    const SegmentIndex s = skeleton.FindSegment(bone->mName.C_Str());
    if (!s.is_valid()) throw InputError(path, 0, std::string("mesh bone '") + bone->mName.C_Str() + "' names no segment of the skeleton");
    for (unsigned k = 0; k < bone->mNumWeights; ++k) {
      const aiVertexWeight& w = bone->mWeights[k];
      if (w.mVertexId < influence.size() && w.mWeight > 0) influence[w.mVertexId].push_back({w.mWeight, static_cast<uint16_t>(s.value())});
    }
  }
  std::vector<VertexWeights> weights(mesh->mNumVertices);
  for (size_t v = 0; v < influence.size(); ++v) {
    auto& inf = influence[v];
    if (inf.empty()) inf.push_back({1.0f, 0});  // unweighted vertices follow the root
    std::stable_sort(inf.begin(), inf.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    if (inf.size() > 4) inf.resize(4);
    float sum = 0;
    for (const auto& [w, s] : inf) sum += w;
    VertexWeights& out = weights[v];
    for (size_t k = 0; k < 4; ++k) {
      out.segment[k] = k < inf.size() ? inf[k].second : 0;
      out.weight[k] = k < inf.size() ? inf[k].first / sum : 0.0f;
    }
    float rest = 0;
    for (int k = 1; k < 4; ++k) rest += out.weight[k];
    out.weight[0] = 1.0f - rest;
  }
  // Inverse binds in our terms: vertices are in world coordinates at the mesh's bind (mesh_global
  // applied); bone b of segment s maps them to world at time t by G_b(t) offset_b mesh_global^-1,
  // and G_b(t) = T_s(t) K_b with K_b = T_s(rest)^-1 G_b(rest) constant (ReadAssimpFile makes T_s
  // the world-aligned frame of G_b). So inverse_bind_s = K_b offset_b mesh_global^-1; a mesh bound
  // in the rest pose gives T_s(rest)^-1.
  Posture rest = Posture::Rest(skeleton.num_joints());
  rest.root_position = skeleton.root_offset();
  SkeletonPose rest_pose;
  ForwardKinematics(skeleton, rest, &rest_pose);
  std::vector<Eigen::Affine3d> inverse_bind(skeleton.num_segments());
  for (int s = 0; s < skeleton.num_segments(); ++s) {
    Eigen::Affine3d t = Eigen::Affine3d::Identity();
    t.linear() = rest_pose.segment_orientations[s].toRotationMatrix();
    t.translation() = rest_pose.segment_positions[s];
    inverse_bind[s] = t.inverse();
  }
  std::map<std::string, Matrix4d> rest_global;
  std::function<void(const aiNode*, const Matrix4d&)> globals = [&](const aiNode* n, const Matrix4d& parent_global) {
    const Matrix4d g = parent_global * ToEigen(n->mTransformation);
    rest_global[n->mName.C_Str()] = g;
    for (unsigned i = 0; i < n->mNumChildren; ++i) globals(n->mChildren[i], g);
  };
  globals(scene->mRootNode, Matrix4d::Identity());
  const Matrix4d mesh_inv = mesh_global.inverse();
  for (unsigned b = 0; b < mesh->mNumBones; ++b) {
    const aiBone* bone = mesh->mBones[b];
    const SegmentIndex s = skeleton.FindSegment(bone->mName.C_Str());
    const auto it = rest_global.find(bone->mName.C_Str());
    if (!s.is_valid() || it == rest_global.end()) continue;
    const Matrix4d k = inverse_bind[s.value()].matrix() * it->second;
    inverse_bind[s.value()] = Eigen::Affine3d(k * ToEigen(bone->mOffsetMatrix) * mesh_inv);
  }
  return SkinModel(skeleton, std::move(m), std::move(weights), std::move(inverse_bind));
}

#endif

}  // namespace charsim::model

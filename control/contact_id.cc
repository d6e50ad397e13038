#include "control/contact_id.h"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "model/rotation.h"

namespace charsim::control::internal {

namespace {

// The primal active-set method (Lawson-Hanson, for a QP) shared by both solvers: `gradient(x)`
// is r - S x, `solve(idx)` the solution of S_FF z_F = r_F over the free variables idx.
template <typename Gradient, typename SolveFree>
void ActiveSet(int n, double tol, Gradient gradient, SolveFree solve, Eigen::VectorXd* out) {
  Eigen::VectorXd& x = *out;
  x = Eigen::VectorXd::Zero(n);
  std::vector<char> free(n, 0);
  std::vector<int> idx;
  Eigen::VectorXd z(n);
  for (int outer = 0; outer < 3 * n + 10; ++outer) {
    const Eigen::VectorXd w = gradient(x);  // the negative gradient
    int j = -1;
    double best = tol;
    for (int i = 0; i < n; ++i) {
      if (!free[i] && w[i] > best) {
        best = w[i];
        j = i;
      }
    }
    if (j < 0) return;  // optimal: no variable at the bound wants to grow
    free[j] = 1;
    for (int inner = 0; inner < n + 1; ++inner) {
      idx.clear();
      for (int i = 0; i < n; ++i) {
        if (free[i]) idx.push_back(i);
      }
      const Eigen::VectorXd zf = solve(idx);
      z.setZero();
      bool feasible = true;
      for (size_t a = 0; a < idx.size(); ++a) {
        z[idx[a]] = zf[a];
        feasible = feasible && zf[a] > 0;
      }
      if (feasible) {
        x = z;
        break;
      }
      // Step from x towards z as far as feasibility allows; variables reaching zero leave.
      double alpha = 1.0;
      for (int i : idx) {
        if (z[i] <= 0) alpha = std::min(alpha, x[i] / (x[i] - z[i]));
      }
      x += alpha * (z - x);
      for (int i : idx) {
        if (x[i] <= 1e-14 * (1.0 + x.cwiseAbs().maxCoeff()) || (z[i] <= 0 && alpha >= x[i] / std::max(x[i] - z[i], 1e-300))) {
          free[i] = 0;
          x[i] = 0;
        }
      }
    }
  }
}

}  // namespace

void SolveNonNegativeQp(const Eigen::MatrixXd& S, const Eigen::VectorXd& r, Eigen::VectorXd* out) {
  const int n = static_cast<int>(r.size());
  if (n == 0) {
    out->resize(0);
    return;
  }
  Eigen::MatrixXd Sf;
  Eigen::VectorXd rf;
  ActiveSet(
      n, 1e-12 * (1.0 + r.cwiseAbs().maxCoeff()), [&](const Eigen::VectorXd& x) { return Eigen::VectorXd(r - S * x); },
      [&](const std::vector<int>& idx) {
        const int k = static_cast<int>(idx.size());
        Sf.resize(k, k);
        rf.resize(k);
        for (int a = 0; a < k; ++a) {
          rf[a] = r[idx[a]];
          for (int b = 0; b < k; ++b) Sf(a, b) = S(idx[a], idx[b]);
        }
        return Eigen::VectorXd(Sf.ldlt().solve(rf));
      },
      out);
}

void SolveNonNegativeLowRankQp(const Eigen::MatrixXd& G, const Eigen::MatrixXd& K, const Eigen::VectorXd& b, double ridge, Eigen::VectorXd* out) {
  const int n = static_cast<int>(G.cols()), p = static_cast<int>(G.rows());
  if (n == 0) {
    out->resize(0);
    return;
  }
  const Eigen::VectorXd r = G.transpose() * b;
  Eigen::MatrixXd GF, A;
  Eigen::VectorXd rf;
  // S_FF z_F = r_F with S = G^T K G + ridge I: directly when few variables are free, else through
  // the p x p system (ridge I + K G_F G_F^T) y = b, z_F = G_F^T y (the push-through identity).
  ActiveSet(
      n, 1e-12 * (1.0 + r.cwiseAbs().maxCoeff()),
      [&](const Eigen::VectorXd& x) { return Eigen::VectorXd(r - G.transpose() * (K * (G * x)) - ridge * x); },
      [&](const std::vector<int>& idx) {
        const int k = static_cast<int>(idx.size());
        GF.resize(p, k);
        for (int a = 0; a < k; ++a) GF.col(a) = G.col(idx[a]);
        if (k <= p) {
          A = GF.transpose() * K * GF;
          A.diagonal().array() += ridge;
          rf.resize(k);
          for (int a = 0; a < k; ++a) rf[a] = r[idx[a]];
          return Eigen::VectorXd(A.ldlt().solve(rf));
        }
        A = K * (GF * GF.transpose());
        A.diagonal().array() += ridge;
        return Eigen::VectorXd(GF.transpose() * A.partialPivLu().solve(b));
      },
      out);
}

ContactId::ContactId(const mjModel* m, const IdConfig& config) : m_(m), w_(config), nv_(m->nv) {
  M_.resize(nv_, nv_);
  H_.resize(nv_, nv_);
  c_.resize(nv_);
  g_.resize(nv_);
  qacc_.resize(nv_);
  jacp_.resize(3 * nv_);
  jacr_.resize(3 * nv_);
  Jt_.resize(3, nv_);
  dense_M_.resize(static_cast<size_t>(nv_) * nv_);
  chain_.resize(m->nbody);
  for (int b = 0; b < m->nbody; ++b) {
    for (int x = b; x > 0; x = m->body_parentid[x]) {
      for (int k = 0; k < m->body_dofnum[x]; ++k) chain_[b].push_back(m->body_dofadr[x] + k);
    }
    std::sort(chain_[b].begin(), chain_[b].end());
  }
}

// H += w J^T J and g += w J^T target over the columns `cols` (J is zero elsewhere: a body's
// Jacobian lives on its chain to the root).
void ContactId::AddGram(const Eigen::Ref<const Eigen::MatrixXd>& J, const Eigen::Vector3d& target, double w, const std::vector<int>& cols) {
  const int n = static_cast<int>(cols.size());
  for (int a = 0; a < n; ++a) {
    const int ca = cols[a];
    const double ja0 = J(0, ca), ja1 = J(1, ca), ja2 = J(2, ca);
    g_[ca] += w * (ja0 * target[0] + ja1 * target[1] + ja2 * target[2]);
    for (int b = 0; b < n; ++b) {
      const int cb = cols[b];
      H_(ca, cb) += w * (ja0 * J(0, cb) + ja1 * J(1, cb) + ja2 * J(2, cb));
    }
  }
}

int ContactId::Solve(const mjData* d, const Eigen::VectorXd& a_des, const std::vector<char>& held, int ground_geom, double body_mass,
                     Eigen::VectorXd* tau_out) {
  const mjModel* m = m_;
  const int nv = nv_;
  // Contacts that carry force: ground against a held body geom.
  con_body_.clear();
  con_pos_.clear();
  con_height_.clear();
  edges_.clear();
  auto is_sole = [&](int g) {
    for (const SoleContact& s : soles) {
      if (s.geom == g) return true;
    }
    return false;
  };
  for (const SoleContact& s : soles) {
    // The bottom face's corners (the face whose outward normal points down).
    const double* R = d->geom_xmat + 9 * s.geom;
    const double* size = m->geom_size + 3 * s.geom;
    const Eigen::Vector3d centre(d->geom_xpos + 3 * s.geom);
    const int a1 = (s.axis + 1) % 3, a2 = (s.axis + 2) % 3;
    auto col = [&](int k) { return Eigen::Vector3d(R[k], R[3 + k], R[6 + k]); };
    const double down = col(s.axis).z() > 0 ? -1.0 : 1.0;
    const double mu = w_.friction * m->geom_friction[3 * s.geom];
    for (int c = 0; c < 4; ++c) {
      const Eigen::Vector3d p = centre + down * size[s.axis] * col(s.axis) + ((c & 1) ? 1.0 : -1.0) * size[a1] * col(a1) +
                                ((c & 2) ? 1.0 : -1.0) * size[a2] * col(a2);
      if (p.z() > kSoleReach) continue;
      Eigen::Matrix<double, 3, 4> e;
      e << mu, -mu, 0, 0,  //
          0, 0, mu, -mu,   //
          1, 1, 1, 1;
      con_body_.push_back(m->geom_bodyid[s.geom]);
      con_pos_.push_back(p);
      con_height_.push_back(std::max(0.0, p.z()));
      if (p.z() > kSoleTouch) e.setZero();  // not on the ground yet: comes down, carries nothing
      edges_.push_back(e);
    }
  }
  for (int c = 0; c < d->ncon; ++c) {
    const mjContact& con = d->contact[c];
    const bool g1 = con.geom1 == ground_geom, g2 = con.geom2 == ground_geom;
    if (g1 == g2) continue;
    const int other = g1 ? con.geom2 : con.geom1;
    if (!held[other] || con.dist > 0 || is_sole(other)) continue;
    // The frame's first row points from geom1 to geom2: the ground pushes the body along it when
    // the ground is geom1.
    const double s = g1 ? 1.0 : -1.0;
    const Eigen::Vector3d n = s * Eigen::Vector3d(con.frame[0], con.frame[1], con.frame[2]);
    const Eigen::Vector3d t1(con.frame[3], con.frame[4], con.frame[5]), t2(con.frame[6], con.frame[7], con.frame[8]);
    const double mu = w_.friction * con.friction[0];
    Eigen::Matrix<double, 3, 4> e;
    e.col(0) = n + mu * t1;
    e.col(1) = n - mu * t1;
    e.col(2) = n + mu * t2;
    e.col(3) = n - mu * t2;
    con_body_.push_back(m->geom_bodyid[other]);
    con_pos_.emplace_back(con.pos);
    con_height_.push_back(0.0);
    edges_.push_back(e);
  }
  const int nc = static_cast<int>(con_body_.size());
  const int nl = 4 * nc;
  mj_fullM(m, dense_M_.data(), d->qM);
  for (int i = 0; i < nv; ++i) {
    for (int j = 0; j < nv; ++j) M_(i, j) = dense_M_[static_cast<size_t>(i) * nv + j];
    c_[i] = d->qfrc_bias[i] - d->qfrc_passive[i] - (qfrc_field ? qfrc_field[i] : 0.0);
  }
  Jp_.resize(3 * nc, nv);
  Eigen::MatrixXd Q(nv, nl);  // generalized force per unit of each pyramid edge
  for (int i = 0; i < nc; ++i) {
    mj_jac(m, d, jacp_.data(), nullptr, con_pos_[i].data(), con_body_[i]);
    for (int r = 0; r < 3; ++r) {
      for (int j = 0; j < nv; ++j) Jp_(3 * i + r, j) = jacp_[r * nv + j];
    }
    Q.middleCols(4 * i, 4) = Jp_.middleRows(3 * i, 3).transpose() * edges_[i];
  }
  const double mass2 = body_mass * body_mass;
  const double sd2 = w_.w_dynamics / mass2, sc2 = w_.w_contact, sf2 = w_.w_force / mass2;
  // The unactuated rows: the free root's six (a model without one has none: then no force is needed).
  const int nr = m->njnt > 0 && m->jnt_type[0] == mjJNT_FREE && m->jnt_dofadr[0] == 0 ? 6 : 0;
  const auto Mr = M_.topRows(nr);
  const Eigen::VectorXd cr = c_.head(nr);
  G_ = Q.topRows(nr);
  // Normal equations of the qacc block.
  H_.noalias() = sd2 * Mr.transpose() * Mr;
  for (int i = 0; i < nv; ++i) {
    const double wt = i < nr ? w_.w_root : 1.0;
    H_(i, i) += wt;
    g_[i] = wt * a_des[i];
  }
  g_.noalias() -= sd2 * Mr.transpose() * cr;
  if (nc > 0) {
    // Each point's acceleration: its velocity decays, a point above the ground comes down.
    Eigen::VectorXd target = -w_.contact_damping * (Jp_ * Eigen::Map<const Eigen::VectorXd>(d->qvel, nv));
    const double kp = 0.25 * w_.contact_damping * w_.contact_damping;
    for (int i = 0; i < nc; ++i) target[3 * i + 2] -= kp * con_height_[i];
    for (int i = 0; i < nc; ++i) AddGram(Jp_.middleRows(3 * i, 3), target.segment<3>(3 * i), sc2, chain_[con_body_[i]]);
  }
  // World-space tasks.
  if (ref_xpos && ref_xquat && ref_v && ref_a) {
    const Eigen::Map<const Eigen::VectorXd> v(d->qvel, nv), vr(ref_v, nv), ar(ref_a, nv);
    const double task_kp = w_.task_omega * w_.task_omega, task_kd = 2 * w_.task_omega;
    for (const BodyTask& t : tasks) {
      const int b = t.body;
      mj_jacBody(m, d, jacp_.data(), jacr_.data(), b);
      for (int part = 0; part < 2; ++part) {
        if ((part == 0 && !t.position) || (part == 1 && !t.rotation)) continue;
        const std::vector<mjtNum>& jac = part == 0 ? jacp_ : jacr_;
        for (int r = 0; r < 3; ++r) {
          for (int j = 0; j < nv; ++j) Jt_(r, j) = jac[r * nv + j];
        }
        Eigen::Vector3d e;
        if (part == 0) {
          e = Eigen::Vector3d(ref_xpos + 3 * b) - Eigen::Vector3d(d->xpos + 3 * b);
        } else {
          const Eigen::Quaterniond q(d->xquat[4 * b], d->xquat[4 * b + 1], d->xquat[4 * b + 2], d->xquat[4 * b + 3]);
          const Eigen::Quaterniond qr(ref_xquat[4 * b], ref_xquat[4 * b + 1], ref_xquat[4 * b + 2], ref_xquat[4 * b + 3]);
          e = model::QuaternionToRotationVector(qr * q.conjugate());  // world frame
        }
        Eigen::Vector3d target = Jt_ * ar + task_kp * e + task_kd * (Jt_ * (vr - v));
        if (part == 0 && t.held) target.z() = -task_kp * std::max(0.0, t.sole_height) - task_kd * Jt_.row(2).dot(v);
        AddGram(Jt_, target, t.weight, chain_[b]);
      }
    }
  }
  const Eigen::LLT<Eigen::MatrixXd> llt(H_);
  const Eigen::VectorXd q0 = llt.solve(g_);
  MrT_ = Mr.transpose();
  X_ = llt.solve(MrT_);  // nv x 6
  lambda_ = Eigen::VectorXd::Zero(nl);
  if (nl > 0 && nr > 0) {
    // The reduced problem: S = G^T K G + sf2 I, r = G^T b with K and b 6-dimensional.
    Eigen::MatrixXd K = -(sd2 * sd2) * (Mr * X_);
    K.diagonal().array() += sd2;
    const Eigen::VectorXd b = sd2 * (cr + Mr * q0);
    SolveNonNegativeLowRankQp(G_, K, b, sf2, &lambda_);
  }
  qacc_ = q0;
  if (nl > 0) qacc_.noalias() += sd2 * X_ * (G_ * lambda_);
  Eigen::VectorXd& tau = *tau_out;
  tau.noalias() = M_ * qacc_;
  tau += c_;
  if (nl > 0) tau.noalias() -= Q * lambda_;
  return nc;
}

}  // namespace charsim::control::internal

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "control/internal.h"
#include "model/rotation.h"

namespace charsim::control::internal {

using Eigen::Quaterniond;
using Eigen::Vector3d;

namespace {

Vector3d ClampNorm(const Vector3d& v, double max) {
  const double n = v.norm();
  return n > max ? Vector3d(v * (max / n)) : v;
}

// Where a centred difference of half-width h around t is taken inside [0, end]: around t where
// the clip allows it, around the nearest time that does near its ends, and around the middle with
// a quarter of the clip when it is shorter than 2h. Returns {time, half-width}.
std::pair<double, double> CentredInside(double t, double end, double h) {
  if (end > 2 * h) return {std::clamp(t, h, end - h), h};
  return {0.5 * end, std::max(0.25 * end, 1e-3)};
}

}  // namespace

ReferenceStream::ReferenceStream(const model::Clip& clip, const sim::CompiledModel& compiled, double t0, double control_dt, bool for_id_law,
                                 const sim::Belt* belt, double start_fit)
    : clip_(clip),
      compiled_(compiled),
      m_(compiled.model()),
      t0_(t0),
      control_dt_(control_dt),
      // Frame data: the grid on the frames, so that each velocity is a frame interval's own slope
      // and the interpolated velocity is continuous (a finer grid over linearly interpolated
      // frames gives a step at every frame: 1.7 m/s for a swing foot at 30 Hz). Keyframes are
      // splines: 1/120 s.
      fd_h_(clip.keyframes ? std::min(clip.motion.frame_time, 1.0 / 120.0) : clip.motion.frame_time),
      for_id_law_(for_id_law),
      belt_(belt && belt->found() ? belt : nullptr),
      start_fit_(start_fit),
      ref_data_(mj_makeData(compiled.model())) {
  step_.q.resize(m_->nq);
  step_.v.resize(m_->nv);
  step_.a.resize(m_->nv);
  step_.geom_low.resize(m_->ngeom);
  step_.geom_speed.assign(m_->ngeom, 0.0);
  geom_xy_.assign(2 * m_->ngeom, 0.0);
  step_.body_pos.resize(3 * m_->nbody);
  step_.body_quat.resize(4 * m_->nbody);
  for (auto& g : grid_q_) g.resize(m_->nq);
  for (auto& g : grid_v_) g.resize(m_->nv);
  com_q_.resize(m_->nq);
  if (for_id_law_) {
    step_.geom_held.assign(m_->ngeom, 0);
    step_.a_smooth.resize(m_->nv);
    qc_.resize(m_->nq);
    for (int i = 0; i < 2; ++i) {
      qa_[i].resize(m_->nq);
      va_[i].resize(m_->nv);
    }
  }
  // The geoms' lowest heights at every geometry refresh of the clip, for the held flags and the
  // touchdowns ahead (down_grid).
  const double every = kGeometryEvery * control_dt;
  const long n = static_cast<long>(std::ceil(std::max(0.0, clip.duration() - t0) / every)) + 2;
  low_grid_.resize(n);
  mjData* rd = ref_data_.get();
  model::Posture p;
  std::vector<double> q(m_->nq);
  for (long i = 0; i < n; ++i) {
    clip.Sample(t0 + i * every, &p);
    compiled.PostureToQpos(p, i == 0 ? nullptr : q.data(), q.data());
    std::copy(q.begin(), q.end(), rd->qpos);
    compiled.PlaceHandholds(rd, t0 + i * every);
    mj_kinematics(m_, rd);
    low_grid_[i].resize(m_->ngeom);
    for (int g = 0; g < m_->ngeom; ++g) low_grid_[i][g] = compiled.GeomHeightAboveSupport(rd, g);
  }
  auto down = std::make_shared<std::vector<std::vector<char>>>(n);
  for (long i = 0; i < n; ++i) {
    (*down)[i].resize(m_->ngeom);
    for (int g = 0; g < m_->ngeom; ++g) (*down)[i][g] = low_grid_[i][g] <= kHoldHeight;
  }
  step_.down_grid = std::move(down);
  if (!for_id_law_) low_grid_ = {};  // only the held flags read the heights again
}

void ReferenceStream::HeldFlags(long refresh) {
  const long n = static_cast<long>(low_grid_.size());
  const long i = std::min(refresh, n - 1);
  const long w = std::lround(kHeldWindow / (kGeometryEvery * control_dt_));
  for (int g = 0; g < m_->ngeom; ++g) {
    double low = low_grid_[i][g];
    for (long j = std::max(0L, i - w); j <= std::min(n - 1, i + w); ++j) low = std::min(low, low_grid_[j][g]);
    const double h = low_grid_[i][g];
    step_.geom_held[g] = h <= kHeldMax && h <= low + kHeldTolerance;
  }
}

// Velocities come from a grid of reference samples every fd_h seconds, v_k = (q_{k+1} - q_k) / fd_h
// at time (k + 1/2) fd_h, interpolated linearly: one extra sample per fd_h, not per control step.
void ReferenceStream::ReferenceVelocity(double t) {
  const int nv = m_->nv;
  auto grid_sample = [&](long k, const double* hint, double* out) {
    clip_.Sample(t0_ + k * fd_h_, &grid_posture_);
    compiled_.PostureToQpos(grid_posture_, hint, out);
  };
  const long k = std::max(0L, static_cast<long>(std::floor(t / fd_h_ - 0.5)));
  if (grid_k_ < 0 || k < grid_k_ || k > grid_k_ + 1) {
    grid_sample(k, grid_k_ < 0 ? nullptr : grid_q_[0].data(), grid_q_[0].data());
    grid_sample(k + 1, grid_q_[0].data(), grid_q_[1].data());
    grid_sample(k + 2, grid_q_[1].data(), grid_q_[2].data());
    mj_differentiatePos(m_, grid_v_[0].data(), fd_h_, grid_q_[0].data(), grid_q_[1].data());
    mj_differentiatePos(m_, grid_v_[1].data(), fd_h_, grid_q_[1].data(), grid_q_[2].data());
    grid_k_ = k;
  } else if (k == grid_k_ + 1) {
    std::swap(grid_q_[0], grid_q_[1]);
    std::swap(grid_q_[1], grid_q_[2]);
    grid_sample(k + 2, grid_q_[1].data(), grid_q_[2].data());
    std::swap(grid_v_[0], grid_v_[1]);
    mj_differentiatePos(m_, grid_v_[1].data(), fd_h_, grid_q_[1].data(), grid_q_[2].data());
    grid_k_ = k;
  }
  const double a = std::clamp(t / fd_h_ - 0.5 - grid_k_, 0.0, 1.0);
  for (int i = 0; i < nv; ++i) {
    step_.v[i] = (1 - a) * grid_v_[0][i] + a * grid_v_[1][i];
    step_.a[i] = (grid_v_[1][i] - grid_v_[0][i]) / fd_h_;
  }
}

void ReferenceStream::Sample(double t, bool first) {
  clip_.Sample(t0_ + t, &posture_);
  compiled_.PostureToQpos(posture_, first ? nullptr : step_.q.data(), step_.q.data());
  ReferenceVelocity(t);
  if (t == 0 && start_fit_ > 0) FitStartVelocity();
  if (for_id_law_) {
    // The difference stays inside [t0, end] (a skipped T-pose frame lies before t0): near the
    // ends it is taken around the nearest time that allows it.
    const auto [tc, hh] = CentredInside(t, clip_.duration() - t0_, kAccelWindow);
    clip_.Sample(t0_ + tc, &grid_posture_);
    compiled_.PostureToQpos(grid_posture_, step_.q.data(), qc_.data());
    for (int i = 0; i < 2; ++i) {
      clip_.Sample(t0_ + tc + (i == 0 ? -hh : hh), &grid_posture_);
      compiled_.PostureToQpos(grid_posture_, qc_.data(), qa_[i].data());
    }
    mj_differentiatePos(m_, va_[0].data(), hh, qa_[0].data(), qc_.data());
    mj_differentiatePos(m_, va_[1].data(), hh, qc_.data(), qa_[1].data());
    for (int i = 0; i < m_->nv; ++i) step_.a_smooth[i] = (va_[1][i] - va_[0][i]) / hh;
  }
}

// The root's linear velocity at the start from the root positions over [t0, t0 + start_fit_]:
// each frame's displacement from the start fitted by least squares with v tau + a tau^2 / 2 per
// axis; v is the velocity. One frame's difference carries the capture's jitter divided by the
// frame interval; the fit averages it out over the frames, and the quadratic term keeps the
// start's acceleration from biasing it. Only the root's translation: it is the one velocity no
// actuator corrects (a jittery start drifts the body sideways for the whole clip), while a
// joint's is the PD's to follow within a few control steps, and fitting the joints' and the
// root's rotation over 0.1 s costs the walks (their rotations' in-betweens are not quadratic).
void ReferenceStream::FitStartVelocity() {
  if (m_->njnt < 1 || m_->jnt_type[0] != mjJNT_FREE || m_->jnt_qposadr[0] != 0 || m_->jnt_dofadr[0] != 0) return;
  const double h = fd_h_, end = clip_.duration() - t0_;
  const int n = static_cast<int>(std::floor(std::min(start_fit_, end) / h + 1e-9));
  if (n < 2) return;  // too few frames to fit two terms: the grid's slope stays
  std::vector<double> q(m_->nq), prev = step_.q;
  double s2 = 0, s3 = 0, s4 = 0;
  Vector3d sd1 = Vector3d::Zero(), sd2 = Vector3d::Zero();
  for (int i = 1; i <= n; ++i) {
    const double tau = i * h;
    clip_.Sample(t0_ + tau, &grid_posture_);
    compiled_.PostureToQpos(grid_posture_, prev.data(), q.data());
    const Vector3d d(q[0] - step_.q[0], q[1] - step_.q[1], q[2] - step_.q[2]);
    s2 += tau * tau;
    s3 += tau * tau * tau;
    s4 += tau * tau * tau * tau;
    sd1 += tau * d;
    sd2 += tau * tau * d;
    prev = q;
  }
  // Normal equations of min sum (d - v tau - b tau^2)^2 (b = a / 2): [s2 s3; s3 s4] [v; b] = [sd1; sd2].
  const Vector3d v = (s4 * sd1 - s3 * sd2) / (s2 * s4 - s3 * s3);
  for (int k = 0; k < 3; ++k) step_.v[k] = v[k];
}

Vector3d ReferenceStream::ComAt(double t) {
  clip_.Sample(t0_ + t, &grid_posture_);
  compiled_.PostureToQpos(grid_posture_, step_.q.data(), com_q_.data());
  mjData* rd = ref_data_.get();
  std::copy(com_q_.begin(), com_q_.end(), rd->qpos);
  mj_kinematics(m_, rd);
  mj_comPos(m_, rd);
  return Vector3d(rd->subtree_com);  // as step_.com
}

const RefStep& ReferenceStream::Next(long k) {
  Sample(k * control_dt_, last_k_ < 0);
  last_k_ = k;
  step_.time = t0_ + k * control_dt_;
  if (belt_) step_.frame_accel.head<2>() = belt_->Acceleration(step_.time);
  if (k % kGeometryEvery == 0 && k != geom_k_) {
    mjData* rd = ref_data_.get();
    std::copy(step_.q.begin(), step_.q.end(), rd->qpos);
    compiled_.PlaceHandholds(rd, step_.time);
    mj_kinematics(m_, rd);
    mj_comPos(m_, rd);
    for (int g = 0; g < m_->ngeom; ++g) {
      step_.geom_low[g] = compiled_.GeomHeightAboveSupport(rd, g);
      const double x = rd->geom_xpos[3 * g], y = rd->geom_xpos[3 * g + 1];
      step_.geom_speed[g] = geom_k_ < 0 ? 0.0 : std::hypot(x - geom_xy_[2 * g], y - geom_xy_[2 * g + 1]) / ((k - geom_k_) * control_dt_);
      geom_xy_[2 * g] = x;
      geom_xy_[2 * g + 1] = y;
    }
    geom_k_ = k;
    step_.refresh = std::min(k / kGeometryEvery, static_cast<long>(step_.down_grid->size()) - 1);
    if (for_id_law_) HeldFlags(k / kGeometryEvery);
    std::copy(rd->xpos, rd->xpos + 3 * m_->nbody, step_.body_pos.begin());
    std::copy(rd->xquat, rd->xquat + 4 * m_->nbody, step_.body_quat.begin());
    step_.com = Vector3d(rd->subtree_com);
    std::copy(step_.v.begin(), step_.v.end(), rd->qvel);
    mj_comVel(m_, rd);
    mj_subtreeVel(m_, rd);
    step_.com_vel = Vector3d(rd->subtree_linvel);
    // (ref_data_ is done with the current state: ComAt may overwrite it.)
    const auto [tc, h] = CentredInside(k * control_dt_, clip_.duration() - t0_, kComAccelStep);
    step_.com_accel = (ComAt(tc + h) - 2 * ComAt(tc) + ComAt(tc - h)) / (h * h);
  }
  return step_;
}

namespace {

// The mjData arrays SimState carries, with their lengths.
template <typename F>
void ForEachStateArray(const mjModel* m, mjData* d, F f) {
  f(d->qpos, m->nq);
  f(d->qvel, m->nv);
  f(d->act, m->na);
  f(d->qacc_warmstart, m->nv);
  f(d->ctrl, m->nu);
  f(d->qfrc_applied, m->nv);
  f(d->xfrc_applied, 6 * m->nbody);
  f(d->mocap_pos, 3 * m->nmocap);
  f(d->mocap_quat, 4 * m->nmocap);
  f(d->userdata, m->nuserdata);
}

}  // namespace

void SimState::Save(const mjModel* m, const mjData* d) {
  time = d->time;
  v.clear();
  ForEachStateArray(m, const_cast<mjData*>(d), [&](const mjtNum* a, int n) { v.insert(v.end(), a, a + n); });
  std::copy(d->warning, d->warning + mjNWARNING, warnings.begin());
}

void SimState::Load(const mjModel* m, mjData* d) const {
  d->time = time;
  size_t at = 0;
  ForEachStateArray(m, d, [&](mjtNum* a, int n) {
    std::copy(v.begin() + at, v.begin() + at + n, a);
    at += n;
  });
  std::copy(warnings.begin(), warnings.end(), d->warning);
}

int BodyGeomOnGround(const mjModel* m, const mjContact& con) {
  const bool w1 = sim::IsWorldBody(m, m->geom_bodyid[con.geom1]), w2 = sim::IsWorldBody(m, m->geom_bodyid[con.geom2]);
  return w1 && !w2 ? con.geom2 : w2 && !w1 ? con.geom1 : -1;
}

bool TouchesGroundWhileReferenceHigh(const mjModel* m, const mjData* d, const RefStep& ref, double contact_height) {
  for (int c = 0; c < d->ncon; ++c) {
    const int other = BodyGeomOnGround(m, d->contact[c]);
    if (other >= 0 && ref.geom_low[other] > contact_height) return true;
  }
  return false;
}

bool RootDrifted(const mjData* d, const RefStep& ref, double drift) {
  return (Vector3d(d->qpos[0], d->qpos[1], d->qpos[2]) - Vector3d(ref.q[0], ref.q[1], ref.q[2])).norm() > drift;
}

void InitialState(const mjModel* m, const RefStep& ref, mjData* d) {
  std::copy(ref.q.begin(), ref.q.end(), d->qpos);
  std::copy(ref.v.begin(), ref.v.end(), d->qvel);
  mj_kinematics(m, d);
  // A first frame whose lowest point is a little above the ground (mocap feet hover a few
  // centimetres in stance) would start with a free fall, one below it (the floor is where the
  // feet stand on average, sim.floor stance) with a penetration the solver pushes out at once:
  // the body starts touching the ground.
  const double lowest = sim::LowestContactPoint(m, d);
  if (m->nq >= 7 && m->jnt_type[0] == mjJNT_FREE && lowest < kStartDropMax) d->qpos[2] -= lowest;
  mj_forward(m, d);
}

void OffsetStartVelocity(const mjModel* m, const double offset[3], mjData* d) {
  if ((offset[0] == 0 && offset[1] == 0 && offset[2] == 0) || m->njnt == 0 || m->jnt_type[0] != mjJNT_FREE) return;
  for (int k = 0; k < 3; ++k) d->qvel[k] += offset[k];
  mj_forward(m, d);
}

Controller::Controller(const sim::CompiledModel& compiled, const TrackConfig& tc)
    : m_(compiled.model()), compiled_(&compiled), config_(tc) {
  const mjModel* m = m_;
  const int nv = m->nv, nu = compiled.num_joint_actuators();
  const double mass_scale = tc.character.mass / 45.0;
  kp_ = Eigen::VectorXd::Zero(nv);
  kd_ = Eigen::VectorXd::Zero(nv);
  strength_ = Eigen::VectorXd::Zero(nv);
  act_dof_.assign(nu, -1);
  dof_qpos_.assign(nv, -1);
  dof_ball_.assign(nv, false);
  one_axis_.assign(nv, Eigen::Vector3d::Zero());
  for (size_t j = 0; j < compiled.joints().size(); ++j) {
    const sim::JointDofs& jd = compiled.joints()[j];
    const Gains& g = tc.gains[static_cast<int>(compiled.segments()[j + 1].role)];
    for (int k = 0; k < jd.count; ++k) {
      const int dof = jd.dof_adr + k;
      kp_[dof] = g.kp * mass_scale * tc.kp_scale;
      kd_[dof] = g.kd * mass_scale * tc.kd_scale;
      strength_[dof] = jd.strength[k];
      act_dof_[jd.actuator_adr + k] = dof;
      dof_qpos_[dof] = jd.type == sim::DofType::kBall ? jd.qpos_adr : jd.qpos_adr + k;
      dof_ball_[dof] = jd.type == sim::DofType::kBall;
    }
    if (jd.type == sim::DofType::kBall && tc.support.knee_axis && compiled.segments()[j + 1].role == sim::Role::kShin) {
      one_axis_[jd.dof_adr] = compiled.R_WF() * jd.axis_file;
    }
  }
  // Root assistance acts through the same (stable) PD on the free joint's six DoFs, as a
  // generalized force: explicit wrenches on a light root body oscillate at useful gains.
  if (tc.assist.enabled) {
    for (int k = 0; k < 3; ++k) {
      kp_[k] = tc.assist.kp_position;
      kd_[k] = tc.assist.kd_position;
      kp_[3 + k] = tc.assist.kp_rotation;
      kd_[3 + k] = tc.assist.kd_rotation;
    }
  }
  damping_ = Eigen::VectorXd::Zero(nv);
  if (!compiled.controller_damping().empty()) {
    if (tc.tracker == TrackerKind::kPd || LawIsId(tc)) throw std::logic_error("joint damping in the controller needs the stable PD law");
    for (int dof = 0; dof < nv; ++dof) damping_[dof] = compiled.controller_damping()[dof];
  }
  perr_.resize(nv);
  b_.resize(nv);
  qdd_.resize(nv);
  tau_.resize(nv);
  tau_ff_ = Eigen::VectorXd::Zero(nv);
  qfrc_frame_ = Eigen::VectorXd::Zero(nv);
  if (tc.feedforward) ff_data_.reset(mj_makeData(m));
  spd_M_.resize(m->nM);
  spd_LD_.resize(m->nM);
  spd_LDiagInv_.resize(nv);
  spd_LDiagSqrtInv_.resize(nv);
  contact_penalty_ = tc.contact_aware ? 1e3 : 0.0;
  sparse_jacobian_ = mj_isSparse(m);
  jrow_.assign(nv, 0.0);
  row_nz_.reserve(nv);
  ground_geom_ = mj_name2id(m, mjOBJ_GEOM, "ground");
  for (int b = 1; b < m->nbody; ++b) body_mass_ += sim::IsWorldBody(m, b) ? 0.0 : m->body_mass[b];
  support_body_.assign(m->nbody, 0);
  for (const sim::SegmentInfo& seg : compiled.segments()) {
    if (seg.body >= 0 && (seg.role == sim::Role::kFoot || seg.role == sim::Role::kToe)) support_body_[seg.body] = 1;
  }
  chain_.resize(m->nbody);
  for (int b = 1; b < m->nbody; ++b) {
    if (!support_body_[b]) continue;
    for (int x = b; x > 0; x = m->body_parentid[x]) {
      for (int k = 0; k < m->body_dofnum[x]; ++k) {
        const int dof = m->body_dofadr[x] + k;
        if (m->jnt_type[m->dof_jntid[dof]] != mjJNT_FREE) chain_[b].push_back(dof);
      }
    }
  }
  jacp_.resize(3 * nv);
  jacr_.resize(3 * nv);
  law_id_ = LawIsId(tc);
  if (law_id_) {
    id_ = std::make_unique<ContactId>(m, tc.id);
    a_des_.resize(nv);
    id_ref_.reset(mj_makeData(m));
    for (const sim::SegmentInfo& seg : compiled.segments()) {
      if (seg.body < 0) continue;
      BodyTask t;
      t.body = seg.body;
      switch (seg.role) {
        case sim::Role::kFoot: {
          t.weight = tc.id.w_feet;
          // The sole: the foot's largest box; its thinnest axis crosses it.
          Sole sole;
          double best = 0;
          for (int g = 0; g < m->ngeom; ++g) {
            if (m->geom_bodyid[g] != seg.body || m->geom_type[g] != mjGEOM_BOX) continue;
            const double* sz = m->geom_size + 3 * g;
            if (sz[0] * sz[1] * sz[2] <= best) continue;
            best = sz[0] * sz[1] * sz[2];
            sole.body = seg.body;
            sole.geom = g;
            sole.axis = static_cast<int>(std::min_element(sz, sz + 3) - sz);
          }
          if (sole.geom >= 0) soles_.push_back(sole);
          break;
        }
        case sim::Role::kHead: t.weight = tc.id.w_head; t.rotation = false; break;
        case sim::Role::kHand: t.weight = tc.id.w_hands; t.rotation = false; break;
        default: continue;
      }
      if (t.weight > 0) id_->tasks.push_back(t);
    }
  }
  // The trunk: the chest (where the arms branch), else the highest spine segment, else the root.
  for (const sim::Role role : {sim::Role::kChest, sim::Role::kSpine}) {
    for (const sim::SegmentInfo& seg : compiled.segments()) {
      if (seg.body >= 0 && seg.role == role) trunk_body_ = seg.body;  // the last in depth-first order
    }
    if (trunk_body_ >= 0) break;
  }
  if (law_id_ && trunk_body_ >= 0 && tc.id.w_trunk > 0) {
    BodyTask t;
    t.body = trunk_body_;
    t.position = false;
    t.weight = tc.id.w_trunk;
    id_->tasks.push_back(t);
  }
  // Legs: each thigh with its hip DoFs and the foot below it.
  for (const sim::SegmentInfo& seg : compiled.segments()) {
    if (seg.body < 0 || seg.role != sim::Role::kThigh) continue;
    Leg leg;
    leg.thigh_body = seg.body;
    for (int k = 0; k < m->body_dofnum[seg.body]; ++k) leg.hip_dofs.push_back(m->body_dofadr[seg.body] + k);
    for (const sim::SegmentInfo& f : compiled.segments()) {
      if (f.body < 0 || (f.role != sim::Role::kFoot && f.role != sim::Role::kToe)) continue;
      bool below = false;
      for (int x = f.body; x > 0 && !below; x = m->body_parentid[x]) below = x == seg.body;
      if (!below) continue;
      if (f.role == sim::Role::kFoot && leg.foot_body < 0) leg.foot_body = f.body;
      for (int g = 0; g < m->ngeom; ++g) {
        if (m->geom_bodyid[g] == f.body) leg.foot_geoms.push_back(g);
      }
    }
    if (leg.foot_body >= 0 && !leg.hip_dofs.empty()) legs_.push_back(leg);
  }
}

void Controller::FlattenHeldFeet(const RefStep& ref) {
  mjData* rd = id_ref_.get();
  for (const Sole& s : soles_) {
    if (!ref.geom_held[s.geom]) continue;
    // The sole's normal in the reference (world): column `axis` of the geom's orientation.
    const double* R = rd->geom_xmat + 9 * s.geom;
    Vector3d u(R[s.axis], R[3 + s.axis], R[6 + s.axis]);
    if (u.z() < 0) u = -u;
    const double tilt = std::acos(std::clamp(u.z(), -1.0, 1.0));
    if (tilt < 1e-9 || tilt > kFlatTilt) continue;
    // Turn the reference foot by the rotation that levels its sole (axis u x z).
    const Quaterniond level = Quaterniond::FromTwoVectors(u, Vector3d::UnitZ());
    double* q = rd->xquat + 4 * s.body;
    const Quaterniond qb = (level * Quaterniond(q[0], q[1], q[2], q[3])).normalized();
    q[0] = qb.w();
    q[1] = qb.x();
    q[2] = qb.y();
    q[3] = qb.z();
  }
}

void Controller::PlaceSwingFeet(mjData* d, const RefStep& ref) {
  // A swing foot's horizontal target is the reference's offset from the centre of mass, applied to
  // the simulated centre of mass, moved by the capture-point rule on the COM's error against the
  // reference: a body that lags steps shorter and so speeds up, one that leads steps longer.
  // (Targets at the reference's world positions would make a lagging body step ever farther ahead
  // of itself and brake.)
  const mjModel* m = m_;
  mjData* rd = id_ref_.get();
  mj_comPos(m, rd);
  std::copy(ref.v.begin(), ref.v.end(), rd->qvel);
  mj_comVel(m, rd);
  mj_subtreeVel(m, rd);
  mj_subtreeVel(m, d);
  const Vector3d com(d->subtree_com), vcom(d->subtree_linvel), com_ref(rd->subtree_com), vcom_ref(rd->subtree_linvel);
  const BalanceConfig& bc = config_.balance;
  Vector3d shift = Vector3d::Zero();
  if (bc.enabled) {
    shift = config_.id.step_cd * (com - com_ref) + config_.id.step_cv * (vcom - vcom_ref);
    shift.z() = 0;
    if (shift.norm() > bc.max_shift) shift *= bc.max_shift / shift.norm();
  }
  for (const BodyTask& t : id_->tasks) {
    if (!support_body_[t.body] || t.held) continue;
    double* x = rd->xpos + 3 * t.body;
    for (int k = 0; k < 2; ++k) x[k] = com[k] + (x[k] - com_ref[k]) + shift[k];
  }
}

namespace {

// Whether the reference has one of the leg's foot geoms down at geometry refresh j.
bool LegDown(const std::vector<std::vector<char>>& grid, const std::vector<int>& foot_geoms, long j) {
  for (int g : foot_geoms) {
    if (grid[j][g]) return true;
  }
  return false;
}

}  // namespace

long Controller::TouchdownIn(const Leg& leg, const RefStep& ref) const {
  // The first refresh after this one at which the leg has a geom down and had none the refresh
  // before, within kLandingHorizon.
  const auto& grid = *ref.down_grid;
  const long n = static_cast<long>(grid.size());
  const long horizon = std::lround(kLandingHorizon * config_.rate / kGeometryEvery);
  bool was_down = LegDown(grid, leg.foot_geoms, ref.refresh);
  for (long j = ref.refresh + 1; j < n && j <= ref.refresh + horizon; ++j) {
    const bool is_down = LegDown(grid, leg.foot_geoms, j);
    if (is_down && !was_down) return j - ref.refresh;
    was_down = is_down;
  }
  return std::numeric_limits<long>::max();
}

long Controller::LiftoffIn(const Leg& leg, const RefStep& ref) const {
  const auto& grid = *ref.down_grid;
  const long n = static_cast<long>(grid.size());
  const long horizon = std::lround(kLandingHorizon * config_.rate / kGeometryEvery);
  for (long j = ref.refresh + 1; j < n && j <= ref.refresh + horizon; ++j) {
    if (!LegDown(grid, leg.foot_geoms, j)) return j - ref.refresh;
  }
  return std::numeric_limits<long>::max();
}

void Controller::ShiftFoot(mjData* d, const Leg& leg, const Vector3d& shift) {
  const mjModel* m = m_;
  const Vector3d hip(d->xpos + 3 * leg.thigh_body), foot(d->xpos + 3 * leg.foot_body);
  const Vector3d r = foot - hip;
  if (r.squaredNorm() < 1e-6) return;
  // The leg's rotation (world) that moves the foot by `shift`, then the hip DoFs that make it.
  const Vector3d omega = r.cross(shift) / r.squaredNorm();
  mj_jac(m, d, jacp_.data(), jacr_.data(), d->xpos + 3 * leg.thigh_body, leg.thigh_body);
  const int n = static_cast<int>(leg.hip_dofs.size());
  Eigen::MatrixXd A(3, n);
  for (int c = 0; c < n; ++c) {
    for (int k = 0; k < 3; ++k) A(k, c) = jacr_[k * m->nv + leg.hip_dofs[c]];
  }
  const Eigen::Matrix3d AAt = A * A.transpose() + 1e-6 * Eigen::Matrix3d::Identity();
  const Eigen::VectorXd dq = A.transpose() * AAt.ldlt().solve(omega);
  const double max_angle = config_.balance.max_angle;
  for (int c = 0; c < n; ++c) perr_[leg.hip_dofs[c]] -= std::clamp(dq[c], -max_angle, max_angle);
}

void Controller::AddBalance(mjData* d, const RefStep& ref) {
  const mjModel* m = m_;
  const BalanceConfig& bc = config_.balance;
  int stance = -1, n_stance = 0;
  for (size_t i = 0; i < legs_.size(); ++i) {
    bool held = false;
    for (int g : legs_[i].foot_geoms) held = held || ReferenceStands(ref, g, bc.stance);
    if (held) {
      stance = static_cast<int>(i);
      ++n_stance;
    }
  }
  if (legs_.size() < 2) return;
  auto capped = [&](Vector3d shift) {
    shift.z() = 0;
    if (shift.norm() > bc.max_shift) shift *= bc.max_shift / shift.norm();
    return shift;
  };
  if (n_stance == 0 && bc.flight && ref.down_grid) {
    // A jump's flight: the reference's centre of mass falls freely (not a walk's frames whose
    // hovering feet are all above kHoldHeight) and it lands on two feet or more, within
    // kLandTogether of each other. Those feet move by the capture-point rule on the velocity error
    // alone (no stance foot to measure from). A run's or a hop's landing on one foot is left alone:
    // placed in the air that foot cost mass_run 0.100 -> 0.125 m and a cut of CMU 01_01 0.094 ->
    // 0.145 m (the README's twenty-first session); fair1's two-footed landings gained 0.050 -> 0.037.
    if (!ReferenceFallsFreely(ref, m->opt.gravity[2])) return;
    std::vector<long>& t = touchdown_;
    t.resize(legs_.size());
    long first = std::numeric_limits<long>::max();
    for (size_t i = 0; i < legs_.size(); ++i) first = std::min(first, t[i] = TouchdownIn(legs_[i], ref));
    if (first == std::numeric_limits<long>::max()) return;
    const long together = std::lround(kLandTogether * config_.rate / kGeometryEvery);
    int landing = 0;
    for (size_t i = 0; i < legs_.size(); ++i) landing += t[i] <= first + together;
    if (landing < 2) return;
    mj_subtreeVel(m, d);
    const Vector3d com(d->subtree_com), vcom(d->subtree_linvel);
    const Vector3d shift = capped(bc.cv * (vcom - ref.com_vel) + bc.drift * (com - ref.com));
    for (size_t i = 0; i < legs_.size(); ++i) {
      if (t[i] <= first + together) ShiftFoot(d, legs_[i], shift);
    }
    return;
  }
  if (n_stance != 1) return;
  const Leg& st = legs_[stance];
  if (bc.walk_steps && ref.down_grid) {
    // A walk's step only: the swing foot lands before the stance foot lifts (no landing within
    // the horizon: a held-up foot, which no placement serves). mass_run 0.075 -> 0.069 m over
    // seeds 0-2, but the hop 0.055 -> 0.057 m (the README's twenty-fifth session).
    long land = std::numeric_limits<long>::max();
    for (size_t i = 0; i < legs_.size(); ++i) {
      if (static_cast<int>(i) != stance) land = std::min(land, TouchdownIn(legs_[i], ref));
    }
    if (land == std::numeric_limits<long>::max() || land > LiftoffIn(st, ref)) return;
  }
  mj_subtreeVel(m, d);
  const Vector3d com(d->subtree_com), vcom(d->subtree_linvel);
  const Vector3d foot(d->xpos + 3 * st.foot_body), foot_ref(ref.body_pos.data() + 3 * st.foot_body);
  const Vector3d shift = capped(bc.cd * ((com - foot) - (ref.com - foot_ref)) + bc.cv * (vcom - ref.com_vel) + bc.drift * (com - ref.com));
  for (size_t i = 0; i < legs_.size(); ++i) {
    if (static_cast<int>(i) != stance) ShiftFoot(d, legs_[i], shift);
  }
}

void Controller::AddSupport(const mjData* d, const RefStep& ref) {
  const mjModel* m = m_;
  const SupportConfig& sc = config_.support;
  // Supports: each foot or toe body touching the ground, at its contacts' mean position.
  // (The shares keep their vectors' capacity from step to step.)
  num_supports_ = 0;
  support_force_.setZero();
  for (int c = 0; c < d->ncon; ++c) {
    const mjContact& con = d->contact[c];
    const int other = con.geom1 == ground_geom_ ? con.geom2 : con.geom2 == ground_geom_ ? con.geom1 : -1;
    if (other < 0) continue;
    const int b = m->geom_bodyid[other];
    if (!support_body_[b]) continue;
    size_t i = 0;
    while (i < num_supports_ && supports_[i].body != b) ++i;
    if (i == num_supports_) {
      if (supports_.size() == num_supports_) supports_.emplace_back();
      SupportShare& s = supports_[num_supports_++];
      s.body = b;
      s.contacts.clear();
      // The first contact's box, and across its sole: its y axis along the floor (zero for another shape).
      s.geom = m->geom_type[other] == mjGEOM_BOX ? other : -1;
      s.across = s.geom >= 0 ? Vector3d(d->geom_xmat[9 * other + 1], d->geom_xmat[9 * other + 4], 0) : Vector3d::Zero();
    }
    supports_[i].contacts.emplace_back(con.pos);
  }
  if (num_supports_ == 0 || m->jnt_type[0] != mjJNT_FREE) {
    num_supports_ = 0;
    return;
  }
  const double mass_scale = config_.character.mass / 70.0;
  const Vector3d p(d->qpos), v(d->qvel), p_ref(ref.q.data()), v_ref(ref.v.data());
  const Quaterniond q(d->qpos[3], d->qpos[4], d->qpos[5], d->qpos[6]), qr(ref.q[3], ref.q[4], ref.q[5], ref.q[6]);
  const Vector3d e = -model::QuaternionToRotationVector(q.conjugate() * qr);  // root frame
  const Vector3d w(d->qvel + 3), w_ref(ref.v.data() + 3);                     // root frame
  // In a belt's frame its inertia (frame_accel) moves the body too: the ground does the rest.
  // The fed-forward acceleration, shortened by com_accel_min: a walk's few m/s² left alone.
  Vector3d accel = ref.com_accel - ref.frame_accel;
  const double accel_norm = accel.norm();
  accel *= accel_norm > sc.com_accel_min ? 1.0 - sc.com_accel_min / accel_norm : 0.0;
  // max_force caps the weight and the PD; the fed-forward mass x acceleration comes on top.
  Vector3d force = Vector3d(0, 0, sc.weight_fraction * body_mass_ * -m->opt.gravity[2]) + mass_scale * (sc.kp_position * (p_ref - p) + sc.kd_position * (v_ref - v));
  force = ClampNorm(force, sc.max_force) + sc.com_accel * body_mass_ * accel;
  support_force_ = force;
  Vector3d torque;
  if (sc.trunk && trunk_body_ >= 0) {
    // Hold the trunk's world orientation (the upper body's lean), damping its angular velocity
    // towards the reference root's.
    const int b = trunk_body_;
    const Quaterniond qt(d->xquat[4 * b], d->xquat[4 * b + 1], d->xquat[4 * b + 2], d->xquat[4 * b + 3]);
    const Quaterniond qtr(ref.body_quat[4 * b], ref.body_quat[4 * b + 1], ref.body_quat[4 * b + 2], ref.body_quat[4 * b + 3]);
    const Vector3d et = -model::QuaternionToRotationVector(qt.conjugate() * qtr);  // trunk frame
    const Vector3d wt(d->cvel + 6 * b);                                             // world
    const Vector3d wt_ref = qr.toRotationMatrix() * w_ref;                          // world
    torque = mass_scale * (qt.toRotationMatrix() * (-sc.kp_rotation * et) + sc.kd_rotation * (wt_ref - wt));
  } else {
    torque = q.toRotationMatrix() * (mass_scale * (-sc.kp_rotation * e + sc.kd_rotation * (w_ref - w)));
  }
  torque = ClampNorm(torque, sc.max_torque);
  // Each support carries an equal share; the ground's wrench on it, moved to the root, is the
  // share of the virtual wrench: force f, torque t - (p_i - p_root) x f.
  const double share = 1.0 / num_supports_;
  const Vector3d root_pos(d->xpos + 3 * m->jnt_bodyid[0]);
  for (size_t i = 0; i < num_supports_; ++i) {
    SupportShare& s = supports_[i];
    const int b = s.body;
    s.point.setZero();
    for (const Vector3d& c : s.contacts) s.point += c;
    s.point /= static_cast<double>(s.contacts.size());
    const Vector3d& point = s.point;
    const Vector3d f = share * force;
    Vector3d t = share * torque - (point - root_pos).cross(f);
    const double fz = std::max(0.0, f.z());
    // The extent of `pts` along `dir` from the point: [lo, hi].
    auto extent = [&](std::span<const Vector3d> pts, const Vector3d& dir) {
      double lo = 0, hi = 0;
      for (const Vector3d& c : pts) {
        lo = std::min(lo, (c - point).dot(dir));
        hi = std::max(hi, (c - point).dot(dir));
      }
      return std::pair{lo, hi};
    };
    const bool sole = sc.cop == SupportConfig::Cop::kSole && s.geom >= 0;
    if (sole || sc.cop == SupportConfig::Cop::kFull) {
      // The ground's force through a centre of pressure r off the point has the moment r x f about
      // it, (r_y f_z, -r_x f_z) across the floor: r within the contacts' extent (full) or the box's
      // footprint, its eight corners (sole: where it could press if it lay flat) bounds it.
      std::array<Vector3d, 8> corners;
      std::span<const Vector3d> pts = s.contacts;
      if (sole) {
        const int g = s.geom;
        const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(d->geom_xmat + 9 * g);
        const Vector3d centre(d->geom_xpos + 3 * g), half(m->geom_size + 3 * g);
        for (int k = 0; k < 8; ++k) corners[k] = centre + R * Vector3d(k & 1 ? half.x() : -half.x(), k & 2 ? half.y() : -half.y(), k & 4 ? half.z() : -half.z());
        pts = corners;
      }
      const auto [x_lo, x_hi] = extent(pts, Vector3d::UnitX());
      const auto [y_lo, y_hi] = extent(pts, Vector3d::UnitY());
      t.x() = std::clamp(t.x(), fz * y_lo, fz * y_hi);
      t.y() = std::clamp(t.y(), -fz * x_hi, -fz * x_lo);
    } else if (sc.cop == SupportConfig::Cop::kRoll && s.across.norm() > 0.1) {
      // Across the sole only: a shift r along the floor's unit l across it moves the moment about
      // u = l x z (along the sole) by r f_z.
      const Vector3d l = s.across.normalized(), u = l.cross(Vector3d::UnitZ());
      const auto [lo, hi] = extent(s.contacts, l);
      const double along = t.dot(u);
      t += (std::clamp(along, fz * lo, fz * hi) - along) * u;
    }
    s.force = f;
    s.moment = t;
    mj_jac(m, d, jacp_.data(), jacr_.data(), point.data(), b);
    // The generalized force of the wrench (f at the point, t) on one DoF: its column of J^T w.
    auto generalized = [&](int dof) {
      double g = 0;
      for (int k = 0; k < 3; ++k) g += jacp_[k * m->nv + dof] * f[k] + jacr_[k * m->nv + dof] * t[k];
      return g;
    };
    const std::vector<int>& chain = chain_[b];
    for (size_t c = 0; c < chain.size(); ++c) {
      const int dof = chain[c];
      if (one_axis_[dof].isZero()) {
        tau_[dof] -= generalized(dof);
        continue;
      }
      // A knee made a ball joint (control.support.knee_axis): only the torque about the axis its
      // motion turns it about. The other two components turn a flexed knee about the shin at a
      // push-off (mass_run: 40 degrees under plain stable PD with the support, 6 without).
      // (A ball's three DoFs follow each other in the chain, in its body's frame.)
      Eigen::Vector3d g3(generalized(dof), generalized(dof + 1), generalized(dof + 2));
      g3 = one_axis_[dof] * one_axis_[dof].dot(g3);
      for (int i = 0; i < 3; ++i) tau_[dof + i] -= g3[i];
      c += 2;
    }
  }
}

void Controller::Apply(mjData* d, const RefStep& ref, const double* correction, ControlStats* stats) {
  const mjModel* m = m_;
  const int nv = m->nv, nu = compiled_->num_joint_actuators();  // the joints' motors (the grips: PlaceHandholds)
  const double dt = m->opt.timestep;
  const double* q_ref = ref.q.data();
  const double* v_ref = ref.v.data();
  // The handholds where they are at this step's time (mocap bodies: nothing moves them but this).
  compiled_->PlaceHandholds(d, ref.time);
  // The tracked frame's inertia (a treadmill's belt speeding up): each body's mass times the
  // frame's acceleration, at its centre of mass (MuJoCo applies xfrc_applied there).
  // The stable PD's and the id law's equations of motion take it too, as the generalized force
  // MuJoCo makes of it (qfrc_frame_), so that their predicted accelerations are the step's.
  const bool frame_moves = !ref.frame_accel.isZero(0);
  if (frame_moves) qfrc_frame_.setZero();
  for (int b = 1; b < m->nbody; ++b) {
    for (int k = 0; k < 3; ++k) d->xfrc_applied[6 * b + k] = m->body_mass[b] * ref.frame_accel[k];
    if (frame_moves) mj_applyFT(m, d, d->xfrc_applied + 6 * b, d->xfrc_applied + 6 * b + 3, d->xipos + 3 * b, b, qfrc_frame_.data());
  }
  // Position error e = q (-) q_ref per DoF, in the joint's tangent space.
  for (int dof = 0; dof < nv; ++dof) {
    perr_[dof] = 0;
    if (dof_qpos_[dof] < 0) continue;
    if (!dof_ball_[dof]) perr_[dof] = d->qpos[dof_qpos_[dof]] - q_ref[dof_qpos_[dof]];
  }
  // The root's error: assistance pushes on it; the id law tracks it through the ground forces
  // (and a sampling correction may move its target).
  if ((config_.assist.enabled || law_id_) && m->jnt_type[0] == mjJNT_FREE) {
    const Quaterniond q(d->qpos[3], d->qpos[4], d->qpos[5], d->qpos[6]), qr(q_ref[3], q_ref[4], q_ref[5], q_ref[6]);
    const Vector3d e = -model::QuaternionToRotationVector(q.conjugate() * qr);  // local frame, as qvel[3:6]
    for (int k = 0; k < 3; ++k) {
      perr_[k] = d->qpos[k] - q_ref[k];
      perr_[3 + k] = e[k];
    }
  }
  for (int dof = 0; dof < nv; ++dof) {
    if (!dof_ball_[dof] || dof_qpos_[dof] < 0 || (dof > 0 && dof_ball_[dof - 1] && dof_qpos_[dof - 1] == dof_qpos_[dof])) continue;
    const int a = dof_qpos_[dof];
    const Quaterniond q(d->qpos[a], d->qpos[a + 1], d->qpos[a + 2], d->qpos[a + 3]);
    const Quaterniond qr(q_ref[a], q_ref[a + 1], q_ref[a + 2], q_ref[a + 3]);
    const Vector3d e = -model::QuaternionToRotationVector(q.conjugate() * qr);  // local frame
    for (int k = 0; k < 3; ++k) perr_[dof + k] = e[k];
  }
  if (config_.balance.enabled && !law_id_) AddBalance(d, ref);
  // A correction moves the target: the error shrinks by it.
  if (correction) {
    for (size_t i = 0; i < corrected_dofs.size(); ++i) perr_[corrected_dofs[i]] -= correction[i];
  }
  // Inverse-dynamics feedforward: the generalized forces that produce the reference's
  // acceleration in the reference state (mj_inverse), on the actuated DoFs, each clamped to
  // feedforward_max_ratio of its strength. Off by default.
  if (config_.feedforward) {
    std::copy(ref.q.begin(), ref.q.end(), ff_data_->qpos);
    std::copy(ref.v.begin(), ref.v.end(), ff_data_->qvel);
    for (int k = 0; k < nv; ++k) ff_data_->qacc[k] = ref.a[k];
    mj_inverse(m, ff_data_.get());
    for (int dof = 0; dof < nv; ++dof) {
      const double cap = config_.feedforward_max_ratio * strength_[dof];
      tau_ff_[dof] = strength_[dof] > 0 ? std::clamp(ff_data_->qfrc_inverse[dof], -cap, cap) : 0.0;
    }
  }
  if (law_id_) {
    // Desired accelerations: the reference's plus PD feedback, the root's from its own gains.
    const bool free_root = m->jnt_type[0] == mjJNT_FREE;
    const IdConfig& ic = config_.id;
    for (int dof = 0; dof < nv; ++dof) {
      const bool root = free_root && dof < 6;
      const double w = root ? ic.root_omega : ic.omega, z = root ? ic.root_zeta : ic.zeta;
      a_des_[dof] = ref.a_smooth[dof] - w * w * perr_[dof] - 2 * z * w * (d->qvel[dof] - v_ref[dof]);
    }
    for (BodyTask& t : id_->tasks) {
      if (!support_body_[t.body]) continue;
      t.held = false;
      t.sole_height = 1e9;
      for (int g = 0; g < m->ngeom; ++g) {
        if (m->geom_bodyid[g] != t.body || !ref.geom_held[g] || !(m->geom_contype[g] || m->geom_conaffinity[g])) continue;
        t.held = true;
        t.sole_height = std::min(t.sole_height, sim::GeomLowestPoint(m, d, g));
      }
    }
    std::copy(ref.q.begin(), ref.q.end(), id_ref_->qpos);
    mj_kinematics(m, id_ref_.get());
    FlattenHeldFeet(ref);
    PlaceSwingFeet(d, ref);
    id_->ref_xpos = id_ref_->xpos;
    id_->ref_xquat = id_ref_->xquat;
    id_->ref_v = ref.v.data();
    id_->ref_a = ref.a_smooth.data();
    id_->soles.clear();
    for (const Sole& sole : soles_) {
      if (ground_geom_ >= 0 && ref.geom_held[sole.geom] && sim::GeomLowestPoint(m, d, sole.geom) < kSoleReach) id_->soles.push_back({sole.geom, sole.axis});
    }
    id_->qfrc_field = frame_moves ? qfrc_frame_.data() : nullptr;
    id_->Solve(d, a_des_, ref.geom_held, ground_geom_, body_mass_, &tau_);
    for (int dof = 0; dof < nv; ++dof) tau_[dof] += tau_ff_[dof];
  } else if (config_.tracker == TrackerKind::kPd) {
    for (int dof = 0; dof < nv; ++dof) tau_[dof] = -kp_[dof] * perr_[dof] - kd_[dof] * (d->qvel[dof] - v_ref[dof]) + tau_ff_[dof];
  } else {
    // Stable PD (Tan, Liu, Turk 2011): (M + dt Kd) qdd = -Kp (e + dt qd) - Kd (qd - qd_ref) - C + passive,
    // tau = -Kp (e + dt qd) - Kd (qd + dt qdd - qd_ref). Root rows carry gains only when assisted.
    // Joint damping B (sim.damping controller) is taken implicitly the same way: B joins Kd in
    // M + dt (Kd + B), -B qd joins the right side, and -B (qd + dt qdd) is applied as a passive
    // generalized force (qfrc_applied), outside the muscles' strength; MuJoCo's integrator
    // then has no damping to factor a second matrix for.
    // M + dt Kd (+ the contact penalty) keeps the sparsity of MuJoCo's tree-structured mass
    // matrix, so it is factored by mj_factorM in place of qM and the original factor restored.
    // mj_factorM and mj_solveM work on d->qM, d->qLD, d->qLDiagInv and d->qLDiagSqrtInv: point
    // those at our own buffers for the duration, so that MuJoCo's factor of M itself stays untouched.
    std::copy(d->qM, d->qM + m->nM, spd_M_.data());
    mjtNum* const saved_M = d->qM;
    mjtNum* const saved_LD = d->qLD;
    mjtNum* const saved_LDiagInv = d->qLDiagInv;
    mjtNum* const saved_LDiagSqrtInv = d->qLDiagSqrtInv;
    d->qM = spd_M_.data();
    d->qLD = spd_LD_.data();
    d->qLDiagInv = spd_LDiagInv_.data();
    d->qLDiagSqrtInv = spd_LDiagSqrtInv_.data();
    double max_diag = 0;
    for (int dof = 0; dof < nv; ++dof) {
      max_diag = std::max(max_diag, d->qM[m->dof_Madr[dof]]);
      d->qM[m->dof_Madr[dof]] += dt * (kd_[dof] + damping_[dof]);
      const double pe = perr_[dof] + dt * d->qvel[dof];
      b_[dof] = -kp_[dof] * pe - kd_[dof] * (d->qvel[dof] - v_ref[dof]) - damping_[dof] * d->qvel[dof] - d->qfrc_bias[dof] + d->qfrc_passive[dof] +
                tau_ff_[dof];
      if (frame_moves) b_[dof] += qfrc_frame_[dof];
    }
    // Contact-aware: contacts that the reference keeps too are taken as holding (a penalty
    // mu J^T J on the contact points' acceleration), so a stance foot is not predicted to spin
    // freely, which would cancel most of the ankle's stiffness; a foot about to swing stays
    // free to lift. J^T J of a body-ground contact lies on one chain of the tree, inside M's
    // sparsity pattern.
    if (contact_penalty_ > 0) {
      const double mu = contact_penalty_ * max_diag;
      int held_contact = -1;  // rows of one contact are consecutive
      bool held = false;
      for (int row = 0; row < d->nefc; ++row) {
        const int type = d->efc_type[row];
        if (type != mjCNSTR_CONTACT_FRICTIONLESS && type != mjCNSTR_CONTACT_PYRAMIDAL && type != mjCNSTR_CONTACT_ELLIPTIC) continue;
        const int ci = d->efc_id[row];
        if (ci != held_contact) {
          const mjContact& con = d->contact[ci];
          const int body_geom = con.geom1 == ground_geom_ ? con.geom2 : con.geom1;
          held_contact = ci;
          held = ref.geom_low[body_geom] <= kHoldHeight;
        }
        if (!held) continue;
        // The row, dense (MuJoCo stores it sparse for larger models).
        if (sparse_jacobian_) {
          for (int k : row_nz_) jrow_[k] = 0.0;
          row_nz_.clear();
          const int adr = d->efc_J_rowadr[row];
          for (int k = 0; k < d->efc_J_rownnz[row]; ++k) {
            jrow_[d->efc_J_colind[adr + k]] = d->efc_J[adr + k];
            row_nz_.push_back(d->efc_J_colind[adr + k]);
          }
        } else {
          std::copy(d->efc_J + static_cast<size_t>(row) * nv, d->efc_J + static_cast<size_t>(row + 1) * nv, jrow_.data());
        }
        for (int i = 0; i < nv; ++i) {
          if (jrow_[i] == 0.0) continue;
          int adr = m->dof_Madr[i];
          for (int j = i; j >= 0; j = m->dof_parentid[j], ++adr) d->qM[adr] += mu * jrow_[i] * jrow_[j];
        }
      }
    }
    mj_factorM(m, d);
    mj_solveM(m, d, qdd_.data(), b_.data(), 1);
    d->qM = saved_M;
    d->qLD = saved_LD;
    d->qLDiagInv = saved_LDiagInv;
    d->qLDiagSqrtInv = saved_LDiagSqrtInv;
    for (int dof = 0; dof < nv; ++dof) {
      tau_[dof] = -kp_[dof] * (perr_[dof] + dt * d->qvel[dof]) - kd_[dof] * (d->qvel[dof] + dt * qdd_[dof] - v_ref[dof]) + tau_ff_[dof];
      if (damping_[dof] > 0) d->qfrc_applied[dof] = -damping_[dof] * (d->qvel[dof] + dt * qdd_[dof]);
    }
  }
  if (config_.support.enabled && !law_id_) AddSupport(d, ref);
  for (int a = 0; a < nu; ++a) {
    const int dof = act_dof_[a];
    const double s = strength_[dof];
    const double want = tau_[dof];
    const double applied = std::clamp(want, -s, s);
    if (stats) {
      if (std::abs(want) > s) {
        ++stats->saturated;
        if (!stats->saturated_per_actuator.empty()) ++stats->saturated_per_actuator[a];
      }
      ++stats->samples;
      stats->max_ratio = std::max(stats->max_ratio, std::abs(applied) / s);
    }
    d->ctrl[a] = applied;
  }
  // Root assistance: the PD's generalized force on the free joint, force and torque capped.
  if (config_.assist.enabled) {
    force_w_ = ClampNorm(Vector3d(tau_[0], tau_[1], tau_[2]), config_.assist.max_force);
    const Vector3d torque_local = ClampNorm(Vector3d(tau_[3], tau_[4], tau_[5]), config_.assist.max_torque);
    for (int k = 0; k < 3; ++k) {
      d->qfrc_applied[k] = force_w_[k];
      d->qfrc_applied[3 + k] = torque_local[k];
    }
  }
}

void CorrectionPlan::At(long k, double* out) const {
  if (dims == 0) return;
  const long w = k / window_steps;
  if (knots.empty()) {
    std::fill(out, out + dims, 0.0);
    return;
  }
  if (w >= static_cast<long>(knots.size())) {
    std::copy(knots.back().begin(), knots.back().end(), out);
    return;
  }
  const double frac = static_cast<double>(k - w * window_steps + 1) / window_steps;
  const std::vector<double>& next = knots[w];
  for (int i = 0; i < dims; ++i) out[i] = RampCorrection(w > 0 ? knots[w - 1][i] : 0.0, next[i], frac);
}

}  // namespace charsim::control::internal

// Inverse dynamics with ground contact forces: the bound-constrained QP solver meets its optimality
// conditions, the torques it computes hold a standing body still with the ground carrying exactly
// its weight, and the id tracker follows the embedded motions with no external force.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <random>

#include "control/contact_id.h"
#include "control/internal.h"
#include "control/tracker.h"
#include "model/config.h"
#include "model/error.h"
#include "model/keyframe_io.h"
#include "tests/test_support.h"

namespace charsim::control {
namespace {

using internal::SolveNonNegativeQp;

// KKT conditions of min 0.5 x'Sx - r'x, x >= 0: x >= 0, gradient zero where x > 0 and
// non-negative where x = 0, complementarity.
void ExpectKkt(const Eigen::MatrixXd& S, const Eigen::VectorXd& r, const Eigen::VectorXd& x) {
  const Eigen::VectorXd grad = S * x - r;
  // Round-off of the subsystem solves scales with |S| |x| (S is ill-conditioned by design).
  const double scale = 1.0 + r.cwiseAbs().maxCoeff() + S.cwiseAbs().maxCoeff() * x.cwiseAbs().maxCoeff();
  for (int i = 0; i < x.size(); ++i) {
    EXPECT_GE(x[i], 0.0) << i;
    if (x[i] > 0) EXPECT_NEAR(grad[i], 0.0, 1e-9 * scale) << i;
    else EXPECT_GE(grad[i], -1e-9 * scale) << i;
  }
}

TEST(ContactId, NonNegativeQpMeetsOptimalityConditions) {
  std::mt19937 rng(3);
  std::normal_distribution<double> g;
  int with_bounds = 0, interior = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 1 + trial % 40;
    Eigen::MatrixXd A(n + 3, n);
    for (int i = 0; i < A.rows(); ++i) {
      for (int j = 0; j < n; ++j) A(i, j) = g(rng);
    }
    // Low-rank plus a small ridge, like the contact problem (six root rows, many pyramid edges).
    const Eigen::MatrixXd B = trial % 2 ? Eigen::MatrixXd(A.topRows(std::min(6, n))) : A;
    Eigen::MatrixXd S = B.transpose() * B;
    S.diagonal().array() += 1e-6;
    Eigen::VectorXd r(n);
    for (int i = 0; i < n; ++i) r[i] = g(rng);
    Eigen::VectorXd x;
    SolveNonNegativeQp(S, r, &x);
    ExpectKkt(S, r, x);
    with_bounds += (x.array() == 0).any();
    interior += (x.array() > 0).any();
  }
  // Variables at the bound and inside both occurred, so both branches of the conditions ran.
  EXPECT_GT(with_bounds, 50);
  EXPECT_GT(interior, 50);
  // The unconstrained optimum is returned when it is feasible.
  Eigen::MatrixXd S = Eigen::MatrixXd::Identity(3, 3) * 2;
  Eigen::VectorXd r(3);
  r << 2, 4, -6;
  Eigen::VectorXd x;
  SolveNonNegativeQp(S, r, &x);
  EXPECT_DOUBLE_EQ(x[0], 1.0);
  EXPECT_DOUBLE_EQ(x[1], 2.0);
  EXPECT_DOUBLE_EQ(x[2], 0.0);
}

TEST(ContactId, LowRankSolverMatchesTheGeneralOne) {
  std::mt19937 rng(5);
  std::normal_distribution<double> g;
  for (int trial = 0; trial < 100; ++trial) {
    const int n = 1 + trial % 48;
    Eigen::MatrixXd G(6, n), L(6, 6);
    for (int i = 0; i < 6; ++i) {
      for (int j = 0; j < n; ++j) G(i, j) = g(rng);
      for (int j = 0; j < 6; ++j) L(i, j) = g(rng);
    }
    const Eigen::MatrixXd K = L * L.transpose() + 0.1 * Eigen::MatrixXd::Identity(6, 6);
    Eigen::VectorXd b(6);
    for (int i = 0; i < 6; ++i) b[i] = g(rng);
    const double ridge = trial % 3 == 0 ? 1e-6 : 1e-2;
    Eigen::MatrixXd S = G.transpose() * K * G;
    S.diagonal().array() += ridge;
    const Eigen::VectorXd r = G.transpose() * b;
    Eigen::VectorXd x, y;
    SolveNonNegativeQp(S, r, &x);
    internal::SolveNonNegativeLowRankQp(G, K, b, ridge, &y);
    ExpectKkt(S, r, y);
    // The optimum is unique (S is positive definite): both reach the same objective and point.
    const double fx = 0.5 * x.dot(S * x) - r.dot(x), fy = 0.5 * y.dot(S * y) - r.dot(y);
    EXPECT_NEAR(fx, fy, 1e-7 * (1 + std::abs(fx))) << trial;
    EXPECT_LT((x - y).cwiseAbs().maxCoeff(), 1e-4 * (1 + x.cwiseAbs().maxCoeff())) << trial;
  }
}

TEST(ContactId, StandingTorquesHoldTheBodyWithTheGroundCarryingItsWeight) {
  const model::Clip clip = model::ReadMotionFile("configs/motions/stand.yaml");
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "control.tracker=id");
  const TrackConfig tc = ReadTrackConfig(config);
  const sim::CompiledModel compiled = CompileForTrack(clip, tc);
  const mjModel* m = compiled.model();
  internal::ReferenceStream stream(clip, compiled, 0.0, 1.0 / 600, /*for_id_law=*/true);
  sim::MjDataPtr data(mj_makeData(m));
  mjData* d = data.get();
  internal::InitialState(m, stream.Next(0), d);
  // Settle onto the ground under the id law, then test one step's plan against MuJoCo's answer.
  internal::Controller controller(compiled, tc);
  const int every = static_cast<int>(std::lround(1.0 / (600 * m->opt.timestep)));
  long k = 0;
  for (int step = 0; step < 600; ++step) {
    mj_step1(m, d);
    if (step % every == 0) controller.Apply(d, stream.Next(k++), nullptr, nullptr);
    mj_step2(m, d);
  }
  mj_step1(m, d);
  const internal::RefStep& ref = stream.Next(k);
  Eigen::VectorXd a_des = Eigen::VectorXd::Zero(m->nv);
  double mass = 0;
  for (int b = 1; b < m->nbody; ++b) mass += m->body_mass[b];
  const double weight = mass * -m->opt.gravity[2];
  const int ground = mj_name2id(m, mjOBJ_GEOM, "ground");
  // Standing still in the world, and in a frame accelerating at `a` (a belt speeding up: every
  // body feels m a at its centre of mass, qfrc_field), where friction must hold the body.
  for (const Eigen::Vector3d& a : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1.0, -0.5, 0)}) {
    SCOPED_TRACE(a.transpose());
    sim::MjDataPtr probe(mj_makeData(m));
    mj_copyData(probe.get(), m, d);
    Eigen::VectorXd field = Eigen::VectorXd::Zero(m->nv);
    for (int b = 1; b < m->nbody; ++b) {
      for (int i = 0; i < 3; ++i) probe->xfrc_applied[6 * b + i] = m->body_mass[b] * a[i];
      mj_applyFT(m, probe.get(), probe->xfrc_applied + 6 * b, probe->xfrc_applied + 6 * b + 3, probe->xipos + 3 * b, b, field.data());
    }
    internal::ContactId id(m, tc.id);
    id.qfrc_field = field.data();
    Eigen::VectorXd tau(m->nv);
    const int nc = id.Solve(d, a_des, ref.geom_held, ground, mass, &tau);
    ASSERT_GE(nc, 4) << "both feet should be on the ground";
    // Root rows of tau: the external force the plan would still need, nearly none.
    for (int i = 0; i < 3; ++i) EXPECT_LT(std::abs(tau[i]), 0.01 * weight) << i;
    EXPECT_LT(id.qacc().cwiseAbs().maxCoeff(), 0.05);
    // MuJoCo, given those torques (and the frame's inertia), keeps the body still too: the ground
    // carries the weight and pushes back the inertia, -m a. (With the frame, MuJoCo's contacts
    // share the friction among the sole's points otherwise than the plan: a foot turns at up to
    // 23 rad/s² at first. The root stays: a plan blind to the field leaves it 1.25 m/s².)
    for (size_t j = 0; j < compiled.joints().size(); ++j) {
      const sim::JointDofs& jd = compiled.joints()[j];
      for (int c = 0; c < jd.count; ++c) probe->ctrl[jd.actuator_adr + c] = tau[jd.dof_adr + c];
    }
    mj_forward(m, probe.get());
    if (a.isZero()) {
      EXPECT_LT(Eigen::Map<const Eigen::VectorXd>(probe->qacc, m->nv).cwiseAbs().maxCoeff(), 0.5);
    }
    EXPECT_LT(Eigen::Map<const Eigen::Vector3d>(probe->qacc).norm(), 0.3);
    Eigen::Vector3d ground_force = Eigen::Vector3d::Zero();
    for (int c = 0; c < probe->ncon; ++c) {
      const mjContact& con = probe->contact[c];
      mjtNum f[6];
      mj_contactForce(m, probe.get(), c, f);
      const double s = con.geom1 == ground ? 1.0 : -1.0;  // on the body
      for (int r = 0; r < 3; ++r) ground_force += s * f[r] * Eigen::Vector3d(con.frame[3 * r], con.frame[3 * r + 1], con.frame[3 * r + 2]);
    }
    EXPECT_NEAR(ground_force.z(), weight, 0.03 * weight);
    EXPECT_LT((ground_force.head<2>() + mass * a.head<2>()).norm(), 0.03 * weight) << ground_force.transpose();
  }
}

TEST(ContactId, IdTrackerFollowsEmbeddedMotionsWithNoExternalForce) {
  for (const char* name : {"stand", "squat", "wave"}) {
    const model::Clip clip = model::ReadMotionFile(std::string("configs/motions/") + name + ".yaml");
    YAML::Node config = DefaultConfig();
    SetConfigValue(config, "control.tracker=id");
    const TrackResult r = Track(clip, config);
    EXPECT_TRUE(r.report["success"].get<bool>()) << name;
    EXPECT_EQ(r.report["assist_impulse_Ns"].get<double>(), 0.0) << name;
    EXPECT_EQ(r.report["tracker"], "id");
    // Stable PD reaches 0.003 / 0.023 / 0.006 m on these; inverse dynamics does better.
    EXPECT_LT(r.report["mpjpe_m"].get<double>(), 0.01) << name;
  }
}

TEST(ContactId, RootAssistanceIsRefusedWithTheIdTracker) {
  YAML::Node config = DefaultConfig();
  SetConfigValue(config, "control.tracker=id");
  SetConfigValue(config, "control.assist.enabled=true");
  EXPECT_THROW(ReadTrackConfig(config), InputError);
}

}  // namespace
}  // namespace charsim::control

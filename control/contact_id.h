// Inverse dynamics with ground contact forces (not installed API): the joint torques that make the
// body follow desired accelerations as closely as the ground allows, with no external force.
//
// One small quadratic programme per control step, over the generalized accelerations qacc and
// the ground forces of the contacts the reference keeps, each force a non-negative combination of
// its friction pyramid's edges (so a foot's centre of pressure stays inside its contacts and
// nothing pulls on the ground):
//
//   minimise  sum_i w_i (qacc_i - a_des_i)^2                    tracking (root rows weighted less)
//           + w_dyn |M_r qacc + c_r - G lambda|^2 / mass^2       the unactuated root's dynamics
//           + w_c  sum_contacts |J_p qacc + k_c J_p qvel|^2      held contacts do not move
//           + w_f  |lambda|^2 / mass^2                            the least force that does it
//   over qacc, lambda >= 0,
//
// then tau = M qacc + c - J^T f on the actuated DoFs. qacc is eliminated in closed form (the
// root's rows have rank 6, so the reduced problem needs six solves), and the bound-constrained
// remainder in lambda is solved exactly by a primal active-set method (Lawson-Hanson for a QP).
#pragma once

#include <mujoco/mujoco.h>

#include <Eigen/Core>
#include <vector>

#include "control/tracker.h"

namespace charsim::control::internal {

// A world-space task: body `body`'s origin position and/or orientation follows the reference's,
// desired acceleration J a_ref + kp (x_ref - x) + kd J (v_ref - v) (J-dot terms neglected).
struct BodyTask {
  int body = -1;
  bool position = true, rotation = true;
  // A foot the reference keeps down: the vertical task instead lowers the sole onto the ground
  // (`sole_height`: its lowest point's height, m) and holds it there, whatever the reference's
  // own height (mocap feet hover).
  bool held = false;
  double sole_height = 0;
  double weight = 1;
};

// A foot sole (a box geom) the reference keeps down: its bottom corners within kSoleReach of the
// ground are contact points of the QP even before MuJoCo's contact reaches them (a sole touching
// at one corner still has its whole support polygon), each asked to come down onto the ground.
struct SoleContact {
  int geom = -1;
  int axis = 2;  // the box axis across the sole
};
inline constexpr double kSoleReach = 0.01;  // m
inline constexpr double kSoleTouch = 0.002;  // m: a corner this low may carry force

class ContactId {
 public:
  // Weights, friction and gains from `config` (control.id; see IdConfig).
  ContactId(const mjModel* m, const IdConfig& config);
  std::vector<BodyTask> tasks;
  // The reference's body poses (3 nbody, 4 nbody), velocity and acceleration (nv) for the tasks.
  const double *ref_xpos = nullptr, *ref_xquat = nullptr, *ref_v = nullptr, *ref_a = nullptr;
  // A generalized force (nv) the bodies feel beside gravity and the contacts: a belt frame's
  // inertia (xfrc_applied). Null: none.
  const double* qfrc_field = nullptr;
  // `held[g]`: contacts of body geom g with `ground_geom` carry force (the reference keeps them).
  // a_des: desired qacc (nv). Fills tau (nv; root rows are the residual external force the
  // solution would have needed, for diagnostics) and returns the number of force-carrying
  // contacts. Needs the state after mj_step1 (positions, M, bias and passive forces, contacts).
  int Solve(const mjData* d, const Eigen::VectorXd& a_des, const std::vector<char>& held, int ground_geom, double body_mass,
            Eigen::VectorXd* tau);
  // Held soles (replace MuJoCo's contacts of their geoms); set before Solve.
  std::vector<SoleContact> soles;
  const Eigen::VectorXd& qacc() const { return qacc_; }
  const Eigen::VectorXd& lambda() const { return lambda_; }

 private:
  const mjModel* m_;
  IdConfig w_;  // control.id
  int nv_;
  Eigen::MatrixXd M_, H_, Jp_, G_, MrT_, X_, S_;
  Eigen::VectorXd c_, g_, qacc_, lambda_, r_, tmp_;
  std::vector<mjtNum> jacp_, jacr_, dense_M_;
  Eigen::MatrixXd Jt_;
  std::vector<int> con_body_;
  std::vector<Eigen::Vector3d> con_pos_;
  std::vector<double> con_height_;
  std::vector<Eigen::Matrix<double, 3, 4>> edges_;
  std::vector<std::vector<int>> chain_;  // per body: the DoFs moving it
  void AddGram(const Eigen::Ref<const Eigen::MatrixXd>& J, const Eigen::Vector3d& target, double w, const std::vector<int>& cols);
};

// min 0.5 x^T S x - r^T x subject to x >= 0, S symmetric positive definite (n x n): a primal
// active-set method; exact up to round-off after finitely many steps. x holds the result.
void SolveNonNegativeQp(const Eigen::MatrixXd& S, const Eigen::VectorXd& r, Eigen::VectorXd* x);
// The same for S = G^T K G + ridge I and r = G^T b with G p x n (p small: the root's six rows),
// K p x p symmetric: each step solves a system of at most p unknowns instead of n.
void SolveNonNegativeLowRankQp(const Eigen::MatrixXd& G, const Eigen::MatrixXd& K, const Eigen::VectorXd& b, double ridge, Eigen::VectorXd* x);

}  // namespace charsim::control::internal

#include "control/tracker.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>

#include "model/version.h"
#include "model/config.h"
#include "model/error.h"
#include "model/kinematics.h"
#include "model/yaml_util.h"

namespace charsim::control {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

// A contact is kept by the reference when the reference's geom is this close to the ground (m).
constexpr double kHoldHeight = 0.03;

// Number of leading frames to skip: frames before a pose jump at the very start that is more than
// ten times the clip's typical frame-to-frame change and over 20 degrees (at most 3 frames).
int LeadingJumpFrames(const model::Clip& clip) {
  const auto& f = clip.motion.frames;
  if (clip.keyframes || f.size() < 20) return 0;
  auto change = [&](size_t a) {
    double worst = 0;
    for (size_t j = 0; j < f[a].joint_rotations.size(); ++j) worst = std::max(worst, model::AngleBetween(f[a].joint_rotations[j], f[a + 1].joint_rotations[j]));
    return std::max(worst, model::AngleBetween(f[a].root_orientation, f[a + 1].root_orientation));
  };
  std::vector<double> typical;
  for (size_t a = 3; a < std::min<size_t>(f.size() - 1, 200); ++a) typical.push_back(change(a));
  std::nth_element(typical.begin(), typical.begin() + typical.size() / 2, typical.end());
  const double median = typical[typical.size() / 2];
  for (int k = 0; k < 3; ++k) {
    const double c = change(k);
    if (c > 20.0 * M_PI / 180.0 && c > 10.0 * median) return k + 1;
  }
  return 0;
}

Vector3d ClampNorm(const Vector3d& v, double max) {
  const double n = v.norm();
  return n > max ? Vector3d(v * (max / n)) : v;
}

}  // namespace

nlohmann::ordered_json YamlToJson(const YAML::Node& node) {
  if (node.IsMap()) {
    nlohmann::ordered_json j = nlohmann::ordered_json::object();
    for (const auto& kv : node) j[kv.first.Scalar()] = YamlToJson(kv.second);
    return j;
  }
  if (node.IsSequence()) {
    nlohmann::ordered_json j = nlohmann::ordered_json::array();
    for (const auto& v : node) j.push_back(YamlToJson(v));
    return j;
  }
  if (node.IsScalar()) {
    const std::string& s = node.Scalar();
    if (s == "true") return true;
    if (s == "false") return false;
    try {
      size_t used = 0;
      const double v = std::stod(s, &used);
      if (used == s.size()) return v;
    } catch (...) {
    }
    return s;
  }
  return nullptr;
}

TrackConfig ReadTrackConfig(const YAML::Node& config, const std::string& source) {
  const std::string& f = source;
  TrackConfig c;
  c.physics = sim::ReadPhysicsOptions(config["sim"], f);
  c.character = sim::ReadCharacterConfig(config["character"], f);
  const YAML::Node ctl = config["control"];
  const std::string tracker = ReadString(ctl["tracker"], f, "control.tracker");
  if (tracker == "pd") c.tracker = TrackerKind::kPd;
  else if (tracker == "spd") c.tracker = TrackerKind::kStablePd;
  else throw InputError(f, LineOf(ctl["tracker"]), "expected control.tracker pd or spd, got '" + tracker + "'");
  c.rate = ReadDouble(ctl["rate"], f, "control.rate");
  if (!(c.rate > 0) || c.rate > 1.0 / c.physics.timestep + 1e-6) {
    throw InputError(f, LineOf(ctl["rate"]), fmt::format("expected control.rate in (0, {:.6g}] Hz (the physics rate), got {}", 1.0 / c.physics.timestep, c.rate));
  }
  c.kp_scale = ReadDouble(ctl["kp_scale"], f, "control.kp_scale");
  c.kd_scale = ReadDouble(ctl["kd_scale"], f, "control.kd_scale");
  c.contact_aware = ReadBool(ctl["contact_aware"], f, "control.contact_aware");
  c.feedforward = ReadBool(ctl["feedforward"], f, "control.feedforward");
  c.feedforward_max_ratio = ReadDouble(ctl["feedforward_max_ratio"], f, "control.feedforward_max_ratio");
  if (c.feedforward_max_ratio < 0 || c.feedforward_max_ratio > 1) {
    throw InputError(f, LineOf(ctl["feedforward_max_ratio"]), fmt::format("expected control.feedforward_max_ratio in [0, 1], got {}", c.feedforward_max_ratio));
  }
  if (c.kp_scale < 0 || c.kd_scale < 0) throw InputError(f, 0, "expected non-negative control.kp_scale and control.kd_scale");
  for (const auto& kv : ctl["gains"]) {
    const auto role = sim::ParseRole(kv.first.Scalar());
    if (!role) throw InputError(f, LineOf(kv.first), "unknown role '" + kv.first.Scalar() + "' in control.gains");
    Gains& g = c.gains[static_cast<int>(*role)];
    g.kp = ReadDouble(kv.second["kp"], f, "kp");
    g.kd = ReadDouble(kv.second["kd"], f, "kd");
    if (g.kp < 0 || g.kd < 0) throw InputError(f, LineOf(kv.second), "expected non-negative gains");
  }
  const YAML::Node a = ctl["assist"];
  c.assist.enabled = ReadBool(a["enabled"], f, "control.assist.enabled");
  c.assist.max_force = ReadDouble(a["max_force"], f, "control.assist.max_force");
  c.assist.max_torque = ReadDouble(a["max_torque"], f, "control.assist.max_torque");
  c.assist.kp_position = ReadDouble(a["kp_position"], f, "control.assist.kp_position");
  c.assist.kd_position = ReadDouble(a["kd_position"], f, "control.assist.kd_position");
  c.assist.kp_rotation = ReadDouble(a["kp_rotation"], f, "control.assist.kp_rotation");
  c.assist.kd_rotation = ReadDouble(a["kd_rotation"], f, "control.assist.kd_rotation");
  c.fall_contact_height = ReadDouble(config["fall"]["contact_height"], f, "fall.contact_height");
  c.fall_root_drift = ReadDouble(config["fall"]["root_drift"], f, "fall.root_drift");
  c.output_fps = ReadDouble(config["output"]["fps"], f, "output.fps");
  if (c.output_fps < 0) throw InputError(f, 0, "expected output.fps >= 0");
  c.stop_on_fall = ReadBool(config["output"]["stop_on_fall"], f, "output.stop_on_fall");
  c.skip_leading_jump = ReadBool(config["output"]["skip_leading_jump"], f, "output.skip_leading_jump");
  const double seed = ReadDouble(config["seed"], f, "seed");
  if (seed < 0 || seed != std::floor(seed)) throw InputError(f, LineOf(config["seed"]), "expected a non-negative whole seed");
  c.seed = static_cast<uint64_t>(seed);
  return c;
}

TrackResult Track(const model::Clip& clip, const YAML::Node& config, const Progress& progress, TrackLog* log,
                  const std::string& character_source) {
  const auto wall_start = std::chrono::steady_clock::now();
  TrackConfig tc = ReadTrackConfig(config);
  tc.character.source = character_source;
  if (clip.motion.frames.empty()) throw InputError(clip.source, 0, "expected a motion with frames, got none");

  model::Units units = clip.units;
  if (!tc.character.unit.empty()) {
    const auto mpu = model::MetresPerUnit(tc.character.unit);
    if (!mpu) throw InputError("config", 0, "unknown character.unit '" + tc.character.unit + "': expected m, cm, mm, inch or cmu");
    units.metres_per_unit = *mpu;
    units.name = tc.character.unit;
  }
  if (!tc.character.up.empty()) {
    if (tc.character.up != "x" && tc.character.up != "y" && tc.character.up != "z") throw InputError("config", 0, "expected character.up x, y or z");
    units.up_axis = tc.character.up[0] - 'x';
  }
  const sim::CompiledModel compiled = sim::Compile(clip.skeleton, units, tc.character, tc.physics, &clip.motion);
  const mjModel* m = compiled.model();
  sim::MjDataPtr data(mj_makeData(m));
  sim::MjDataPtr ref_data(mj_makeData(m));
  // Set-up (compiling, allocating MuJoCo's data) ends here; the rest is the stepping loop.
  const auto loop_start = std::chrono::steady_clock::now();
  const double compile_s = std::chrono::duration<double>(loop_start - wall_start).count();
  mjData* d = data.get();
  const int nq = m->nq, nv = m->nv, nu = m->nu;
  const double dt = m->opt.timestep;
  const int control_every = std::max(1, static_cast<int>(std::lround(1.0 / (tc.rate * dt))));
  const double control_dt = control_every * dt;
  // A leading pose jump (CMU's cgspeed files start with a T-pose frame) would start the body with
  // absurd velocities: simulation starts after it, and the skipped frames are written as they are.
  const int start_frame = tc.skip_leading_jump ? LeadingJumpFrames(clip) : 0;
  const double t0 = start_frame * clip.motion.frame_time;
  const double duration = clip.duration() - t0;
  const long n_steps = static_cast<long>(std::ceil(duration / dt - 1e-9));
  const double fd_h = std::min(clip.motion.frame_time, 1.0 / 120.0);  // reference velocity step

  // Per-actuator gains and maps (allocated once).
  const double mass_scale = tc.character.mass / 45.0;
  Eigen::VectorXd kp = Eigen::VectorXd::Zero(nv), kd = Eigen::VectorXd::Zero(nv), strength = Eigen::VectorXd::Zero(nv);
  std::vector<int> act_dof(nu, -1);
  std::vector<int> dof_qpos(nv, -1);
  std::vector<bool> dof_ball(nv, false);
  for (size_t j = 0; j < compiled.joints().size(); ++j) {
    const sim::JointDofs& jd = compiled.joints()[j];
    const Gains& g = tc.gains[static_cast<int>(compiled.segments()[j + 1].role)];
    for (int k = 0; k < jd.count; ++k) {
      const int dof = jd.dof_adr + k;
      kp[dof] = g.kp * mass_scale * tc.kp_scale;
      kd[dof] = g.kd * mass_scale * tc.kd_scale;
      strength[dof] = jd.strength[k];
      act_dof[jd.actuator_adr + k] = dof;
      dof_qpos[dof] = jd.type == sim::DofType::kBall ? jd.qpos_adr : jd.qpos_adr + k;
      dof_ball[dof] = jd.type == sim::DofType::kBall;
    }
  }
  // Root assistance acts through the same (stable) PD on the free joint's six DoFs, as a
  // generalized force: explicit wrenches on a light root body oscillate at useful gains.
  if (tc.assist.enabled) {
    for (int k = 0; k < 3; ++k) {
      kp[k] = tc.assist.kp_position;
      kd[k] = tc.assist.kd_position;
      kp[3 + k] = tc.assist.kp_rotation;
      kd[3 + k] = tc.assist.kd_rotation;
    }
  }

  // Reference sampling into qpos targets (continuous hinge3 branches via the previous target).
  // Velocities come from a grid of reference samples every fd_h seconds, v_k = (q_{k+1} - q_k) / fd_h
  // at time (k + 1/2) fd_h, interpolated linearly: one extra sample per fd_h, not per control step.
  model::Posture ref_posture, grid_posture;
  std::vector<double> q_ref(nq), v_ref(nv), a_ref(nv);
  std::vector<double> grid_q[3] = {std::vector<double>(nq), std::vector<double>(nq), std::vector<double>(nq)};
  std::vector<double> grid_v[2] = {std::vector<double>(nv), std::vector<double>(nv)};
  long grid_k = -1;  // grid_q holds samples k, k+1, k+2; grid_v holds v_k, v_{k+1}
  auto grid_sample = [&](long k, const double* hint, double* out) {
    clip.Sample(t0 + k * fd_h, &grid_posture);
    compiled.PostureToQpos(grid_posture, hint, out);
  };
  auto reference_velocity = [&](double t) {
    const long k = std::max(0L, static_cast<long>(std::floor(t / fd_h - 0.5)));
    if (grid_k < 0 || k < grid_k || k > grid_k + 1) {
      grid_sample(k, grid_k < 0 ? nullptr : grid_q[0].data(), grid_q[0].data());
      grid_sample(k + 1, grid_q[0].data(), grid_q[1].data());
      grid_sample(k + 2, grid_q[1].data(), grid_q[2].data());
      mj_differentiatePos(m, grid_v[0].data(), fd_h, grid_q[0].data(), grid_q[1].data());
      mj_differentiatePos(m, grid_v[1].data(), fd_h, grid_q[1].data(), grid_q[2].data());
      grid_k = k;
    } else if (k == grid_k + 1) {
      std::swap(grid_q[0], grid_q[1]);
      std::swap(grid_q[1], grid_q[2]);
      grid_sample(k + 2, grid_q[1].data(), grid_q[2].data());
      std::swap(grid_v[0], grid_v[1]);
      mj_differentiatePos(m, grid_v[1].data(), fd_h, grid_q[1].data(), grid_q[2].data());
      grid_k = k;
    }
    const double a = std::clamp(t / fd_h - 0.5 - grid_k, 0.0, 1.0);
    for (int i = 0; i < nv; ++i) {
      v_ref[i] = (1 - a) * grid_v[0][i] + a * grid_v[1][i];
      a_ref[i] = (grid_v[1][i] - grid_v[0][i]) / fd_h;
    }
  };
  auto sample_reference = [&](double t, bool first) {
    clip.Sample(t0 + t, &ref_posture);
    compiled.PostureToQpos(ref_posture, first ? nullptr : q_ref.data(), q_ref.data());
    reference_velocity(t);
  };

  // Initial state: first frame, velocities by finite differences.
  sample_reference(0.0, true);
  std::copy(q_ref.begin(), q_ref.end(), d->qpos);
  std::copy(v_ref.begin(), v_ref.end(), d->qvel);
  mj_forward(m, d);
  if (log) {
    log->qpos0.assign(d->qpos, d->qpos + nq);
    log->qvel0.assign(d->qvel, d->qvel + nv);
    log->control_every = control_every;
    log->ctrl.clear();
    log->root_force.clear();
  }

  // Recording.
  const double out_dt = tc.output_fps > 0 ? 1.0 / tc.output_fps : clip.motion.frame_time;
  const long n_out = static_cast<long>(std::floor(duration / out_dt + 1e-9)) + 1;
  TrackResult result;
  result.motion.frame_time = out_dt;
  result.motion.frames.reserve(n_out + start_frame);
  for (long k = 0; k * out_dt < t0 - 1e-9; ++k) {
    model::Posture p;
    clip.Sample(k * out_dt, &p);
    result.motion.frames.push_back(p);
  }
  model::SkeletonPose sim_pose, ref_pose;
  model::Posture sim_posture, ref_at_record;
  std::vector<int> measured;  // segments compared by mpjpe: the simulated ones
  for (int s = 0; s < compiled.skeleton().num_segments(); ++s) {
    if (compiled.segments()[s].body >= 0) measured.push_back(s);
  }
  double mpjpe_sum = 0, mpjpe_local_sum = 0, root_err_sum = 0;
  long frames_measured = 0;

  // Work arrays for stable PD (allocated once).
  Eigen::VectorXd perr(nv), b(nv), qdd(nv), tau(nv);
  Eigen::VectorXd tau_ff = Eigen::VectorXd::Zero(nv);
  sim::MjDataPtr ff_data(tc.feedforward ? mj_makeData(m) : nullptr);
  std::vector<mjtNum> spd_M(m->nM), spd_LD(m->nM), spd_LDiagInv(nv), spd_LDiagSqrtInv(nv);
  const double contact_penalty = tc.contact_aware ? 1e3 : 0.0;
  const bool sparse_jacobian = mj_isSparse(m);
  std::vector<double> jrow(nv, 0.0);
  std::vector<int> row_nz;
  row_nz.reserve(nv);

  // Metrics.
  bool fell = false;
  double fall_time = -1;
  double assist_impulse = 0, max_ratio = 0, max_penetration = 0;
  long saturated = 0, actuator_samples = 0;
  std::vector<long> saturated_per_actuator(nu, 0);
  std::vector<bool> is_foot(m->nbody, false);
  for (const auto& s : compiled.segments()) {
    if (s.body >= 0 && (s.role == sim::Role::kFoot || s.role == sim::Role::kToe)) is_foot[s.body] = true;
  }
  std::vector<Vector3d> prev_body_pos(m->nbody);
  for (int bdy = 0; bdy < m->nbody; ++bdy) prev_body_pos[bdy] = Vector3d(d->xpos + 3 * bdy);
  double skate_travel = 0, contact_time = 0;
  int ground_geom = mj_name2id(m, mjOBJ_GEOM, "ground");
  std::string status = "ok";
  double diverged_time = -1;
  Vector3d force_w = Vector3d::Zero();
  long steps_done = 0;
  double physics_s = 0;  // wall time inside mj_step1 and mj_step2
  long next_record = 0;

  auto record = [&](double t) {
    clip.Sample(t0 + t, &ref_at_record);
    compiled.QposToPosture(d->qpos, ref_at_record, &sim_posture);
    model::ForwardKinematics(compiled.skeleton(), sim_posture, &sim_pose);
    model::ForwardKinematics(compiled.skeleton(), ref_at_record, &ref_pose);
    const int r = compiled.sim_root();
    const Vector3d sim_root = compiled.ToWorld(sim_pose.segment_positions[r]);
    const Vector3d ref_root = compiled.ToWorld(ref_pose.segment_positions[r]);
    double e = 0, el = 0;
    for (int s : measured) {
      const Vector3d ps = compiled.ToWorld(sim_pose.segment_positions[s]);
      const Vector3d pr = compiled.ToWorld(ref_pose.segment_positions[s]);
      e += (ps - pr).norm();
      el += ((ps - sim_root) - (pr - ref_root)).norm();
    }
    e /= measured.size();
    el /= measured.size();
    const double re = (sim_root - ref_root).norm();
    mpjpe_sum += e;
    mpjpe_local_sum += el;
    root_err_sum += re;
    ++frames_measured;
    result.frame_metrics.push_back({t, e, el, re, static_cast<double>(d->ncon), fell ? 1.0 : 0.0});
    result.motion.frames.push_back(sim_posture);
  };

  for (long i = 0; i < n_steps; ++i) {
    const double t = i * dt;
    while (next_record < n_out && next_record * out_dt <= t + 0.5 * dt) {
      record(next_record * out_dt);
      ++next_record;
    }
    auto tic = std::chrono::steady_clock::now();
    mj_step1(m, d);
    physics_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - tic).count();
    if (i % control_every == 0) {
      sample_reference(t, false);
      // Reference geometry (which contacts the reference keeps, the fall test), every 8th control
      // step (75 Hz by default).
      if ((i / control_every) % 8 == 0) {
        std::copy(q_ref.begin(), q_ref.end(), ref_data->qpos);
        mj_kinematics(m, ref_data.get());
      }
      // Position error e = q (-) q_ref per DoF, in the joint's tangent space.
      for (int dof = 0; dof < nv; ++dof) {
        perr[dof] = 0;
        if (dof_qpos[dof] < 0) continue;
        if (!dof_ball[dof]) {
          perr[dof] = d->qpos[dof_qpos[dof]] - q_ref[dof_qpos[dof]];
        }
      }
      if (tc.assist.enabled) {
        const Quaterniond q(d->qpos[3], d->qpos[4], d->qpos[5], d->qpos[6]), qr(q_ref[3], q_ref[4], q_ref[5], q_ref[6]);
        const Vector3d e = -model::QuaternionToRotationVector(q.conjugate() * qr);  // local frame, as qvel[3:6]
        for (int k = 0; k < 3; ++k) {
          perr[k] = d->qpos[k] - q_ref[k];
          perr[3 + k] = e[k];
        }
      }
      for (int dof = 0; dof < nv; ++dof) {
        if (!dof_ball[dof] || dof_qpos[dof] < 0 || (dof > 0 && dof_ball[dof - 1] && dof_qpos[dof - 1] == dof_qpos[dof])) continue;
        const int a = dof_qpos[dof];
        const Quaterniond q(d->qpos[a], d->qpos[a + 1], d->qpos[a + 2], d->qpos[a + 3]);
        const Quaterniond qr(q_ref[a], q_ref[a + 1], q_ref[a + 2], q_ref[a + 3]);
        const Vector3d e = -model::QuaternionToRotationVector(q.conjugate() * qr);  // local frame
        for (int k = 0; k < 3; ++k) perr[dof + k] = e[k];
      }
      // Inverse-dynamics feedforward: the generalized forces that produce the reference's
      // acceleration in the reference state (mj_inverse), on the actuated DoFs, each clamped to
      // feedforward_max_ratio of its strength. Off by default.
      if (tc.feedforward) {
        std::copy(q_ref.begin(), q_ref.end(), ff_data->qpos);
        std::copy(v_ref.begin(), v_ref.end(), ff_data->qvel);
        for (int k = 0; k < nv; ++k) ff_data->qacc[k] = a_ref[k];
        mj_inverse(m, ff_data.get());
        for (int dof = 0; dof < nv; ++dof) {
          const double cap = tc.feedforward_max_ratio * strength[dof];
          tau_ff[dof] = strength[dof] > 0 ? std::clamp(ff_data->qfrc_inverse[dof], -cap, cap) : 0.0;
        }
      }
      if (tc.tracker == TrackerKind::kPd) {
        for (int dof = 0; dof < nv; ++dof) tau[dof] = -kp[dof] * perr[dof] - kd[dof] * (d->qvel[dof] - v_ref[dof]) + tau_ff[dof];
      } else {
        // Stable PD (Tan, Liu, Turk 2011): (M + dt Kd) qdd = -Kp (e + dt qd) - Kd (qd - qd_ref) - C + passive,
        // tau = -Kp (e + dt qd) - Kd (qd + dt qdd - qd_ref). Root rows carry gains only when assisted.
        // M + dt Kd (+ the contact penalty) keeps the sparsity of MuJoCo's tree-structured mass
        // matrix, so it is factored by mj_factorM in place of qM and the original factor restored.
        // mj_factorM and mj_solveM work on d->qM, d->qLD, d->qLDiagInv and d->qLDiagSqrtInv: point those at our own
        // buffers for the duration, so that MuJoCo's factor of M itself stays untouched.
        std::copy(d->qM, d->qM + m->nM, spd_M.data());
        mjtNum* const saved_M = d->qM;
        mjtNum* const saved_LD = d->qLD;
        mjtNum* const saved_LDiagInv = d->qLDiagInv;
        mjtNum* const saved_LDiagSqrtInv = d->qLDiagSqrtInv;
        d->qM = spd_M.data();
        d->qLD = spd_LD.data();
        d->qLDiagInv = spd_LDiagInv.data();
        d->qLDiagSqrtInv = spd_LDiagSqrtInv.data();
        double max_diag = 0;
        for (int dof = 0; dof < nv; ++dof) {
          max_diag = std::max(max_diag, d->qM[m->dof_Madr[dof]]);
          d->qM[m->dof_Madr[dof]] += dt * kd[dof];
          const double pe = perr[dof] + dt * d->qvel[dof];
          b[dof] = -kp[dof] * pe - kd[dof] * (d->qvel[dof] - v_ref[dof]) - d->qfrc_bias[dof] + d->qfrc_passive[dof] + tau_ff[dof];
        }
        // Contact-aware: contacts that the reference keeps too are taken as holding (a penalty
        // mu J^T J on the contact points' acceleration), so a stance foot is not predicted to spin
        // freely, which would cancel most of the ankle's stiffness; a foot about to swing stays
        // free to lift. J^T J of a body-ground contact lies on one chain of the tree, inside M's
        // sparsity pattern.
        if (contact_penalty > 0) {
          const double mu = contact_penalty * max_diag;
          int held_contact = -1;  // rows of one contact are consecutive
          bool held = false;
          for (int row = 0; row < d->nefc; ++row) {
            const int type = d->efc_type[row];
            if (type != mjCNSTR_CONTACT_FRICTIONLESS && type != mjCNSTR_CONTACT_PYRAMIDAL && type != mjCNSTR_CONTACT_ELLIPTIC) continue;
            const int ci = d->efc_id[row];
            if (ci != held_contact) {
              const mjContact& con = d->contact[ci];
              const int body_geom = con.geom1 == ground_geom ? con.geom2 : con.geom1;
              held_contact = ci;
              held = sim::GeomLowestPoint(m, ref_data.get(), body_geom) <= kHoldHeight;
            }
            if (!held) continue;
            // The row, dense (MuJoCo stores it sparse for larger models).
            if (sparse_jacobian) {
              for (int k : row_nz) jrow[k] = 0.0;
              row_nz.clear();
              const int adr = d->efc_J_rowadr[row];
              for (int k = 0; k < d->efc_J_rownnz[row]; ++k) {
                jrow[d->efc_J_colind[adr + k]] = d->efc_J[adr + k];
                row_nz.push_back(d->efc_J_colind[adr + k]);
              }
            } else {
              std::copy(d->efc_J + static_cast<size_t>(row) * nv, d->efc_J + static_cast<size_t>(row + 1) * nv, jrow.data());
            }
            for (int i = 0; i < nv; ++i) {
              if (jrow[i] == 0.0) continue;
              int adr = m->dof_Madr[i];
              for (int j = i; j >= 0; j = m->dof_parentid[j], ++adr) d->qM[adr] += mu * jrow[i] * jrow[j];
            }
          }
        }
        mj_factorM(m, d);
        mj_solveM(m, d, qdd.data(), b.data(), 1);
        d->qM = saved_M;
        d->qLD = saved_LD;
        d->qLDiagInv = saved_LDiagInv;
        d->qLDiagSqrtInv = saved_LDiagSqrtInv;
        for (int dof = 0; dof < nv; ++dof) {
          tau[dof] = -kp[dof] * (perr[dof] + dt * d->qvel[dof]) - kd[dof] * (d->qvel[dof] + dt * qdd[dof] - v_ref[dof]) + tau_ff[dof];
        }
      }
      for (int a = 0; a < nu; ++a) {
        const int dof = act_dof[a];
        const double s = strength[dof];
        const double want = tau[dof];
        const double applied = std::clamp(want, -s, s);
        if (std::abs(want) > s) {
          ++saturated;
          ++saturated_per_actuator[a];
        }
        ++actuator_samples;
        max_ratio = std::max(max_ratio, std::abs(applied) / s);
        d->ctrl[a] = applied;
      }
      // Root assistance: the PD's generalized force on the free joint, force and torque capped.
      if (tc.assist.enabled) {
        force_w = ClampNorm(Vector3d(tau[0], tau[1], tau[2]), tc.assist.max_force);
        const Vector3d torque_local = ClampNorm(Vector3d(tau[3], tau[4], tau[5]), tc.assist.max_torque);
        for (int k = 0; k < 3; ++k) {
          d->qfrc_applied[k] = force_w[k];
          d->qfrc_applied[3 + k] = torque_local[k];
        }
      }
      if (log) {
        log->ctrl.insert(log->ctrl.end(), d->ctrl, d->ctrl + nu);
        log->root_force.insert(log->root_force.end(), d->qfrc_applied, d->qfrc_applied + 6);
      }
      const Vector3d p(d->qpos[0], d->qpos[1], d->qpos[2]), pr(q_ref[0], q_ref[1], q_ref[2]);
      if (!fell && (p - pr).norm() > tc.fall_root_drift) {
        fell = true;
        fall_time = t;
      }
    }
    tic = std::chrono::steady_clock::now();
    mj_step2(m, d);
    physics_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - tic).count();
    ++steps_done;
    if (tc.assist.enabled) assist_impulse += force_w.norm() * dt;

    // Divergence: a MuJoCo state warning (bad qpos/qvel/qacc: MuJoCo resets the state and goes
    // on), a non-finite state or an absurd velocity.
    bool bad = d->warning[mjWARN_BADQPOS].number > 0 || d->warning[mjWARN_BADQVEL].number > 0 || d->warning[mjWARN_BADQACC].number > 0;
    for (int k = 0; k < nv && !bad; ++k) bad = !std::isfinite(d->qvel[k]) || std::abs(d->qvel[k]) > 1e4;
    for (int k = 0; k < nq && !bad; ++k) bad = !std::isfinite(d->qpos[k]);
    if (bad) {
      status = "diverged";
      diverged_time = d->time;
      break;
    }
    // Contacts with the ground: falls, penetration, foot skate.
    for (int ci = 0; ci < d->ncon; ++ci) {
      const mjContact& con = d->contact[ci];
      int other = -1;
      if (con.geom1 == ground_geom) other = con.geom2;
      else if (con.geom2 == ground_geom) other = con.geom1;
      if (other < 0) continue;
      max_penetration = std::max(max_penetration, -con.dist);
      const int body = m->geom_bodyid[other];
      if (!fell && sim::GeomLowestPoint(m, ref_data.get(), other) > tc.fall_contact_height) {
        fell = true;
        fall_time = d->time;
      }
      if (is_foot[body]) {
        const Vector3d pos(d->xpos + 3 * body);
        skate_travel += (pos - prev_body_pos[body]).head<2>().norm();
        contact_time += dt;
      }
    }
    for (int bdy = 0; bdy < m->nbody; ++bdy) prev_body_pos[bdy] = Vector3d(d->xpos + 3 * bdy);
    if (fell && tc.stop_on_fall) break;
    if (progress && i % 600 == 0) progress(d->time, duration);
  }
  if (status == "ok") {
    const double t_end = steps_done * dt;
    while (next_record < n_out && next_record * out_dt <= t_end + 0.5 * dt) {
      record(next_record * out_dt);
      ++next_record;
    }
  }
  if (progress) progress(duration, duration);

  if (log) {
    log->steps = steps_done;
    log->qpos_end.assign(d->qpos, d->qpos + nq);
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  const double simulated = steps_done * dt;
  nlohmann::ordered_json& r = result.report;
  r["input"] = clip.source;
  r["status"] = status;
  r["diverged_time_s"] = diverged_time >= 0 ? nlohmann::ordered_json(diverged_time) : nlohmann::ordered_json(nullptr);
  r["frames"] = result.motion.num_frames();
  r["duration_s"] = duration;
  r["start_frame"] = start_frame;
  r["simulated_s"] = simulated;
  r["success"] = !fell && status == "ok" && next_record == n_out;
  r["fell"] = fell;
  r["fall_time_s"] = fell ? nlohmann::ordered_json(fall_time) : nlohmann::ordered_json(nullptr);
  r["mpjpe_m"] = frames_measured ? mpjpe_sum / frames_measured : 0.0;
  r["mpjpe_local_m"] = frames_measured ? mpjpe_local_sum / frames_measured : 0.0;
  r["root_pos_error_m"] = frames_measured ? root_err_sum / frames_measured : 0.0;
  r["max_torque_ratio"] = max_ratio;
  r["torque_saturation_fraction"] = actuator_samples ? static_cast<double>(saturated) / actuator_samples : 0.0;
  r["assist_impulse_Ns"] = assist_impulse;
  {
    // The actuators most often at their strength limit (name: fraction of control steps).
    std::vector<int> order(nu);
    for (int a = 0; a < nu; ++a) order[a] = a;
    std::stable_sort(order.begin(), order.end(), [&](int x, int y) { return saturated_per_actuator[x] > saturated_per_actuator[y]; });
    nlohmann::ordered_json top = nlohmann::ordered_json::object();
    const long control_steps = nu > 0 ? actuator_samples / nu : 0;
    for (int k = 0; k < std::min(nu, 5); ++k) {
      if (saturated_per_actuator[order[k]] == 0 || control_steps == 0) break;
      top[mj_id2name(m, mjOBJ_ACTUATOR, order[k])] = static_cast<double>(saturated_per_actuator[order[k]]) / control_steps;
    }
    r["most_saturated"] = top;
  }
  r["foot_skate_m"] = contact_time > 0 ? skate_travel / contact_time : 0.0;
  r["ground_penetration_m"] = max_penetration;
  r["ground_shift_m"] = compiled.ground_shift();
  r["tracker"] = tc.tracker == TrackerKind::kPd ? "pd" : "spd";
  r["sim_steps"] = steps_done;
  r["control_dt_s"] = control_dt;
  r["body_mass_kg"] = compiled.total_mass();
  r["actuators"] = nu;
  r["wall_s"] = wall;
  r["compile_s"] = compile_s;
  r["loop_s"] = wall - compile_s;
  r["physics_s"] = physics_s;
  r["realtime_factor"] = wall > 0 ? simulated / wall : 0.0;
  r["config"] = YamlToJson(config);
  r["config_hash"] = ConfigHash(config);
  r["seed"] = tc.seed;
  r["charsim_version"] = kVersion;
  r["mujoco_version"] = mj_versionString();
  return result;
}

}  // namespace charsim::control

#include "control/sampling.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <atomic>
#include <functional>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <optional>
#include <random>
#include <thread>

namespace charsim::control::internal {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kFallPenalty = 1e3;  // per scored step left in the rollout when it falls

// A counter-based seed: the same (seed, window, attempt, iteration, sample) always gives the same
// stream, whichever thread draws it (splitmix64 over the packed coordinates).
uint64_t Mix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}
uint64_t StreamSeed(uint64_t seed, long window, int attempt, int iteration, int sample) {
  uint64_t h = Mix(seed);
  for (uint64_t v : {static_cast<uint64_t>(window), static_cast<uint64_t>(attempt), static_cast<uint64_t>(iteration), static_cast<uint64_t>(sample)}) {
    h = Mix(h ^ v);
  }
  return h;
}

// Standard normal deviates from a 64-bit stream by Box-Muller, written out so that the numbers do
// not depend on the standard library's distribution implementation.
class Normal {
 public:
  explicit Normal(uint64_t seed) : state_(seed) {}
  double operator()() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = (static_cast<double>(Next() >> 11) + 0.5) * (1.0 / 9007199254740992.0);
    const double u2 = static_cast<double>(Next() >> 11) * (1.0 / 9007199254740992.0);
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2 * M_PI * u2);
    has_spare_ = true;
    return r * std::cos(2 * M_PI * u2);
  }

 private:
  uint64_t Next() { return Mix(state_++); }
  uint64_t state_;
  bool has_spare_ = false;
  double spare_ = 0;
};

// Runs f(0) .. f(threads - 1), each on a thread of its own (on this one for a single thread).
void RunOnThreads(int threads, const std::function<void(int)>& f) {
  if (threads == 1) {
    f(0);
    return;
  }
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(f, t);
  for (auto& th : pool) th.join();
}

// What one worker needs: its own mjData and controller (scratch buffers).
struct Worker {
  sim::MjDataPtr data;
  std::unique_ptr<Controller> controller, controller_id;  // the base law; the id law (mixed base)
  Controller* active = nullptr;                          // the law of the current rollout
  std::vector<double> correction;
  Vector3d prev_com = Vector3d::Zero(), prev_ref_com = Vector3d::Zero();
  bool have_prev = false;  // prev_com holds the last scored step (a rollout continues from it)
};

// How a rollout is scored beyond its span.
struct RolloutScoring {
  long penalty_end = 0;  // a fall's penalty counts the scored steps left to here (0: the rollout's end)
  bool id_law = false;   // mixed base: run the id law
  double cost0 = 0;      // the cost so far (a rollout continued): the sum goes on from it
  // The rollout stops as soon as its cost (a sum of non-negative terms, so it only grows)
  // exceeds this: it returns infinity and sets *pruned.
  double prune_above = std::numeric_limits<double>::infinity();
  bool* pruned = nullptr;
  // The largest pose error (LocalError) over the scored steps before this control step, into
  // *local_error (when set).
  long local_end = 0;
  double* local_error = nullptr;
  // Every body's world distance from the reference's (BodyError, the mpjpe's measure) summed over
  // the scored-interval steps, scored or not, into *world_error (when set), counted in *world_count.
  double* world_error = nullptr;
  long* world_count = nullptr;
};

struct Search {
  const sim::CompiledModel& compiled;
  const mjModel* m;
  const TrackConfig& tc;
  const SamplingConfig& sc;
  long n_steps;         // physics steps of the clip
  int control_every;
  long n_control;       // control steps of the clip
  long window_steps, lookahead_steps;
  std::vector<RefStep> refs;  // per control step, the clip and the look-ahead past its end
  std::vector<int> dofs;      // corrected DoFs
  std::vector<double> sigma;  // per corrected DoF
  std::vector<int> effector_bodies, foot_geoms, foot_bodies;
  double total_mass = 1;
  // The spread of the first window's moves of the start's root velocity (m/s; 0: none).
  double start_sigma = 0;

  // Whether the reference is in flight at `ref` (control.sampling.escalate_flight): no foot geom
  // within kHoldHeight of the ground, and its centre of mass falling at kFlightAccel of gravity or
  // more (a walk's frames whose hovering feet are all above kHoldHeight do not fall).
  bool InFlight(const RefStep& ref) const {
    for (int g : foot_geoms) {
      if (ReferenceStands(ref, g, BalanceConfig::Stance::kHeight)) return false;
    }
    return !foot_geoms.empty() && ReferenceFallsFreely(ref, m->opt.gravity[2]);
  }

  // Rolls `d` forward over control steps [k_begin, k_end) (physics steps stop at n_steps for the
  // committed part), ramping the correction from `prev` to `next` over the window that starts at
  // `window_start` and holding `next` after it. Returns the cost; sets *fell.
  // A fall's penalty counts the scored steps left to `penalty_end` (the horizon; 0: k_end).
  double Rollout(Worker& w, long window_start, long k_begin, long k_end, long phys_end, const std::vector<double>& prev,
                 const std::vector<double>& next, bool score, bool* fell, long* steps, const RolloutScoring& scoring = {}) const {
    const long penalty_end = scoring.penalty_end > 0 ? scoring.penalty_end : k_end;
    const double prune_above = scoring.prune_above;
    w.active = scoring.id_law && w.controller_id ? w.controller_id.get() : w.controller.get();
    mjData* d = w.data.get();
    Controller& ctl = *w.active;
    const int dims = static_cast<int>(dofs.size());
    double cost = scoring.cost0;
    *fell = false;
    const long i_begin = k_begin * control_every;
    const long i_end = std::min(k_end * control_every, phys_end);
    for (long i = i_begin; i < i_end; ++i) {
      mj_step1(m, d);
      if (i % control_every == 0) {
        const long k = i / control_every;
        const RefStep& ref = refs[std::min<long>(k, static_cast<long>(refs.size()) - 1)];
        const double frac = std::min(1.0, static_cast<double>(k - window_start + 1) / window_steps);
        for (int j = 0; j < dims; ++j) w.correction[j] = RampCorrection(prev[j], next[j], frac);
        ctl.Apply(d, ref, w.correction.data(), nullptr);
        if (scoring.world_error && k % kGeometryEvery == 0) {
          *scoring.world_error += BodyError(d, ref, true, false);
          ++*scoring.world_count;
        }
        if (score) {
          // The fall test at every step (as Track's), the cost every kGeometryEvery-th: a touch
          // shorter than the scoring interval went unseen and the committed motion fell.
          *fell = RootDrifted(d, ref, tc.fall_root_drift) || TouchesGroundWhileReferenceHigh(m, d, ref, tc.fall_contact_height);
          if (*fell) {
            cost += kFallPenalty * (1.0 + static_cast<double>(penalty_end - k) / kGeometryEvery);
            mj_step2(m, d);
            *steps += i - i_begin + 1;
            return cost;
          }
          if (k % kGeometryEvery == 0) {
            if (scoring.local_error && k < scoring.local_end) *scoring.local_error = std::max(*scoring.local_error, LocalError(d, ref));
            cost += StepCost(w, ref, w.have_prev);
            w.have_prev = true;
            if (cost > prune_above) {
              *scoring.pruned = true;
              mj_step2(m, d);
              *steps += i - i_begin + 1;
              return std::numeric_limits<double>::infinity();
            }
          }
        }
      }
      mj_step2(m, d);
      if (score && (d->warning[mjWARN_BADQACC].number > 0 || !std::isfinite(d->qvel[0]))) {
        *fell = true;
        *steps += i - i_begin + 1;
        return cost + kFallPenalty * (1.0 + static_cast<double>(penalty_end * control_every - i) / (kGeometryEvery * control_every));
      }
    }
    *steps += i_end - i_begin;
    return cost;
  }

  // The pose's error: the mean distance of the bodies from where the reference has them relative
  // to the root (world axes: a turned root counts).
  // With `squared`, the mean squared distance (weights.local).
  double LocalError(const mjData* d, const RefStep& ref, bool squared = false) const { return BodyError(d, ref, false, squared); }
  // The bodies' mean distance (squared: mean squared distance) from the reference's: relative to
  // the root, the root left out (LocalError), or with `world` in the world, every body counted.
  double BodyError(const mjData* d, const RefStep& ref, bool world, bool squared) const {
    const int root = m->jnt_bodyid[0];
    const Vector3d p0 = world ? Vector3d::Zero() : Vector3d(d->xpos + 3 * root);
    const Vector3d r0 = world ? Vector3d::Zero() : Vector3d(ref.body_pos.data() + 3 * root);
    double sum = 0;
    int n = 0;
    for (int b = 1; b < m->nbody; ++b) {
      if ((b == root && !world) || sim::IsWorldBody(m, b)) continue;
      const Vector3d e = (Vector3d(d->xpos + 3 * b) - p0) - (Vector3d(ref.body_pos.data() + 3 * b) - r0);
      sum += squared ? e.squaredNorm() : e.norm();
      ++n;
    }
    return n > 0 ? sum / n : 0.0;
  }

  // The cost of the state in w.data (after mj_step1 and the controller) against `ref`.
  double StepCost(Worker& w, const RefStep& ref, bool have_prev) const {
    const mjData* d = w.data.get();
    const Eigen::VectorXd& perr = w.active->position_error();
    const int nu = compiled.num_joint_actuators();  // the joints' motors (after them: the grips)
    double pose = 0;
    for (int a = 0; a < nu; ++a) {
      const int dof = w.active->actuator_dof()[a];
      pose += perr[dof] * perr[dof];
    }
    // The error of the corrected DoFs against the reference itself, not the moved target.
    for (size_t j = 0; j < dofs.size(); ++j) {
      if (m->dof_jntid[dofs[j]] == 0 && m->jnt_type[0] == mjJNT_FREE) continue;  // the root: scored below
      const double raw = perr[dofs[j]] + w.correction[j];
      pose += raw * raw - perr[dofs[j]] * perr[dofs[j]];
    }
    pose /= std::max(1, nu);
    const Vector3d root(d->qpos), ref_root(ref.q.data());
    const double root_err = (root - ref_root).squaredNorm();
    const Quaterniond q(d->qpos[3], d->qpos[4], d->qpos[5], d->qpos[6]), qr(ref.q[3], ref.q[4], ref.q[5], ref.q[6]);
    const double rot = q.angularDistance(qr);
    const Vector3d com(d->subtree_com);
    const double com_err = (com - ref.com).squaredNorm();
    double com_vel = 0;
    const double h = kGeometryEvery * control_every * m->opt.timestep;
    if (have_prev) com_vel = ((com - w.prev_com) / h - (ref.com - w.prev_ref_com) / h).squaredNorm();
    w.prev_com = com;
    w.prev_ref_com = ref.com;
    double ee = 0;
    for (int b : effector_bodies) ee += (Vector3d(d->xpos + 3 * b) - Vector3d(ref.body_pos.data() + 3 * b)).squaredNorm();
    if (!effector_bodies.empty()) ee /= effector_bodies.size();
    double contact = 0;
    for (int g : foot_geoms) {
      bool touching = false;
      for (int c = 0; c < d->ncon && !touching; ++c) touching = d->contact[c].geom1 == g || d->contact[c].geom2 == g;
      const bool held = ReferenceStands(ref, g, sc.contact_stance);
      contact += touching != held ? 1.0 : 0.0;
    }
    if (!foot_geoms.empty()) contact /= foot_geoms.size();
    double effort = 0;
    for (int a = 0; a < nu; ++a) {
      const double s = w.active->strength()[w.active->actuator_dof()[a]];
      effort += s > 0 ? (d->ctrl[a] / s) * (d->ctrl[a] / s) : 0.0;
    }
    effort /= std::max(1, nu);
    const double local = sc.w_local > 0 ? LocalError(d, ref, true) : 0.0;
    double foot_rot = 0;
    if (sc.w_foot_rotation > 0) {
      for (int b : foot_bodies) {
        const Quaterniond qs(d->xquat[4 * b], d->xquat[4 * b + 1], d->xquat[4 * b + 2], d->xquat[4 * b + 3]);
        const Quaterniond qf(ref.body_quat[4 * b], ref.body_quat[4 * b + 1], ref.body_quat[4 * b + 2], ref.body_quat[4 * b + 3]);
        const double angle = qs.angularDistance(qf);
        foot_rot += angle * angle;
      }
      if (!foot_bodies.empty()) foot_rot /= foot_bodies.size();
    }
    // Every body's world position against the reference's (the mpjpe's own measure, squared).
    const double body = sc.w_body > 0 ? BodyError(d, ref, true, true) : 0.0;
    double corr = 0;
    for (double c : w.correction) corr += c * c;
    if (!w.correction.empty()) corr /= w.correction.size();
    return sc.w_correction * corr + sc.w_pose * pose + sc.w_root * root_err + sc.w_root_rotation * rot * rot + sc.w_com * com_err + sc.w_com_velocity * com_vel +
           sc.w_end_effector * ee + sc.w_contact * contact + sc.w_effort * effort + sc.w_local * local +
           sc.w_foot_rotation * foot_rot + sc.w_body * body;
  }
};

}  // namespace

namespace {

// One whole search of the clip set up in `s` (the reference, the corrected DoFs; `initial` is its
// first step, the initial state's) with the seed `seed` and `s`'s workers: the restart-th of
// `restarts` (from 0; for the progress line).
SamplingOutcome SearchOnce(const Search& s, const RefStep& initial, std::vector<Worker>& workers, const SearchHooks& hooks, uint64_t seed,
                           int restart, int restarts) {
  const auto wall_start = std::chrono::steady_clock::now();
  const mjModel* m = s.m;
  const SamplingConfig& sc = s.sc;
  const double control_dt = s.control_every * m->opt.timestep;
  const long n_steps = s.n_steps;
  const int dims = static_cast<int>(s.dofs.size());
  const int threads = static_cast<int>(workers.size());

  SamplingOutcome out;
  out.plan.window_steps = s.window_steps;
  out.plan.dims = dims;
  out.plan_dofs = s.dofs;
  out.samples_per_window = sc.samples * sc.iterations;
  const long n_windows = (s.n_control + s.window_steps - 1) / s.window_steps;

  // The search's tree, a layer per window boundary: layers[w] holds the survivors before window
  // w (layers[0]: the initial state), at most `survivors` of them, best first. A survivor keeps
  // the state it reached while its start state may still be backtracked to.
  struct Node {
    long parent = -1;          // its start: an index into the previous layer
    std::vector<double> knot;  // the correction its window ramped to (the next window's `prev`)
    char law = 0;              // mixed base: 1 when it ran the id law
    double cost = 0;           // its sample's cost (window and look-ahead)
    bool failed = false;       // its sample fell (committed only when nothing else was left)
    double local = 0;          // its sample's largest pose error within the window (escalate_pose)
    double world_error = 0;    // the committed line's BodyError (world) summed up to its window's end
    long world_count = 0;      // and its steps
    std::array<double, 3> start_offset{};  // the first window's: its start's root velocity moved by this
    std::optional<SimState> state;
  };
  std::vector<std::vector<Node>> layers(1, std::vector<Node>(1));
  // control.sampling.sigma_start_velocity: the first window's samples carry three more values,
  // the start's root linear velocity moved (world), drawn and refined as the corrections are.
  const bool move_start = s.start_sigma > 0;
  {
    sim::MjDataPtr d0(mj_makeData(m));
    InitialState(m, initial, d0.get());
    layers[0][0].knot.assign(dims, 0.0);
    layers[0][0].state.emplace();
    layers[0][0].state->Save(m, d0.get());
  }
  std::vector<int> attempts(n_windows, 0);
  // Of those, the searches again after every sample fell (lost poses' do not widen the spread).
  std::vector<int> fall_attempts(n_windows, 0);
  // A long clip has more landings to get wrong: its budget grows with its length (CMU 01_01's
  // 23 s of jumps and turns complete with 125 backtracks, and fall at 10.5 s with 40).
  auto budget = [&](int at_least, double per_second) {
    return std::max(at_least, static_cast<int>(std::lround(per_second * s.n_control * control_dt)));
  };
  out.backtrack_budget = budget(sc.max_backtracks, sc.backtracks_per_second);
  // The lost poses' budget grows the same way: CMU 01_01 spent its 40 by 10.5 s, and the sim then
  // jumped 0.2 m short at 10.5-11 s (the clip cut to start at 9.5 s tracks that jump at 0.04 m).
  out.lost_backtrack_budget = budget(sc.max_lost_backtracks, sc.lost_backtracks_per_second);
  int backtracks_left = out.backtrack_budget, lost_left = out.lost_backtrack_budget;
  const int survivors = std::max(1, sc.survivors);

  struct Candidate {
    std::vector<double> c;
    double cost = 0;
    bool fell = false;
    bool id = false;  // mixed base: this sample runs the id law
    int node = 0;     // the survivor it starts from
    double local = 0;  // the largest pose error (LocalError) within the window
    // Screening: the state at the window's end and the scoring's memory, to continue from.
    SimState mid;
    Vector3d prev_com, prev_ref_com;
    bool have_prev = false;
  };
  std::vector<Candidate> cand;
  std::vector<long> pruned_count(threads, 0);
  // The farthest a backtrack backs up (its third from one window): states kept that far back.
  const long reach = static_cast<long>(sc.backtrack_windows) * sc.backtrack_farther * sc.backtrack_farther;
  long w = 0;
  while (w < n_windows) {
    ++out.window_searches;
    const long k0 = w * s.window_steps;
    const long k_commit = std::min(k0 + s.window_steps, s.n_control);
    // The look-ahead ends with the clip: past its end there is no reference to follow (a held
    // last frame of a run or a jump would count the landing foot as a fall).
    const long k_end = std::min(k0 + s.window_steps + s.lookahead_steps, s.n_control);
    const std::vector<Node>& nodes = layers[w];
    const int n_nodes = static_cast<int>(nodes.size());
    // A backed-up window searches again with more samples (and a wider spread, below).
    const int tries = std::min(attempts[w], 3);
    // A window whose best start state was reached with the pose off (escalate_pose), or whose
    // reference is in flight over the window or its look-ahead (escalate_flight), searches with
    // more samples: effort goes where tracking is hard (a walk seldom passes the first; the five
    // walks measured never the second).
    bool hard = sc.escalate_pose > 0 && nodes[0].local > sc.escalate_pose;
    for (long k = k0; sc.escalate_flight && k < k_end && !hard; ++k) hard = s.InFlight(s.refs[k]);
    out.escalated_searches += hard ? 1 : 0;
    const int samples = sc.samples * static_cast<int>(std::lround(std::pow(sc.backtrack_samples, tries))) * (hard ? sc.escalate_samples : 1);
    // Each survivor gets an equal share of the samples and its own cross-entropy search.
    const int per = std::max(1, samples / n_nodes);
    const int total = per * n_nodes;
    // Screening (screen < 1): every sample is rolled out over the window; only the best `keep`
    // of each survivor's continue through the look-ahead, the rest leave the race.
    // Elites: the same fraction of each survivor's share as of all samples.
    const int ne = std::max(1, std::min(per, static_cast<int>(std::lround(static_cast<double>(sc.elites) * per / samples))));
    const int keep = sc.screen >= 1.0 || s.lookahead_steps == 0 ? per : std::min(per, std::max(ne, static_cast<int>(std::ceil(sc.screen * per))));
    // Backed up after every sample fell, a window searches wider: its spread (and the clamp of its
    // corrections) grows by backtrack_spread per such attempt, at most 3 times (an earlier window
    // may be backed over more often: a later window's backtracks reach it too). Backed up for a
    // lost pose, it only draws more samples: a wider spread there took corrections no body makes
    // (mass_run's stance foot turned 100 degrees about the leg).
    const double boost = std::pow(sc.backtrack_spread, std::min(fall_attempts[w], 3));
    // The sampled values: the corrections, and in the first window the start's velocity moved.
    std::vector<double> sigma = s.sigma;
    if (w == 0 && move_start) sigma.insert(sigma.end(), 3, s.start_sigma);
    const int n_values = static_cast<int>(sigma.size());
    std::vector<std::vector<double>> mean(n_nodes), sd(n_nodes, std::vector<double>(n_values));
    for (int n = 0; n < n_nodes; ++n) {
      mean[n] = nodes[n].knot;
      mean[n].resize(n_values, 0.0);
      for (int j = 0; j < n_values; ++j) sd[n][j] = sigma[j] * boost;
    }
    // Loads a sample's start: its survivor's state, in the first window with the velocity moved.
    auto load_start = [&](const Node& node, const std::vector<double>& c, mjData* d) {
      node.state->Load(m, d);
      if (n_values > dims) OffsetStartVelocity(m, c.data() + dims, d);
    };
    cand.resize(total);
    std::vector<Candidate> pool;  // every sample of every iteration, in order (without states)
    pool.reserve(static_cast<size_t>(total) * sc.iterations);
    for (int it = 0; it < sc.iterations; ++it) {
      for (int j = 0; j < total; ++j) {
        const int n = j / per, local = j % per;
        Normal normal(StreamSeed(seed, w, attempts[w], it, j));
        cand[j].c.resize(n_values);
        cand[j].node = n;
        cand[j].id = sc.base_mixed ? local % 2 == 0 : sc.base_id;
        for (int q = 0; q < n_values; ++q) {
          const double limit = 3 * sigma[q] * boost;
          // The first iteration's first two samples: the previous choice held, and halved.
          double value = 0;
          if (it == 0 && local == 0) value = mean[n][q];
          else if (it == 0 && local == 1) value = 0.5 * mean[n][q];
          else value = mean[n][q] + (cand[j].id && sc.base_mixed ? sc.id_spread : 1.0) * sd[n][q] * normal();
          cand[j].c[q] = std::clamp(value, -limit, limit);
        }
      }
      // Rollouts in parallel: each worker takes the next sample not yet taken (cores of unequal
      // speed and samples that fall early would leave a fixed split idle); every result lands in
      // its sample's own slot and depends on nothing of the worker's (each rollout loads its
      // start state), so which worker ran a sample does not change a bit.
      std::vector<long> steps(threads, 0);
      // Screening (screen < 1): every sample is rolled out over the window, and only the best
      // `keep` of each survivor's by that cost roll on through the look-ahead. Otherwise each
      // sample is rolled out whole, with pruning (exact: the same choices as without): the
      // first `ne` samples of each survivor go first; then the rest, each stopped as soon as its
      // running cost (a sum of non-negative terms) passes both the ne-th best cost of its
      // survivor's first ones and the `survivors`-th best of all first ones that did not fall.
      // Such a sample can be neither an elite nor a next survivor, and ranks after them whatever
      // its cost. The thresholds come from a fixed set of samples, so what is pruned does not
      // depend on the threads.
      const long k_window = std::min(k0 + s.window_steps, k_end);
      const bool screening = keep < per && k_window < k_end;
      // Rolls the samples in `list` in parallel from their survivor's state (from_start; to the
      // window's end when screening), or on from the window's end.
      auto roll = [&](const std::vector<int>& list, bool from_start, const std::vector<double>& prune_above) {
        std::atomic<size_t> next_sample{0};
        RunOnThreads(threads, [&](int t) {
          for (size_t g = next_sample++; g < list.size(); g = next_sample++) {
            const int j = list[g];
            Worker& wk = workers[t];
            const Node& node = nodes[cand[j].node];
            RolloutScoring scoring;
            scoring.penalty_end = k_end;
            scoring.id_law = cand[j].id;
            bool pruned = false;
            if (!prune_above.empty()) {
              scoring.prune_above = prune_above[cand[j].node];
              scoring.pruned = &pruned;
            }
            if (sc.lost_pose > 0 || sc.escalate_pose > 0) {  // measured only where it is used
              scoring.local_end = k_commit;
              scoring.local_error = &cand[j].local;
            }
            if (from_start) {
              cand[j].local = 0;
              load_start(node, cand[j].c, wk.data.get());
              wk.have_prev = false;
            } else {
              cand[j].mid.Load(m, wk.data.get());
              wk.prev_com = cand[j].prev_com;
              wk.prev_ref_com = cand[j].prev_ref_com;
              wk.have_prev = cand[j].have_prev;
              scoring.cost0 = cand[j].cost;
            }
            cand[j].cost = s.Rollout(wk, k0, from_start ? k0 : k_window, from_start && screening ? k_window : k_end, std::numeric_limits<long>::max(),
                                     node.knot, cand[j].c, true, &cand[j].fell, &steps[t], scoring);
            if (pruned) ++pruned_count[t];
            if (from_start && screening && !cand[j].fell) {
              cand[j].mid.Save(m, wk.data.get());
              cand[j].prev_com = wk.prev_com;
              cand[j].prev_ref_com = wk.prev_ref_com;
              cand[j].have_prev = wk.have_prev;
            }
          }
        });
      };
      // A survivor's samples by cost (ties by sample index: a fixed order).
      auto node_order = [&](int n) {
        std::vector<int> order(per);
        std::iota(order.begin(), order.end(), n * per);
        std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return cand[a].cost < cand[b].cost; });
        return order;
      };
      if (screening) {
        std::vector<int> all(total), go;
        std::iota(all.begin(), all.end(), 0);
        roll(all, true, {});
        for (int n = 0; n < n_nodes; ++n) {
          const std::vector<int> order = node_order(n);
          for (int r = 0; r < per; ++r) {
            const int j = order[r];
            if (r >= keep) cand[j].cost = std::numeric_limits<double>::infinity();
            else if (!cand[j].fell) go.push_back(j);
          }
        }
        roll(go, false, {});
      } else {
        std::vector<int> first, rest;
        for (int j = 0; j < total; ++j) (j % per < ne || !sc.prune ? first : rest).push_back(j);
        roll(first, true, {});
        if (!rest.empty()) {
          auto nth_best = [](std::vector<double> v, int n) {
            if (static_cast<int>(v.size()) < n) return std::numeric_limits<double>::infinity();
            std::nth_element(v.begin(), v.begin() + (n - 1), v.end());
            return v[n - 1];
          };
          std::vector<double> costs;
          std::vector<std::vector<double>> own(n_nodes);
          for (int j : first) {
            if (cand[j].fell) continue;
            costs.push_back(cand[j].cost);
            own[cand[j].node].push_back(cand[j].cost);
          }
          const double global = nth_best(costs, survivors);
          std::vector<double> prune_above(n_nodes);
          for (int n = 0; n < n_nodes; ++n) prune_above[n] = std::max(global, nth_best(own[n], ne));
          roll(rest, true, prune_above);
        }
      }
      for (long n : steps) out.rollout_steps += n;
      for (long& n : pruned_count) {
        out.pruned_rollouts += n;
        n = 0;
      }
      for (const Candidate& c : cand) {
        pool.emplace_back();
        Candidate& p = pool.back();
        p.c = c.c;
        p.cost = c.cost;
        p.fell = c.fell;
        p.id = c.id;
        p.node = c.node;
        p.local = c.local;
      }
      // Per survivor, the elites' mean and spread seed the next iteration (fixed-order
      // reduction: by cost, ties by sample index).
      for (int n = 0; n < n_nodes; ++n) {
        const std::vector<int> order = node_order(n);
        for (int q = 0; q < n_values; ++q) {
          double mu = 0, var = 0;
          for (int e = 0; e < ne; ++e) mu += cand[order[e]].c[q];
          mu /= ne;
          for (int e = 0; e < ne; ++e) var += (cand[order[e]].c[q] - mu) * (cand[order[e]].c[q] - mu);
          mean[n][q] = mu;
          sd[n][q] = std::max(0.3 * sigma[q], std::sqrt(var / ne));
        }
      }
    }
    // The samples by cost (ties: earlier iteration, lower index).
    std::vector<int> ranked(pool.size());
    std::iota(ranked.begin(), ranked.end(), 0);
    std::stable_sort(ranked.begin(), ranked.end(), [&](int a, int b) { return pool[a].cost < pool[b].cost; });
    const bool all_fell = pool[ranked[0]].fell;
    // Every sample fell: back up a few windows (as far as kept start states reach) and search
    // them again with wider sampling.
    // The first backtrack from a window backs up backtrack_windows, each further one from it
    // backtrack_farther times as far (a landing is decided at its take-off, earlier).
    long back = sc.backtrack_windows;
    for (int a = 0; a < std::min(attempts[w], 2); ++a) back *= sc.backtrack_farther;
    back = std::min(back, w);
    while (back > 0 && !layers[w - back][0].state) --back;
    // Or the best sample lost the pose (a knee twisted, a foot turned over) without falling yet:
    // a body that far off seldom finds its way back.
    const bool lost = sc.lost_pose > 0 && !all_fell && pool[ranked[0]].local > sc.lost_pose;
    // Falls and lost poses have a budget each: a clip that keeps losing its pose (a run the body
    // cannot follow) must not spend the backtracks its falls need. The lost poses' grows with the
    // clip's length as the falls' does.
    int& left = lost ? lost_left : backtracks_left;
    if ((all_fell || lost) && left > 0 && back > 0 && attempts[w] < 3) {
      if (lost) ++out.lost_backtracks;
      --left;
      ++out.backtracks;
      for (long b = w - back; b <= w; ++b) {
        ++attempts[b];
        if (!lost) ++fall_attempts[b];
      }
      w -= back;
      layers.resize(w + 1);
      continue;
    }
    // The next survivors: the best samples that did not fall (the best one if all did).
    std::vector<int> chosen;
    for (int r : ranked) {
      if (static_cast<int>(chosen.size()) == survivors) break;
      if (!pool[r].fell) chosen.push_back(r);
    }
    if (chosen.empty()) chosen.push_back(ranked[0]);
    // Commit: each survivor's window again with its correction, to its state at the window's
    // end (the same bits as the rollout's first part).
    std::vector<Node> next(chosen.size());
    std::vector<long> commit_steps(threads, 0);
    std::atomic<size_t> next_commit{0};
    RunOnThreads(threads, [&](int t) {
      for (size_t i = next_commit++; i < chosen.size(); i = next_commit++) {
        const Candidate& c = pool[chosen[i]];
        Worker& wk = workers[t];
        load_start(nodes[c.node], c.c, wk.data.get());
        bool fell_commit = false;
        wk.have_prev = false;
        Node& nd = next[i];
        nd.world_error = nodes[c.node].world_error;
        nd.world_count = nodes[c.node].world_count;
        RolloutScoring scoring;
        scoring.id_law = c.id;
        scoring.world_error = &nd.world_error;
        scoring.world_count = &nd.world_count;
        s.Rollout(wk, k0, k0, k_commit, n_steps, nodes[c.node].knot, c.c, false, &fell_commit, &commit_steps[t], scoring);
        nd.parent = c.node;
        nd.knot.assign(c.c.begin(), c.c.begin() + dims);
        if (n_values > dims) std::copy(c.c.begin() + dims, c.c.end(), nd.start_offset.begin());
        nd.law = c.id ? 1 : 0;
        nd.cost = c.cost;
        nd.failed = c.fell;
        nd.local = c.local;
        nd.state.emplace();
        nd.state->Save(m, wk.data.get());
      }
    });
    for (long n : commit_steps) out.rollout_steps += n;
    layers.push_back(std::move(next));
    ++w;
    // Keep only the states a backtrack can reach.
    for (long b = 0; b + reach + 1 < static_cast<long>(layers.size()); ++b) {
      for (Node& nd : layers[b]) nd.state.reset();
    }
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
    const double done_s = k_commit * control_dt;
    if (hooks.progress) hooks.progress(done_s, s.n_control * control_dt);
    if (hooks.status) {
      const Node& best = layers.back()[0];
      const double rate = wall > 0 ? done_s / wall : 0.0;
      const double eta = rate > 0 ? (s.n_control * control_dt - done_s) / rate : 0.0;
      const std::string run = restarts > 1 ? fmt::format("search {}/{}  ", restart + 1, restarts) : std::string();
      hooks.status(fmt::format("sampling: {}window {}/{}  best cost {:.3g}{}  backtracks {}  {:.2f} clip-s per wall-s  ETA {:.0f} s", run, w, n_windows,
                               best.cost, best.failed ? " (fell)" : "", out.backtracks, rate, eta));
    }
  }
  // The committed run: the best last survivor's line of ancestors.
  std::vector<std::vector<double>> knots(n_windows);
  std::vector<char> laws(n_windows);
  std::vector<double> window_cost(n_windows);
  for (long v = n_windows, idx = 0; v > 0; --v) {
    const Node& nd = layers[v][idx];
    knots[v - 1] = nd.knot;
    laws[v - 1] = nd.law;
    window_cost[v - 1] = nd.cost;
    out.failed_windows += nd.failed ? 1 : 0;
    if (v == 1) out.start_velocity_offset = nd.start_offset;
    idx = nd.parent;
  }
  out.plan.knots = std::move(knots);
  if (sc.base_mixed) out.plan.id = std::move(laws);
  out.windows = static_cast<int>(n_windows);
  const double scored_per_window = std::max(1.0, static_cast<double>(s.window_steps + s.lookahead_steps) / kGeometryEvery);
  out.cost_final = window_cost.empty() ? 0.0 : std::accumulate(window_cost.begin(), window_cost.end(), 0.0) / (window_cost.size() * scored_per_window);
  out.world_error = layers.back()[0].world_count > 0 ? layers.back()[0].world_error / layers.back()[0].world_count : 0.0;
  const SimState& last = *layers.back()[0].state;
  out.qpos_end.assign(last.v.begin(), last.v.begin() + m->nq);
  out.qvel_end.assign(last.v.begin() + m->nq, last.v.begin() + m->nq + m->nv);
  return out;
}


// control.sampling.polish_passes: the kept search's plan improved window by window against the
// whole rest of the clip. The windowed search scores each window over a short look-ahead with the
// corrections held after it, so a window's choice can suit the next 0.3 s and cost the clip's
// end. Here each window's knot is drawn again around itself (the first sample is the knot as it
// is), every sample rolled out over its window and then on with the plan's later knots, and the
// one whose committed motion's world error (the mpjpe's measure, world_error) over the rest of the
// clip is lowest is kept: a coordinate descent whose error never grows, since the plan as it is
// competes in every draw. A sample that falls is never kept. With a horizon, the samples are
// compared over the window and that horizon, and the best is kept only if its error to the
// clip's end is lower than the plan's.
void Polish(const Search& s, const RefStep& initial, std::vector<Worker>& workers, const SearchHooks& hooks, uint64_t seed, int passes,
            SamplingOutcome& out) {
  const mjModel* m = s.m;
  const SamplingConfig& sc = s.sc;
  const int dims = static_cast<int>(s.dofs.size());
  const int threads = static_cast<int>(workers.size());
  std::vector<std::vector<double>>& knots = out.plan.knots;
  const long n_windows = static_cast<long>(knots.size());
  if (n_windows == 0 || dims == 0 || passes <= 0) return;
  const std::vector<double> zeros(dims, 0.0);
  const long horizon_windows = sc.polish_horizon > 0 ? std::max(1L, static_cast<long>(std::ceil(sc.polish_horizon / (s.window_steps * s.control_every * m->opt.timestep)))) : n_windows;
  auto law = [&](long v) { return !out.plan.id.empty() && out.plan.id[v] != 0; };
  auto prev_of = [&](long v) -> const std::vector<double>& { return v > 0 ? knots[v - 1] : zeros; };
  // Rolls windows [w, end) from the state in wk.data, window w ramping to `first` (the rest to the
  // plan's knots), adding the world error to *sum / *count; stops at a fall or once *sum passes
  // `above` (checked at each window's end).
  enum Outcome { kDone, kFell, kStopped };
  auto roll = [&](Worker& wk, long w, long end, const std::vector<double>& first, double above, double* sum, long* count, long* steps) {
    wk.have_prev = false;
    for (long v = w; v < end; ++v) {
      RolloutScoring scoring;
      scoring.id_law = law(v);
      scoring.world_error = sum;
      scoring.world_count = count;
      bool fell = false;
      const long k0 = v * s.window_steps;
      s.Rollout(wk, k0, k0, std::min(k0 + s.window_steps, s.n_control), s.n_steps, v == w ? prev_of(v) : (v == w + 1 ? first : knots[v - 1]),
                v == w ? first : knots[v], true, &fell, steps, scoring);
      if (fell) return kFell;
      if (*sum > above) return kStopped;
    }
    return kDone;
  };
  SimState start;  // the first frame's state, with the kept search's move of its velocity
  {
    sim::MjDataPtr d0(mj_makeData(m));
    InitialState(m, initial, d0.get());
    OffsetStartVelocity(m, out.start_velocity_offset.data(), d0.get());
    start.Save(m, d0.get());
  }
  const long search_steps = out.rollout_steps;
  // The plan's error over the whole clip (its sum and count at the scored steps), and whether it
  // falls (its error then counts only to the fall: any sample that does not fall is better).
  bool plan_falls = false;
  double total = 0;
  long total_count = 0;
  {
    start.Load(m, workers[0].data.get());
    long steps = 0;
    plan_falls = roll(workers[0], 0, n_windows, knots[0], std::numeric_limits<double>::infinity(), &total, &total_count, &steps) == kFell;
    out.rollout_steps += steps;
  }
  out.polish_error_before = total_count > 0 ? total / total_count : 0.0;
  const int samples = std::max(1, sc.polish_samples);
  struct Sample {
    std::vector<double> c;
    double sum = 0;
    long count = 0;
    Outcome outcome = kDone;
  };
  std::vector<Sample> cand(samples);
  // polish_budget: the polish's rollout steps at most this fraction of the search's (checked at
  // each window: a step count, so where it stops does not depend on the threads).
  const double budget = sc.polish_budget > 0 ? sc.polish_budget * static_cast<double>(search_steps) : std::numeric_limits<double>::infinity();
  bool spent = false;
  auto over_budget = [&] { return static_cast<double>(out.rollout_steps - search_steps) > budget; };
  for (int pass = 0; pass < passes && !(spent = over_budget()); ++pass) {
    SimState state = start;   // the plan's state at window w's start
    double sum0 = 0;          // and its error before it
    long count0 = 0;
    int changed = 0;
    for (long w = 0; w < n_windows; ++w) {
      if ((spent = over_budget())) break;
      const long end = std::min(n_windows, w + horizon_windows);
      const bool whole = end == n_windows;
      for (int j = 0; j < samples; ++j) {
        Normal normal(StreamSeed(Mix(seed ^ 0x706f6c697368ULL), w, pass, 0, j));
        cand[j].c = knots[w];
        if (j == 0) continue;
        for (int q = 0; q < dims; ++q) {
          const double limit = 3 * s.sigma[q];
          cand[j].c[q] = std::clamp(knots[w][q] + sc.polish_spread * s.sigma[q] * normal(), -limit, limit);
        }
      }
      std::vector<long> steps(threads, 0);
      std::atomic<size_t> next{0};
      // Over the whole rest, a sample is stopped once its error passes the plan's (whose own is
      // known: the plan is sample 0); over a horizon, or where the plan falls, every sample runs on.
      const double inf = std::numeric_limits<double>::infinity();
      const double above = whole && !plan_falls ? total : inf;
      // What the plan's error to the clip's end must drop below to be kept (anything that does
      // not fall, where the plan falls).
      auto keeps = [&](Outcome o, double sum) { return o == kDone && (plan_falls || sum < total); };
      RunOnThreads(threads, [&](int t) {
        for (size_t j = next++; j < cand.size(); j = next++) {
          Worker& wk = workers[t];
          state.Load(m, wk.data.get());
          cand[j].sum = sum0;
          cand[j].count = count0;
          cand[j].outcome = roll(wk, w, end, cand[j].c, j == 0 ? inf : above, &cand[j].sum, &cand[j].count, &steps[t]);
        }
      });
      for (long n : steps) out.rollout_steps += n;
      // The best sample that ran its course without a fall (ties: the lower index, so the plan
      // stays on a tie; a sample stopped had passed the plan's error).
      int best = 0;
      for (int j = 1; j < samples; ++j) {
        if (cand[j].outcome == kDone && (cand[best].outcome == kFell || cand[j].sum < cand[best].sum)) best = j;
      }
      // Rolls `c` from the window to the clip's end: if the plan keeps it, it is the plan's error.
      auto better_to_end = [&](const std::vector<double>& c) {
        Worker& wk = workers[0];
        state.Load(m, wk.data.get());
        double sum = sum0;
        long count = count0, st = 0;
        const Outcome o = roll(wk, w, n_windows, c, plan_falls ? inf : total, &sum, &count, &st);
        out.rollout_steps += st;
        if (!keeps(o, sum)) return false;
        total = sum;
        total_count = count;
        plan_falls = false;
        return true;
      };
      if (best != 0 && !whole) {
        // Compared over the horizon only: kept if its error to the clip's end is the lower.
        if (!better_to_end(cand[best].c)) best = 0;
      } else if (best != 0) {
        total = cand[best].sum;
        total_count = cand[best].count;
        plan_falls = false;
      }
      // A kept move goes on along its line while that helps (twice, three times, four times as far
      // from the knot): each try one rollout to the clip's end.
      for (int e = 2; best != 0 && sc.polish_extend && e <= 4; ++e) {
        std::vector<double> trial = cand[0].c;
        for (int q = 0; q < dims; ++q) trial[q] = std::clamp(cand[0].c[q] + e * (cand[best].c[q] - cand[0].c[q]) / (e - 1), -3 * s.sigma[q], 3 * s.sigma[q]);
        if (!better_to_end(trial)) break;
        cand[best].c = std::move(trial);
        ++out.polish_extensions;
      }
      if (best != 0) {
        knots[w] = cand[best].c;
        ++changed;
      }
      // On to the next window: the kept knot's window committed from `state`.
      Worker& wk = workers[0];
      state.Load(m, wk.data.get());
      long st = 0;
      roll(wk, w, w + 1, knots[w], std::numeric_limits<double>::infinity(), &sum0, &count0, &st);
      out.rollout_steps += st;
      state.Save(m, wk.data.get());
      if (hooks.status) {
        hooks.status(fmt::format("sampling: polish {}/{}  window {}/{}  error {:.4f} m (from {:.4f})  windows changed {}", pass + 1, passes, w + 1, n_windows,
                                 total_count > 0 ? total / total_count : 0.0, out.polish_error_before, changed));
      }
    }
    out.polish_changes += changed;
    ++out.polish_passes;  // (a pass the budget cut short counts)
    out.polish_errors.push_back(total_count > 0 ? total / total_count : 0.0);
  }
  out.polish_budget_spent = spent;
  // The polished plan once more from the start: its end state is what the replay must reach, and
  // its error is the one the windows were compared by.
  Worker& wk = workers[0];
  start.Load(m, wk.data.get());
  double sum = 0;
  long count = 0, st = 0;
  roll(wk, 0, n_windows, knots[0], std::numeric_limits<double>::infinity(), &sum, &count, &st);
  out.rollout_steps += st;
  SimState end;
  end.Save(m, wk.data.get());
  out.qpos_end.assign(end.v.begin(), end.v.begin() + m->nq);
  out.qvel_end.assign(end.v.begin() + m->nq, end.v.begin() + m->nq + m->nv);
  out.world_error = count > 0 ? sum / count : 0.0;
  out.polish_steps = out.rollout_steps - search_steps;
}

}  // namespace

SamplingOutcome SearchCorrections(const model::Clip& clip, const sim::CompiledModel& compiled, const TrackConfig& tc, double t0,
                                  long n_steps, int control_every, const SearchHooks& hooks, const sim::Belt* belt) {
  // What every search of the clip shares: the reference, the corrected DoFs, the workers.
  const mjModel* m = compiled.model();
  const SamplingConfig& sc = tc.sampling;
  const double control_dt = control_every * m->opt.timestep;
  Search s{compiled, m, tc, sc, n_steps, control_every, 0, 0, 0, {}, {}, {}, {}, {}, {}, compiled.total_mass()};
  s.n_control = (n_steps + control_every - 1) / control_every;
  s.window_steps = std::max(1L, std::lround(sc.window / control_dt));
  s.lookahead_steps = std::max(0L, std::lround(sc.lookahead / control_dt));

  // The reference, computed in the order Track computes it (so the values are the same bits):
  // step 0 twice (the initial state, then the first control step), then 1, 2, ...
  ReferenceStream stream(clip, compiled, t0, control_dt, NeedsIdReference(tc), belt, tc.start_velocity_fit);
  const RefStep initial = stream.Next(0);
  const long n_refs = s.n_control + s.lookahead_steps + 1;
  s.refs.reserve(n_refs);
  for (long k = 0; k < n_refs; ++k) s.refs.push_back(stream.Next(k));

  // Corrected DoFs: the actuated DoFs of the roles with a sigma.
  for (size_t j = 0; j < compiled.joints().size(); ++j) {
    const sim::JointDofs& jd = compiled.joints()[j];
    const double sg = sc.sigma[static_cast<int>(compiled.segments()[j + 1].role)];
    if (sg <= 0 || jd.count == 0) continue;
    for (int k = 0; k < jd.count; ++k) {
      s.dofs.push_back(jd.dof_adr + k);
      s.sigma.push_back(sg);
    }
  }
  // With the id law the root's target may move too (position, then orientation).
  if (LawIsId(tc) && m->njnt > 0 && m->jnt_type[0] == mjJNT_FREE) {
    for (int k = 0; k < 6; ++k) {
      const double sg = k < 3 ? sc.sigma_root_position : sc.sigma_root_rotation;
      if (sg <= 0) continue;
      s.dofs.push_back(k);
      s.sigma.push_back(sg);
    }
  }
  for (const sim::SegmentInfo& seg : compiled.segments()) {
    if (seg.body < 0) continue;
    if (seg.role == sim::Role::kHand || seg.role == sim::Role::kFoot || seg.role == sim::Role::kHead) s.effector_bodies.push_back(seg.body);
    if (seg.role == sim::Role::kFoot) s.foot_bodies.push_back(seg.body);
  }
  for (int g = 0; g < m->ngeom; ++g) {
    const int b = m->geom_bodyid[g];
    for (const sim::SegmentInfo& seg : compiled.segments()) {
      if (seg.body == b && (seg.role == sim::Role::kFoot || seg.role == sim::Role::kToe)) s.foot_geoms.push_back(g);
    }
  }
  const int dims = static_cast<int>(s.dofs.size());

  int threads = hooks.threads > 0 ? hooks.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  threads = std::max(1, std::min(threads, sc.samples));
  std::vector<Worker> workers(threads);
  for (Worker& w : workers) {
    w.data.reset(mj_makeData(m));
    w.controller = std::make_unique<Controller>(compiled, tc);
    w.controller->corrected_dofs = s.dofs;
    if (sc.base_mixed) {
      w.controller_id = std::make_unique<Controller>(compiled, IdVariant(tc));
      w.controller_id->corrected_dofs = s.dofs;
    }
    w.correction.assign(dims, 0.0);
  }

  // Where the reference is in flight somewhere (a jump, a hop, a run), flight_restarts searches
  // where more: a walk (never in flight) keeps its speed and its bits.
  bool reference_flies = false;
  for (long k = 0; k < s.n_control && !reference_flies; ++k) reference_flies = s.InFlight(s.refs[k]);
  const int restarts = std::max(sc.restarts, reference_flies ? sc.flight_restarts : 1);
  // Where the reference is in flight within the first window or its look-ahead (a clip that
  // starts in a run's stance or a jump), flight_sigma_start_velocity, where more: that flight
  // goes where the start's velocity sends it. Elsewhere the first frame's own velocity stays.
  bool starts_flying = false;
  for (long k = 0; k < std::min(s.n_control, s.window_steps + s.lookahead_steps) && !starts_flying; ++k) starts_flying = s.InFlight(s.refs[k]);
  // (Only a free root's velocity is moved: a fixed-base model has none to search.)
  const bool free_root = m->njnt > 0 && m->jnt_type[0] == mjJNT_FREE;
  s.start_sigma = free_root ? std::max(sc.sigma_start_velocity, starts_flying ? sc.flight_sigma_start_velocity : 0.0) : 0.0;
  std::vector<SamplingOutcome> runs;
  runs.reserve(restarts);
  long rollout_steps = 0, pruned = 0;
  std::vector<double> costs, errors;
  for (int r = 0; r < restarts; ++r) {
    // Each further search has its own streams: the seed mixed with the restart's index.
    runs.push_back(SearchOnce(s, initial, workers, hooks, r == 0 ? tc.seed : Mix(tc.seed ^ Mix(static_cast<uint64_t>(r))), r, restarts));
    rollout_steps += runs.back().rollout_steps;
    pruned += runs.back().pruned_rollouts;
    costs.push_back(runs.back().cost_final);
    errors.push_back(runs.back().world_error);
  }
  // The searches ranked: the fewest windows committed with a fall, then the lowest error or cost
  // (the earlier on a tie).
  // (`measure`: what decides between equally many falling windows.)
  auto better = [](const SamplingOutcome& x, const SamplingOutcome& y, auto measure) {
    return x.failed_windows < y.failed_windows || (x.failed_windows == y.failed_windows && measure(x) < measure(y));
  };
  auto score = [&](const SamplingOutcome& o) { return sc.restart_pick_error ? o.world_error : o.cost_final; };
  auto world_error = [](const SamplingOutcome& o) { return o.world_error; };
  std::vector<int> rank(restarts);
  std::iota(rank.begin(), rank.end(), 0);
  std::stable_sort(rank.begin(), rank.end(), [&](int a, int b) { return better(runs[a], runs[b], score); });
  // The polish (polish_passes; flight_polish_passes where the reference is ever in flight, where
  // more) of the polish_searches best searches, each against the rest of the clip with the same
  // budget (a fraction of all the searches' steps); the lowest polished error is kept (among those
  // with the fewest falling windows; the better ranked on a tie). One: the best search's alone.
  const int passes = std::max(sc.polish_passes, reference_flies ? sc.flight_polish_passes : 0);
  const int polished = passes > 0 ? std::min(restarts, sc.polish_searches) : 1;
  int chosen = rank[0];
  long polish_steps = 0;
  std::vector<double> polished_errors;
  for (int i = 0; i < polished; ++i) {
    SamplingOutcome& o = runs[rank[i]];
    o.rollout_steps = rollout_steps;
    Polish(s, initial, workers, hooks, tc.seed, passes, o);
    polish_steps += o.polish_steps;
    if (passes > 0) polished_errors.push_back(o.world_error);
    if (better(o, runs[chosen], world_error)) chosen = rank[i];
  }
  SamplingOutcome best = std::move(runs[chosen]);
  best.rollout_steps = rollout_steps + polish_steps;
  best.polish_steps = polish_steps;
  best.pruned_rollouts = pruned;
  best.restart_costs = std::move(costs);
  best.restart_errors = std::move(errors);
  best.restart_chosen = chosen;
  best.polished_errors = std::move(polished_errors);
  best.start_velocity_sigma = s.start_sigma;
  return best;
}

}  // namespace charsim::control::internal

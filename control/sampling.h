// The sampling tracker's search (not installed API): SAMCON-style windows of cross-entropy
// sampling over corrections of stable PD's targets, rolled out exactly on copies of mjData.
#pragma once

#include <array>
#include <functional>
#include <string>
#include <vector>

#include "control/internal.h"

namespace charsim::control::internal {

struct SamplingOutcome {
  CorrectionPlan plan;
  std::vector<int> plan_dofs;   // the corrected DoFs (nv indices)
  int samples_per_window = 0;   // samples x iterations
  int windows = 0;              // windows committed (after backtracking)
  int window_searches = 0;      // windows searched, backtracks included
  int backtracks = 0;
  int lost_backtracks = 0;      // of those, where the best sample lost the pose (control.sampling.lost_pose)
  int escalated_searches = 0;   // window searches with escalate_samples x the samples (escalate_pose)
  int backtrack_budget = 0;     // max_backtracks, or backtracks_per_second x the clip's length where more
  int lost_backtrack_budget = 0;  // max_lost_backtracks, or lost_backtracks_per_second x the length where more
  long rollout_steps = 0;       // physics steps of all rollouts
  long pruned_rollouts = 0;     // rollouts stopped early: their cost had passed every elite's
  double cost_final = 0;        // mean cost per scored step of the committed run
  int failed_windows = 0;       // committed windows whose best sample still fell
  std::vector<double> qpos_end, qvel_end;  // the committed final state, to check the replay
  // The whole searches run (control.sampling.restarts / flight_restarts), each one's cost_final,
  // and the one kept (its numbers above; rollout_steps and pruned_rollouts count them all).
  std::vector<double> restart_costs;
  std::vector<double> restart_errors;  // each one's world_error
  double world_error = 0;  // the committed motion's bodies' mean world distance from the reference's (m)
  int restart_chosen = 0;
  // The kept search's start: the root linear velocity added to the first frame's (world, m/s;
  // zero unless control.sampling.sigma_start_velocity or flight_sigma_start_velocity set a spread).
  std::array<double, 3> start_velocity_offset{};
  double start_velocity_sigma = 0;  // the spread those moves were drawn with (m/s; 0: none)
  // control.sampling.polish_passes: the passes run, the windows whose knot they changed, and the
  // kept search's world_error before them (world_error is after them).
  int polish_passes = 0, polish_changes = 0, polish_extensions = 0;
  double polish_error_before = 0;
  std::vector<double> polish_errors;  // world_error after each pass
  long polish_steps = 0;              // of rollout_steps, the polish's
  bool polish_budget_spent = false;   // polish_budget stopped it before its passes were done
  // control.sampling.polish_searches: each polished search's world_error after its polish, the
  // best ranked first (the kept one is restart_chosen; empty without a polish).
  std::vector<double> polished_errors;
};

struct SearchHooks {
  std::function<void(double, double)> progress;
  std::function<void(const std::string&)> status;
  int threads = 0;
};

// Searches from the initial state over `n_steps` physics steps: control.sampling.restarts whole
// searches (flight_restarts where the reference is ever in flight), each with streams of its own,
// keeping the one with the fewest falling windows, then the lowest cost.
SamplingOutcome SearchCorrections(const model::Clip& clip, const sim::CompiledModel& compiled, const TrackConfig& config,
                                  double t0, long n_steps, int control_every, const SearchHooks& hooks, const sim::Belt* belt = nullptr);

}  // namespace charsim::control::internal

# charsim defaults: every key a config may set, with its default. A --config file, a --character
# file (merged under `character`) and --set key.path=value overrides are checked against this file:
# an unknown key is an error, and a value must have the type of its default. Maps with an "<any>"
# entry take any key, each checked against that template. SI units: m, kg, s, N, N·m, rad unless a
# key says deg.
seed: 0                     # seed of every random stream (the sampling tracker)

sim:
  timestep: auto             # s, physics step; auto: 1/600 s (the control rate) for the sampling tracker,
                             #   2x faster than 1/1200 s at the same robustness; 1/1200 s (as DeepMimic)
                             #   for the others, whose stable PD factorization then runs every other step
  integrator: euler          # euler | implicit
  iterations: 30             # constraint solver iterations
  solver: newton             # newton | cg | pgs: MuJoCo's constraint solver
  tolerance: 1.0e-8          # the solver stops early below this relative improvement
  cone: pyramidal            # pyramidal | elliptic: MuJoCo's friction cone (elliptic: sliding and twisting
                             #   friction share the normal force as an ellipse, not a pyramid's sum)
  gravity: -9.81             # m/s², along the world's up axis
  ground: true               # add a ground plane at height 0
  floor: auto                # where the frames' floor is (height 0): stance: the height the feet stand at
                             #   (median of the still feet's lowest points near the lowest ones; mocap
                             #   feet hover or sink a few cm) | lowest: the lowest point any frame reaches
                             #   | auto: stance for the sampling tracker, lowest for the others
  soles: auto                # auto: with the floor at the stance, a foot whose sole the frames hold still
                             #   above the floor (by over 1 cm: the median, up to 10 cm) is boxed down to it
                             #   (a marker set one foot higher, louise's right 4.7 cm) | off
  supports: auto             # auto: add boxes where the motion stands still above the floor (a step, a
                             #   platform the actor stood on); off: the floor only
  handholds: auto            # auto: add a slab where a hand stays put for 0.5 s or more while the body
                             #   moves on it (a rail, a console leant on); off: none
  treadmill: auto            # auto: where the stance feet slide at a steady speed for 2 s or more (a
                             #   treadmill), track in the belt's frame (the root moved by the belt's
                             #   travel) and write the output back on the belt; off: the frames as they are
  treadmill_inertia: true    # in the belt's frame, a belt speeding up or slowing down is felt as m x its
                             #   acceleration on every body (the frame's inertia, as gravity is felt; no
                             #   push from outside); false: the belt's frame is taken as inertial
  damping: auto              # where joint damping acts: integrator (MuJoCo's implicit Euler damping: a second
                             #   factorization of the mass matrix every step) | controller (stable PD laws only:
                             #   taken implicitly in the stable PD step, applied as a passive force; the sampling
                             #   tracker ~15-20 % faster) | auto: controller for the sampling tracker with base spd,
                             #   integrator for the others

control:
  tracker: spd               # pd | spd (stable PD, Tan et al. 2011) | id (inverse dynamics with ground
                             # forces, no external force) | sampling (a search over a base's targets)
  rate: 600                  # Hz, controller rate; a whole divisor of the physics rate
  kp_scale: 1.0              # scales every kp
  kd_scale: 1.0              # scales every kd
  contact_aware: true        # stable PD predicts with the current ground contacts holding
  feedforward: false         # add inverse-dynamics torques of the reference (mj_inverse)
  feedforward_max_ratio: 0.5 # feedforward cap per DoF, fraction of its strength
  start_velocity_fit: 0      # s; > 0: the root's linear velocity at the start is the slope at the first frame
                             #   of a least-squares quadratic through the root positions this long after it
                             #   (mocap jitter of 4 mm at 120 Hz is 0.5 m/s in one frame's difference; the
                             #   joints and the root's rotation keep their slope); 0: the first frame
                             #   interval's slope
  gains:                     # per role, at 45 kg (DeepMimic); scaled by character.mass / 45
    pelvis:    {kp: 1000, kd: 100}
    spine:     {kp: 1000, kd: 100}
    chest:     {kp: 1000, kd: 100}
    neck:      {kp: 100, kd: 10}
    head:      {kp: 100, kd: 10}
    clavicle:  {kp: 400, kd: 40}
    upper_arm: {kp: 400, kd: 40}
    forearm:   {kp: 300, kd: 30}
    hand:      {kp: 100, kd: 10}
    finger:    {kp: 20, kd: 2}
    thigh:     {kp: 500, kd: 50}
    shin:      {kp: 500, kd: 50}
    foot:      {kp: 400, kd: 40}
    toe:       {kp: 100, kd: 10}
    other:     {kp: 300, kd: 30}
  assist:                    # an external PD wrench on the root towards the reference root
    enabled: false
    max_force: 1500          # N
    max_torque: 500          # N·m
    kp_position: 100000      # N/m
    kd_position: 10000       # N·s/m
    kp_rotation: 20000       # N·m/rad
    kd_rotation: 2000        # N·m·s/rad

  support:                   # stance support: a virtual wrench on the root through the stance legs
    enabled: auto            #   joint torques tau = -J^T w (internal forces only, capped by strength);
                             #   auto: on for the sampling tracker, off for pd and spd
    weight_fraction: 1.0     # of the body weight carried by the stance legs
    kp_position: 10000       # N/m at 70 kg, towards the reference root position
    kd_position: 1000        # N·s/m at 70 kg
    kp_rotation: 2000        # N·m/rad at 70 kg, towards the reference root orientation
    kd_rotation: 200         # N·m·s/rad at 70 kg
    max_force: 1500          # N, cap of the virtual force's weight and PD parts
    max_torque: 300          # N·m, cap of the virtual torque
    trunk: true              # the torque holds the trunk's (chest's) world orientation, not the pelvis's
    com_accel: 1             # fraction of the reference centre of mass's acceleration fed forward as
                             #   mass x acceleration beside the weight (a run's push-off, a landing), on top
                             #   of max_force's cap; 0: the weight alone
    com_accel_min: 4         # m/s²: the fed-forward acceleration is shortened by this much, none below it:
                             #   a walk's few m/s² stay with the PD (fed forward whole, they cost the CMU walk
                             #   lost poses and half its speed: see the README)
    knee_axis: true          # a knee made a ball joint (its motion nears gimbal lock) carries the torque
                             #   about the axis its motion turns it about only (a knee is a hinge); false:
                             #   all three components
    cop: auto                # the ground's free moment on each stance foot (its share of the wrench, moved to
                             #   it) is bounded to what a centre of pressure within the foot gives (no more
                             #   ankle torque than the sole stands on): sole: within its box's footprint, about
                             #   both floor axes | full: within its contacts' extent | roll: within their extent
                             #   across the sole, about its long axis only | off: as if the foot were welded to
                             #   the floor | auto: sole where the reference never flies (reference_flight_s 0:
                             #   a walk), off where it does (a run's short stances on the forefoot lean on the
                             #   welded moment: mass_run 0.054 -> 0.070 m with sole). sole: SFU 0.034 -> 0.029,
                             #   CMU 12_01 0.033 -> 0.030, the unseen Bandai and kevinxie4c walks 0.047 ->
                             #   0.039, 0.052 -> 0.040 m (see the README)
  balance:                   # foot placement: in single support the swing hip turns so that the swing
    enabled: auto            #   foot lands where the centre of mass needs it (SIMBICON-style feedback);
                             #   auto: on for the sampling tracker and id, off for pd and spd; the id
                             #   law places feet in world space with control.id.step_cd/step_cv instead
    cd: 1.0                  # m per m of COM offset from the stance foot, beyond the reference's
    cv: 0.3                  # m per m/s of COM velocity error (about sqrt(height / g): a capture point)
    max_shift: 0.25          # m, cap of the foot displacement
    max_angle: 0.5           # rad, cap per hip DoF
    drift: 0                 # m per m of the COM's horizontal offset from the reference's: the swing foot
                             #   lands that much farther its way, braking a body that landed off its mark back
    stance: height           # the reference's stance feet: height (within 3 cm of the ground) | held (within
                             #   2 cm of the foot's own lowest height over +-0.25 s: hovering mocap feet count)
                             #   | slow (within 3 cm and slower than 0.5 m/s: a walk's swing toe is that low)
    flight: true             # also in a jump's flight (no foot down, the reference's centre of mass falling
                             #   freely, both feet landing together): the landing feet, by the cv term alone
    walk_steps: true         # in single support, only a walk's step: the reference's swing foot lands (within
                             #   1 s) while its stance foot still stands; a run's swing foot (a flight comes
                             #   first) and a hop's held-up foot keep their targets; false: every swing foot
  id:                        # control.tracker: id, and the sampling tracker's base `id`: desired
                             #   accelerations a_ref - omega² e - 2 zeta omega ė, realised by joint
                             #   torques and ground forces inside friction pyramids (one small QP per step)
    omega: 20                # 1/s, joints
    zeta: 1.0
    root_omega: 10           # 1/s, the root's position and orientation
    root_zeta: 1.0
    w_root: 0.1              # tracking weight of the root's accelerations (joints: 1)
    w_dynamics: 1000000      # the root's equation of motion (per kg²): in effect a constraint
    w_contact: 10000         # held contacts do not accelerate: in effect a constraint
    w_force: 0.0001          # least ground force (per kg²)
    friction: 0.8            # fraction of the friction coefficient the pyramids use
    contact_damping: 20      # 1/s, a held contact point's velocity decays at this rate
    w_feet: 10               # world-space tasks towards the reference's bodies: feet (position, orientation),
    w_trunk: 10              #   trunk (chest orientation), head and hands (position)
    w_head: 1
    w_hands: 1
    task_omega: 10           # 1/s, their stiffness
    step_cd: 0.3             # foot placement (with control.balance enabled, auto: on): a swing foot keeps
    step_cv: 0.3             #   the reference's offset from the COM, moved by step_cd m per m of COM
                             #   error and step_cv m per m/s of COM velocity error (capped by
                             #   control.balance.max_shift)
  sampling:                  # control.tracker: sampling (SAMCON-style search over the base's targets)
    base: spd                # base controller: spd (with support and balance) | id | mixed (each window:
                             #   half the samples with each; the best wins)
    id_spread: 0.35          # mixed: the id samples' spread as a fraction of sigma (the id law is stiffer)
    sigma_root_position: 0   # m, with base id: spread of corrections of the root's target position
    sigma_root_rotation: 0   # rad, and orientation (the id law reaches them through ground forces)
    window: 0.1              # s, committed per search
    lookahead: 0.3           # s, also scored after the window
    samples: 24              # rollouts per iteration (the first is the previous window's choice)
    iterations: 2            # cross-entropy iterations per window
    elites: 6                # best samples whose mean and spread seed the next iteration
    screen: 1.0              # fraction of samples (by their cost over the window) rolled on through the
                             #   look-ahead; the rest are dropped (at least `elites` go on)
    prune: true              # stop a rollout once its cost passes what every elite's and survivor's cost
                             #   is known to be under; exact: the same choices and bits as false, fewer steps
    max_backtracks: 40       # per clip: when every sample falls, search earlier windows again
    backtracks_per_second: 6 # of clip: a longer clip's budget, where that is more than max_backtracks
    backtrack_windows: 2     # windows to back up (their spread grows, see backtrack_spread)
    backtrack_farther: 2     # a further backtrack from the same window backs up this many times as far
                             #   (2: 2, 4, 8 windows; 1: always backtrack_windows)
    backtrack_samples: 2     # and their samples multiply by this each time (1: the same samples)
    backtrack_spread: 2      # and, backed up because every sample fell, their spread (sigma and its 3-sigma
                             #   clamp) by this, at most 3 times (1: the same spread); a lost pose's backtrack
                             #   keeps the spread (until the sixteenth session it grew as well)
    survivors: 3             # the best samples kept as the next window's start states (SAMCON's saved
                             #   samples); the samples are shared among them, each searched on its own
    lost_pose: 0.05          # m: a window whose best sample's pose error (the bodies' mean distance from
                             #   the reference's, relative to the root) passes this is backed up as if
                             #   every sample fell, from a budget of its own; 0: only falls back up
                             #   (0.07 until the thirtieth session: the Mixamo walk's seed 1 drifted to 0.069 m)
    max_lost_backtracks: 40  # per clip: the lost poses' budget
    lost_backtracks_per_second: 10 # of clip: a longer clip's lost-pose budget, where more than max_lost_backtracks
                             #   (none until the thirty-first session: CMU 01_01 spent its 40 by 10.5 s;
                             #   6 until the thirty-seventh: the unseen PyMO walk spent its 53 by 7.7 s)
    escalate_pose: 0         # m: a window starting where the last window's pose error (lost_pose's
                             #   measure) passed this searches with escalate_samples x the samples; 0: off
    escalate_flight: true    # also a window whose reference is in flight over the window or its look-ahead
                             #   (no foot within 3 cm of the ground, the centre of mass falling at 0.6 g or
                             #   more: a jump, a hop, a run; no window of the five walks measured is):
                             #   the hop, fair1 and CMU 01_01 gain, the run loses a little (see the README)
    escalate_samples: 2      # (whole, 1-8)
    restarts: 1              # whole searches per clip, each with random streams of its own (the seed mixed
                             #   with its index; the first is the seed's own), the one kept that commits the
                             #   fewest falling windows, then has the lowest cost_final (whole, 1-100)
    flight_restarts: 5       # where the reference is in flight somewhere (a jump, a hop, a run: see
                             #   escalate_flight; no walk measured is), this many instead, where more: the
                             #   hop's seeds 0-2 0.0595 / 0.049 / 0.054 -> 0.046 / 0.049 / 0.049 m (3: 0.051 /
                             #   0.049 / 0.051), at five times the search there (see the README); 1: one search
    restart_pick: error      # the kept search: the lowest `error`, its committed motion's world error (the
                             #   mpjpe's measure, restart_errors_m in the report), or `cost` (cost_final; the
                             #   default until the thirty-first session: the run's seeds 0-2 0.062 / 0.056 /
                             #   0.053 m with it, 0.060 / 0.052 / 0.053 with `error`)
    sigma_start_velocity: 0  # m/s per world axis: the first window's samples also move the start's root
                             #   velocity by this spread (a frame's velocity is an estimate, and a clip that
                             #   starts in a stance or a flight cannot be backed up before it); the kept
                             #   move is in the report (start_velocity_offset_m_s); 0: the first frame's
    flight_sigma_start_velocity: 0 # m/s: this spread instead, where more, where the reference is in flight
                             #   within the first window or its look-ahead (escalate_flight's test: a clip
                             #   that starts in a run's stance or a jump; of the train clips only mass_run).
                             #   0.15 puts mass_run's seeds 0-4 at 0.0469 / 0.0546 / 0.0516 / 0.0502 / 0.0516 m
                             #   (0.0545 / 0.0538 / 0.0566 / 0.0607 / 0.0559 with 0), but two unseen clips
                             #   it applies to lose 3-7 mm (see the README); 0: none
    polish_passes: 0         # the kept search's plan polished window by window against the rest of the clip:
                             #   each window's knot drawn again polish_samples times (the first: the knot as it
                             #   is) at polish_spread x sigma, rolled over the window and on with the plan's
                             #   later knots, and the one whose world error (the mpjpe's measure) to the clip's
                             #   end is lowest kept; it never grows (see the README); 0: none
    flight_polish_passes: 30 # where the reference is in flight somewhere, this many instead, where more
    polish_samples: 48       # per window and pass (whole)
    polish_searches: 1       # the best this many of the whole searches (restarts / flight_restarts) each
                             #   polished, with the same budget, the lowest polished error kept (the report's
                             #   polished_errors_m); 1: the kept search's alone (whole, 1-100)
    polish_spread: 0.15      # fraction of sigma
    polish_horizon: 1        # s: samples compared over their window and this long after it (the best one then
                             #   to the clip's end); 0: every sample to the clip's end
    polish_budget: 0.2       # the polish's rollout steps at most this fraction of the search's (0: no limit)
    polish_extend: true      # a kept move is tried again 2, 3, 4 times as far along its line, while that helps
    contact_stance: height   # the contact cost's reference stance feet, by control.balance.stance's rules
    sigma:                   # rad, spread of the target corrections per role; 0: not corrected
      {pelvis: 0.1, spine: 0.1, chest: 0.1, neck: 0, head: 0, clavicle: 0, upper_arm: 0, forearm: 0, hand: 0,
       finger: 0, thigh: 0.15, shin: 0.15, foot: 0.15, toe: 0, other: 0}
    weights:                 # cost per scored step (75 Hz); errors squared
      pose: 1                # mean over actuated DoFs, rad²
      root: 30               # root position, m²
      root_rotation: 2       # root orientation angle, rad²
      com: 10                # centre of mass position, m²
      com_velocity: 1        # centre of mass velocity, (m/s)²
      end_effector: 5        # hands, feet, head positions, mean m²
      contact: 0.5           # fraction of foot geoms whose ground contact differs from the reference's
      effort: 0.01           # mean of (torque / strength)²
      correction: 1          # mean squared target correction, rad² (keeps corrections from wandering)
      local: 0               # the bodies' mean squared distance from the reference's relative to the root, m²
      foot_rotation: 0       # the feet's world orientation: mean over the foot bodies of the angle to the
                             #   reference's, rad² (a stance foot turned about the leg). 0.25 helped milad
                             #   (0.050 -> 0.038 m) but cost the unseen matlab walk 0.01 m: see the README
      body: 100              # every body's world position, mean m² over the bodies (the mpjpe's measure)

fall:                        # see DESIGN.md: the metric `success`
  contact_height: 0.10       # m: a segment touching the ground while its reference is this high
  root_drift: 0.5            # m: root farther than this from the reference root

output:
  fps: 0                     # Hz of the written BVH; 0: the input's frame rate
  stop_on_fall: false        # end the run at the first fall
  skip_leading_jump: true    # a pose jump in the first 3 frames (a T-pose frame): simulate from after
                             # it and write the skipped frames unchanged
  start_time: 0              # s: simulate from this time on (from the reference's state there); the
                             # frames before it are written unchanged, and mpjpe counts only the rest
  end_time: 0                # s: simulate up to this time (0: the clip's end); the frames after it
                             # are written unchanged

character:
  mass: 70                   # kg, total body mass
  height_scale: 1.0          # scales the skeleton (and so the body) uniformly
  strength_scale: 1.0        # scales every joint's strength
  density: 1000              # kg/m³, for segments whose role has no mass fraction
  friction: 1.0              # ground and body sliding friction
  torsional_friction: 0.0    # m: twisting friction, a contact's resistance to spinning about its normal per
                             #   newton of normal force (MuJoCo condim 4; a sole's patch of a few cm): a
                             #   stance foot the body turns over holds its heading; 0: none (condim 3).
                             #   0.02: the Mixamo walk's turn 0.042 -> 0.037 m (mean of seeds 0-4), the
                             #   run 0.054 -> 0.069 m: off by default (see the README)
  grip: 0                    # N: each hand holding a handhold (sim.handholds) is pulled onto it with this
                             #   force while its hold is there (MuJoCo adhesion, through the hand's contacts
                             #   with the hold only: the friction it adds stays in the cone); 0: holds only push
  unit: ""                   # file length unit (m, cm, mm, inch, cmu); "": detect
  up: ""                     # file up axis (x, y, z); "": detect
  translation_scale: auto    # factor for the root's translation channels: auto: where the root moves in
                             #   other units than the OFFSETs (the stance feet slide; see the README),
                             #   the factor under which the most frames have a still foot | a number (1:
                             #   as written)
  still_joints: auto         # joints the motion never rotates: rigid (no DoFs; captured clips' helper and
                             #   mesh bones) | actuated | auto: rigid for frame data, actuated for keyframes
  motion_limits: 0           # deg; > 0: each DoF's role limits narrowed to the motion's own range plus this
  roles:
    # mass_fraction: de Leva (1996) male segment mass fractions (trunk split into pelvis 11.17 %,
    #   spine 16.33 %, chest 15.96 %; head 6.94 % split into neck 1 % and head 5.94 %), shared by
    #   all segments of a role on a side. 0: volume x density.
    # dof: hinge3 (a hinge per Euler axis), ball (cone limit), hinge (one axis), fixed.
    # limits: deg, [lower, upper] applied to every axis; symmetric and generous, because axis
    #   conventions differ between files. A skeleton YAML's own limits take precedence.
    # strength: N·m per axis at 45 kg (DeepMimic), scaled by mass / 45 and strength_scale.
    # radius: m, capsule/sphere radius at 1.75 m standing height, scaled by the actual height.
    # damping: N·m·s/rad; armature: kg·m².
    pelvis:    {mass_fraction: 0.1117, dof: hinge3, limits: [-180, 180], strength: 200, radius: 0.09,  damping: 2.0, armature: 0.02}
    spine:     {mass_fraction: 0.1633, dof: hinge3, limits: [-60, 60],   strength: 200, radius: 0.08,  damping: 2.0, armature: 0.02}
    chest:     {mass_fraction: 0.1596, dof: hinge3, limits: [-60, 60],   strength: 200, radius: 0.09,  damping: 2.0, armature: 0.02}
    neck:      {mass_fraction: 0.0100, dof: hinge3, limits: [-80, 80],   strength: 50,  radius: 0.045, damping: 0.5, armature: 0.005}
    head:      {mass_fraction: 0.0594, dof: hinge3, limits: [-80, 80],   strength: 50,  radius: 0.095, damping: 0.5, armature: 0.005}
    clavicle:  {mass_fraction: 0.0060, dof: hinge3, limits: [-60, 60],   strength: 100, radius: 0.04,  damping: 1.0, armature: 0.01}
    upper_arm: {mass_fraction: 0.0271, dof: hinge3, limits: [-180, 180], strength: 100, radius: 0.04,  damping: 1.0, armature: 0.01}
    forearm:   {mass_fraction: 0.0162, dof: hinge3, limits: [-170, 170], strength: 60,  radius: 0.033, damping: 0.5, armature: 0.005}
    hand:      {mass_fraction: 0.0061, dof: hinge3, limits: [-90, 90],   strength: 30,  radius: 0.04,  damping: 0.2, armature: 0.002}
    finger:    {mass_fraction: 0.0,    dof: fixed,  limits: [-90, 90],   strength: 5,   radius: 0.01,  damping: 0.05, armature: 0.0005}
    thigh:     {mass_fraction: 0.1416, dof: hinge3, limits: [-150, 150], strength: 200, radius: 0.065, damping: 2.0, armature: 0.02}
    shin:      {mass_fraction: 0.0433, dof: hinge3, limits: [-170, 170], strength: 150, radius: 0.05,  damping: 1.5, armature: 0.015}
    foot:      {mass_fraction: 0.0110, dof: hinge3, limits: [-90, 90],   strength: 90,  radius: 0.04,  damping: 1.0, armature: 0.01}
    toe:       {mass_fraction: 0.0027, dof: fixed,  limits: [-60, 60],   strength: 30,  radius: 0.03,  damping: 0.5, armature: 0.005}
    other:     {mass_fraction: 0.0,    dof: hinge3, limits: [-180, 180], strength: 50,  radius: 0.03,  damping: 1.0, armature: 0.01}
  joints:
    # Per-joint overrides by exact name or glob ("*Hand*", "Left?oot"); a key sets only what it
    # names. role: force the role; limits: deg, one [lower, upper] per DoF (or one for all);
    # strength: N·m, one per DoF (or one for all), not scaled by mass.
    "<any>": {role: other, dof: hinge3, limits: [[-180, 180]], strength: [100], damping: 1.0, armature: 0.01, radius: 0.03}

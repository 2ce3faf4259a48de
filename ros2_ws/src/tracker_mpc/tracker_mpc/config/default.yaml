# Default parameters of the tracker_mpc node (one process per tracker, namespace
# /tracker_<i>), generated from tracker_mpc/params.py PARAMS by scripts/gen_params.py (a test keeps
# it current). Use: python -m tracker_mpc.node --ros-args -r __ns:=/tracker_0 --params-file <this file>
# -p tracker_index:=0
/**/tracker_mpc:
  ros__parameters:
    # Index i of this tracker: topics live under /tracker_<i>/. [>= 0]
    tracker_index: 0
    # NLP solver (ipopt = the paper's configuration). [fatrop | ipopt]
    solver: fatrop
    # Third-order collocation transcription. [hermite_simpson | hermite_simpson_explicit | radau3 | legendre3]
    collocation: hermite_simpson_explicit
    # Compile the NLP functions (with FATROP the whole solver) to C once (cached on disk).
    codegen: true
    # MPC horizon N in ticks (0.125 s each): 40 = 5 s as in the paper. [>= 2]
    horizon_steps: 40
    # FATROP convergence tolerance (IPOPT keeps its defaults). [> 0]
    tol: 0.0003
    # Solver iteration cap; reaching it is a 'max_iter' fallback. [>= 1]
    max_iter: 100
    # FATROP initial barrier parameter.
    mu_init: 0.1
    # Wall-clock cap per solve, 0 = off (keeps lockstep runs deterministic); exceeding it: a fallback. [>= 0]
    max_solve_time_s: 0.0
    # Ellipsoid constraint bound on the level (x-m)^T M (x-m) (1 = boundary). [(0, 1]]
    level_max: 0.995
    # Knots over which a tracker starting above level_max is funnelled back inside. [>= 0]
    recovery_knots: 16
    # Desired viewing distance r (m): viewpoint = target + r eta (world) and the viewpoint cost (tracker). [> 0]
    view_distance_m: 1.0
    # h_t: first predicted knot this close to waypoint 1 starts cost 2 (m). [> 0]
    waypoint_radius_m: 0.5
    # The tracker this close to waypoint 1 uses cost 2 over the whole horizon (m). [> 0]
    waypoint_reached_m: 1.0
    # The viewpoint cost is used only when the route to the viewing cone is this short (m). [> 0]
    viewpoint_range_m: 4.0
    # Viewing cone radius r_max (m): the coordinator's visit test, the tracker's h_t, recorded by the world in /run/config. [> 0]
    r_max_m: 2.0
    # Viewing cone half opening angle theta/2 (degrees), read and recorded as r_max_m. [(0, 180]]
    view_half_angle_deg: 30.0
    # A fresh ellipsoid route replaces the current ellipsoid pair only if shorter by this (m). [>= 0]
    route_switch_margin_m: 1.0
    # A shifted previous plan is reused as fallback only within this of the state (m). [>= 0]
    plan_match_tol_m: 0.3
    # After h_t (the predicted visit) steer for the second target of the visit order (paper's l^2).
    second_target: true
    # q(u): weight of a^2. [>= 0]
    weight_control_a: 0.1
    # q(u): weight of alpha^2. [>= 0]
    weight_control_alpha: 0.1
    # Weight of the distance to the waypoint. [>= 0]
    weight_waypoint: 1.0
    # Weight of -x~^T eta / ||x~|| in the viewpoint cost. [>= 0]
    weight_view_direction: 1.0
    # Weight of (||x~||^2 - r^2)^2 in the viewpoint cost. [>= 0]
    weight_view_distance: 1.0
    # Weight of v^2 + omega^2 when holding or braking. [>= 0]
    weight_brake: 10.0
    # Small weight of omega^2 (removes the free spin-in-place direction). [>= 0]
    weight_omega: 0.05
    # Speed bound (v in [0, v_max]). [> 0]
    v_max_mps: 3.0
    # Turn-rate bound |omega|. [> 0]
    omega_max_radps: 3.0
    # Acceleration bound |a|. [> 0]
    a_max_mps2: 1.0
    # Angular acceleration bound |alpha|. [> 0]
    alpha_max_radps2: 2.0
    # Wall seconds to wait for the assignment of tick k once its state is in; then use the newest one. [>= 0]
    assignment_grace_s: 1.0
    # Target speed assumed until two poses of a target give an estimate (m/s). [>= 0]
    target_speed_mps: 0.3

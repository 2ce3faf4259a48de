# Defaults of the `world` node's own parameters (generated from target_sim/node.py PARAMS by
# scripts/gen_params.py; a test keeps them current). The run parameters (map_file, lattice_spacing,
# num_trackers, num_targets, seed, method, duration_s) come from the launcher's params YAML under
# `/**`, use_sim_time (true) from its world section. Unset array parameters: eta_offsets_rad (-> 0), tracker_initial_poses /
# target_initial_poses (-> random free poses from the seed); give them as flat lists,
# e.g. [x0, y0, th0, x1, y1, th1].
world:
  ros__parameters:
    # Wall seconds to wait for each live tracker's cmd_accel k. [> 0]
    cmd_timeout_s: 2.0
    # Wall seconds to wait for the commands of tick 0. [> 0]
    startup_timeout_s: 120.0
    # Consecutive missed ticks after which a tracker is lost. [>= 1]
    lost_after: 3
    # Advance at wall rate with the newest command of each tracker.
    realtime: false
    # Realtime mode: simulated seconds per wall second. [> 0]
    realtime_rate: 1.0
    # Simulated seconds between progress log lines. [> 0]
    progress_period_s: 10.0
    # Wall seconds at most to stay up after 'finished' (message delivery; lockstep: until every live tracker answered the last tick, then 0.1 s).
    finish_linger_s: 0.5
    # RK4 substeps per tick of the tracker plants. [>= 1]
    plant_substeps: 4
    # Clearance of random initial positions from obstacles and bounds. [>= 0]
    initial_margin_m: 0.5
    # Desired viewing distance r (m): viewpoint = target + r eta (world) and the viewpoint cost (tracker). [>= 0]
    view_distance_m: 1.0
    # Viewing cone radius r_max (m): the coordinator's visit test, the tracker's h_t, recorded by the world in /run/config. [> 0]
    r_max_m: 2.0
    # Viewing cone half opening angle theta/2 (degrees), read and recorded as r_max_m. [(0, 180]]
    view_half_angle_deg: 30.0
    # Which viewing-cone entries count as visits (current = the paper's; coordinator; recorded by the world). [current | assigned | any]
    visit_rule: any
    # -1: random tracker starts from seed; >= 0: from this seed (fixed starts). [>= -1]
    tracker_start_seed: -1
    # Constant target speed. [>= 0]
    target_speed_mps: 0.3
    # PD heading controller: proportional gain (1/s).
    target_heading_kp: 2.0
    # PD heading controller: derivative gain.
    target_heading_kd: 0.1
    # Target turn-rate bound. [> 0]
    target_max_turn_rate_rps: 2.0
    # A target reaches a waypoint within this distance. [> 0]
    waypoint_tolerance_m: 0.25
    # Clearance of target destinations from obstacles and bounds. [>= 0]
    destination_margin_m: 0.5

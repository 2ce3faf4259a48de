# Defaults of the `world` node's own parameters (target_sim/node.py PARAMS; tests check they match).
# The shared run parameters (map_file, lattice_spacing, num_trackers, num_targets, seed, method,
# duration_s, use_sim_time) come from the launcher's params YAML under `/**`.
# Unset array parameters: eta_offsets_rad (-> 0), tracker_initial_poses / target_initial_poses
# (-> random free poses from the seed); give them as flat lists, e.g. [x0, y0, th0, x1, y1, th1].
world:
  ros__parameters:
    cmd_timeout_s: 2.0
    startup_timeout_s: 120.0
    lost_after: 3
    realtime: false
    realtime_rate: 1.0
    progress_period_s: 10.0
    finish_linger_s: 0.5
    plant_substeps: 4
    initial_margin_m: 0.5
    view_distance_m: 1.0
    r_max_m: 2.0
    view_half_angle_deg: 30.0
    visit_rule: ""               # the coordinator's visit rule, recorded in /run/config ("" = its default)
    tracker_start_seed: -1       # -1: tracker starts from seed; >= 0: the same starts for every seed
    target_speed_mps: 0.3
    target_heading_kp: 2.0
    target_heading_kd: 0.1
    target_max_turn_rate_rps: 2.0
    waypoint_tolerance_m: 0.25
    destination_margin_m: 0.5

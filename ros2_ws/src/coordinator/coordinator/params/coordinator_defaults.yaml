# Default parameters of the `coordinator` node (python -m coordinator.node --ros-args
# --params-file <this>), generated from coordinator/node.py PARAMS by scripts/gen_params.py (a test
# keeps it current). The launcher's run YAML sets the shared ones (method, seed, num_trackers,
# num_targets) under /**.
coordinator:
  ros__parameters:
    # Assignment method. [dynamic-ellipsoid | static-ellipsoid | dynamic-voronoi | static-voronoi]
    method: dynamic-ellipsoid
    # Run seed; fixes the first k-center centre.
    seed: 0
    # Number of trackers (topics /tracker_0 .. /tracker_<N-1>). [>= 1]
    num_trackers: 4
    # Number of targets (entries of /targets/poses). [>= 0]
    num_targets: 15
    # Staleness weight of the visit order h = D-hat - w (t_now - t_seen), m/s. [>= 0]
    w_staleness_mps: 8.0
    # Viewing cone radius r_max (m): the coordinator's visit test, the tracker's h_t, recorded by the world in /run/config. [> 0]
    r_max_m: 2.0
    # Viewing cone half opening angle theta/2 (degrees), read and recorded as r_max_m. [(0, 180]]
    view_half_angle_deg: 30.0
    # Which viewing-cone entries count as visits (current = the paper's; coordinator; recorded by the world). [current | assigned | any]
    visit_rule: any
    # A tracker without odometry for longer than this (sim s) is not live. [>= 0]
    odom_timeout_s: 0.5
    # Wall seconds to wait for the odometry of trackers live at the previous tick. [>= 0]
    odom_grace_s: 0.2

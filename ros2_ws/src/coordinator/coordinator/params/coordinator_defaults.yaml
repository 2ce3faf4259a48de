# Default parameters of the `coordinator` node (python -m coordinator.node --ros-args --params-file <this>).
# The launcher's run YAML sets the shared ones (method, seed, num_trackers, num_targets) under /**.
coordinator:
  ros__parameters:
    method: dynamic-ellipsoid     # dynamic-ellipsoid | static-ellipsoid | static-voronoi | dynamic-voronoi
    seed: 0                       # fixes the first k-center centre (static methods)
    num_trackers: 4
    num_targets: 15
    w_staleness_mps: 8.0          # visit order h = D-hat - w (t_now - t_seen); authors: 1 m per 0.125 s tick
    r_max_m: 2.0                  # viewing cone radius
    view_half_angle_deg: 30.0     # viewing cone half opening angle
    visit_rule: any               # which cone entries count: current (paper) | assigned | any
    odom_timeout_s: 0.5           # sim seconds without odometry before a tracker is not live
    odom_grace_s: 0.2             # wall seconds to wait for odometry of trackers live at the previous tick

"""Message conversion for every topic of the contract (docs/architecture.md §4).

One module per topic group; nodes call these and never build messages by hand:
  qos              QoS profiles (latched, lockstep, reliable)
  sim_time         ticks <-> stamps / Clock
  map_msgs         /map/obstacles, /map/ellipsoids, /map/graph
  world_msgs       /targets/*, /tracker_<i>/odom, /tracker_<i>/cmd_accel, /run/config
  coordinator_msgs /coordinator/assignments, /tracker_<i>/assignment, /coordinator/visits, /coordinator/partition
  tracker_msgs     /tracker_<i>/plan, /tracker_<i>/mpc_stats
"""

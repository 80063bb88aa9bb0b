# bag_player: `ar-tracking launch` graph entry or `bag_player --ros-args --params-file params/bag_player.yaml -p bag:=BAG`
bag_player:
  ros__parameters:
    bag: ''                     # required: rosbag2 folder, .db3 or .mcap
    rate: 1.0                   # 0 = as fast as every subscriber acknowledges
    loop: false
    start_offset_s: 0.0
    duration_s: 0.0             # 0 = to the end
    topics: []                  # topics to play (wildcards); [] = all
    exclude: []                 # topics not to play (wildcards)
    clock_hz: 0.0               # > 0 publishes rosgraph_msgs/Clock for use_sim_time nodes
    wait_for_subscribers_s: 0.0
    ack_timeout_s: 10.0
    qos_overrides_path: ''
    start_paused: false
    exit_when_done: false       # in a one-process graph, true would end the whole graph
    diagnostics_period_s: 1.0

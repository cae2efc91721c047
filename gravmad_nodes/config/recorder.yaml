# Recorder node (gravmad_nodes.recorder_node): every topic into a bag (an MCAP file, ROS 2 profile).
/**:
  ros__parameters:
    output: ""                        # the bag to write, FILE.mcap (must not exist); gravmad-bringup --record sets it
    discovery_period_s: 0.5           # s between looks for new topics

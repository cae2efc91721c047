# Sim bridge node (sim_bridge.bridge_node). Keyed by /** so it applies under any namespace.
/**:
  ros__parameters:
    task: ""                  # build this task at start ("" = table and robot only); see gravmad-sim list
    variation: 0
    seed: 0
    cameras: ["front"]        # world cameras: front, left_shoulder, right_shoulder, wrist
    camera_namespaces: ["camera"]   # one per camera: /<ns>/color/image_raw, ...
    image_size: 256           # pixels, square
    base_frame: panda_link0
    arm_command_topic: /panda_arm_controller/joint_trajectory
    gripper_command_topic: /panda_gripper_controller/joint_trajectory
    real_time_factor: 0.0     # 0: as fast as the graph consumes it (moving: back to back; at rest: real time); else simulated s per wall s
    camera_rate_hz: 5.0       # <= 20 (the control rate), simulated time (on demand: at rest, wall time; 1 Hz simulated while moving)
    joint_state_rate_hz: 20.0 # <= 20
    depth_encoding: 16UC1     # 16UC1 millimetres (RealSense) or 32FC1 metres
    publish_obstacles: true   # ground truth on ~/obstacles (MarkerArray) at the camera rate
    publish_ground_truth: true  # the task objects on ~/ground_truth (SceneContext) at the camera rate

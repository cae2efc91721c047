# Executor node (gravmad_nodes.executor_node): the execute_keypose action server.
# The waits on the world (arrival, gripper, input) count the node's clock: in simulation
# gravmad-bringup and sim.launch.py add use_sim_time:=true (the sim bridge's /clock), so a slow
# simulation is waited for; on a real robot it is the system time. Not set here: this file
# serves both.
/**:
  ros__parameters:
    arm_command_topic: /panda_arm_controller/joint_trajectory
    gripper_command_topic: /panda_gripper_controller/joint_trajectory
    camera_namespace: camera          # depth, camera_info and pose under /<ns>/...
    obstacles_topic: /sim_bridge/obstacles
    base_frame: panda_link0
    scene_source: pointcloud          # pointcloud | ground_truth (simulation) | none (table only)
    goal_tolerance_rad: 0.05          # arrival: every joint this close to the trajectory's end (franka_ros)
    arrival_timeout_s: 3.0            # s (node clock) after the trajectory's duration
    gripper_timeout_s: 2.0            # s (node clock) for the fingers to settle
    input_timeout_s: 2.0              # s (node clock) waiting for fresh joint states / a fresh depth frame
    stall_timeout_s: 10.0             # wall s without the clock advancing: "the simulator stalled"
    planning_time_s: 5.0              # wall s, cap on one RRTConnect search
    velocity_scale: 1.0               # (0.01, 1], of the Panda's joint velocity limits
    collision_margin: 0.005           # m, clearance kept from obstacles
    voxel_size: 0.02                  # m, point cloud -> box obstacles
    target_clearance: 0.05            # m, cleared around the grasp target and the hand there
    robot_padding: 0.03               # m, points this close to the robot's links are the robot
    seed: 0                           # planning seed of the first goal; +1 per goal

# Camera pose node (gravmad_nodes.camera_pose_node), real robot only: the hand-eye calibration
# of the camera's colour optical frame in the robot base frame. Replace with your calibration.
/**:
  ros__parameters:
    camera_namespace: camera
    base_frame: panda_link0
    position: [1.15, 0.0, 0.8]                          # m (the simulated front camera)
    orientation: [0.6515, 0.6515, -0.2749, -0.2749]     # xyzw: the simulated front camera's pose

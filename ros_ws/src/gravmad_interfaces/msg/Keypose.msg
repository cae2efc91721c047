# An end-effector keypose: the pose of the grasp-target frame (panda_grasptarget, 0.105 m
# below the hand) in the robot base frame, and the gripper state to take on arrival.

uint8 MOTION_PLAN=0               # collision-free joint-space plan (OMPL RRTConnect)
uint8 MOTION_LINEAR=1             # straight Cartesian line (approach, push, retreat)

std_msgs/Header header            # frame_id: the base frame (empty = the base frame); stamp: the camera frame
                                  # it was made from (the executor plans on it or a later one; zero = one
                                  # received after the goal)
geometry_msgs/Pose pose           # position m, orientation unit quaternion, base frame
float32 gripper_open              # 1 open .. 0 closed, applied after arrival
bool ignore_collisions            # plan against the robot and the table only
uint8 motion

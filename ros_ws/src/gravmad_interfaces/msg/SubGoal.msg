# One sub-goal of the planner/composer (paper: g_pos with the gripper openness before and
# at the sub-goal, and its text). The position is in the robot base frame, metres.

geometry_msgs/Point position      # g_pos, base frame, m
float32 gripper_open_initial      # openness while approaching: 1 open .. 0 closed
float32 gripper_open_target       # openness at the sub-goal: 1 open .. 0 closed
string text                       # e.g. "grasp the top drawer handle"
string action                     # the composer skill: press, grasp, place_on, place_in, pull_open, ...
string object                     # the context object acted on (a DetectedObject name)
string reference                  # the other object the skill needs; empty when none
bool holding_after                # an object is held once the sub-goal is reached (progress tracking)

# The scene context of one instruction: the task-relevant objects the detector found.
# header.stamp: the camera frame it was detected on; header.frame_id: the base frame.

std_msgs/Header header
string instruction
DetectedObject[] objects
float64 table_height              # m, z of the table top in the base frame

# One task-relevant object of the scene context (paper: the detector's output per mark).
# Positions and extents are in the robot base frame (REP-103), metres.

string name                       # e.g. "red button", "cabinet/drawer_top_handle"
int32 mark_id                     # Set-of-Mark number drawn on the image; -1 when none
geometry_msgs/Point position      # centre, base frame, m
geometry_msgs/Vector3 extent      # axis-aligned size, base frame, m
string color                      # colour name; empty when unknown
float32 score                     # detection confidence 0..1; 1 for ground truth
string kind                       # vocabulary noun ("button", "handle", ...); empty when unknown
diagnostic_msgs/KeyValue[] attributes  # what reasoning needs, e.g. placement=bottom, category=meat
geometry_msgs/Vector3 axis        # unit horizontal long axis when the detector measured one; zero when not

# The target's state after one camera frame (people_and_distance ~target_state).
Header header                 # stamp: the camera frame's; frame_id: base_link
int32 target_id               # the target's track id; -1 = none
string state                  # idle | locked | occluded | ambiguous | searching | lost ("" = no tracking)
string range_cue              # which cue ranged the target: ground | learned_width | calibration_width | pose_held ("" = none)
string safety                 # "" | slow | stop: someone in the robot's path cut the command;
                              # back: someone inside personal space, the robot backs away

# One person in a camera frame, as people_and_distance measured them.
int32 track_id                # the tracker's id; -1 = a detection no track took
float32[4] box_tlwh           # the detector's box in the image: left, top, width, height (px)
float32 score                 # the detector's confidence, 0..1
float32 distance_m            # along the camera's optical axis, d* = w*f/Bx (paper Eq. 5), m
float32 lateral_m             # off the optical axis, left positive (REP 103), m
string region                 # left | middle | right (paper Table 1's regions)
string range_cue              # which cue ranged it: ground (feet row) | learned_width | calibration_width | pose_held
bool is_target                # the person followed
geometry_msgs/Point position  # where the ray through the box centre meets distance_m, in the
                              # header frame of the People message (base_link), m

# What a follow_sim run is (/sim/info, latched): enough to score a recording of it.
string scenario
string description
string controller             # the follower's ~controller: proportional | region
float64 follow_distance_m     # the follower's ~follow_distance_m
float64 focal_length_px       # the simulated camera
int32 width_px
int32 height_px
float64 camera_height_m
float64 camera_rate_hz
float64 duration_s
float64 track_width_m         # the simulated robot's wheel track
int32 target_id               # the SimPerson id the robot is meant to follow

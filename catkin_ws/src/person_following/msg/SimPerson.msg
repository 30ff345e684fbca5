# One person of follow_sim's world in one rendered frame: the truth the metrics score by.
int32 id                      # the cast's id (stable over the run)
string name                   # the cast's name
bool target                   # the person the robot is meant to follow
bool has_box                  # false: nothing of them is in the image (box_tlwh is zeros)
float32[4] box_tlwh           # their true box in the image: left, top, width, height (px)
float32 visible               # the share of their body not hidden by others or the image edge, 0..1
bool in_view                  # inside the camera's field of view and range

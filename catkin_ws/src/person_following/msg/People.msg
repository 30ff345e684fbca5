# Everyone people_and_distance saw in one frame: the target first.
Header header                 # stamp: the camera frame's; frame_id: the frame of each position (base_link)
Person[] people

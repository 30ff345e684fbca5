# Written by `rosrun person_following calibrate`: f = a*d/h (paper Eq. 4)
# with a = median reference box width (px), d = reference distance,
# h = the person's real width. camera_height_m / camera_pitch_deg (down
# positive), if present, range people by their feet row (ranging/ground.py).
# Read by people_and_distance _calibration:=
focal_length_px: 418.781
person_width_m: 0.5486
reference_distance_m: 1.143
image_width_px: 640
image_height_px: 480
silhouette_per_box: 0.806
reference_box_widths_px:
- 195.0
- 207.0
- 197.0
- 201.0
- 205.0
reference_silhouette_widths_px:
- 164.7
- 162.0
- 161.3
- 161.9
- 163.8

focal_length_px: 600.0
person_width_m: 0.406
reference_distance_m: 1.143
image_width_px: 640
image_height_px: 480

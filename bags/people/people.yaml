# Written by bags/make_bags.py. width_m = YOLO box width (px) at the reference
# distance * reference_distance_m / focal_length_px: the person's real width
# for the paper's Eq. 4/5. height_m is assumed (see SOURCES.md).
camera:
  focal_length_px: 450.0
  width_px: 640
  height_px: 480
  height_m: 1.4
reference_distance_m: 1.143
target: woman_blue
people:
  woman_blue:
    file: woman_blue.png
    height_m: 1.65
    width_m: 0.5486
    reference_box_width_px: 216
    reference_score: 0.966
    silhouette_width_m: 0.4851
  man_grey:
    file: man_grey.png
    height_m: 1.78
    width_m: 0.4648
    reference_box_width_px: 183
    reference_score: 0.578
    silhouette_width_m: 0.5385
  woman_red:
    file: woman_red.png
    height_m: 1.65
    width_m: 0.5156
    reference_box_width_px: 203
    reference_score: 0.944
    silhouette_width_m: 0.4851
  man_ball:
    file: man_ball.png
    height_m: 1.78
    width_m: 0.4496
    reference_box_width_px: 177
    reference_score: 0.73
    silhouette_width_m: 0.668

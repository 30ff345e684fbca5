# Defaults of `rosrun person_following follow_sim` (the closed-loop simulator). Every
# parameter is private (~name); override it as _name:=value. The node validates every
# value, logs the resolved set once, and a bad value stops it with a message naming it.

# --- the run ---
scenario: straight_away     # straight_away | turn | zig_zag | stop_and_go | crossing | occlusion | stop_in_front
duration_s: 0.0             # sim seconds to run after the chain is live; 0 = the scenario's own length
startup_timeout_s: 90.0     # wait this long for wheel speeds on wheel_topic and the follower's first
                            # ~target_state (model loading on a busy machine), else exit 1

# --- the camera (the model itself, f, size and lens height, comes from people_yaml's camera) ---
camera_rate_hz: 15.0        # frames per second, 10..30
jpeg_quality: 76            # as the bags
brightness_jitter: 0.03     # +- relative gain per frame (auto-exposure flicker), as the bags
background_blur_px: 1.6     # Gaussian sigma of the background's webcam softness, as the bags
pan_background: true        # true = the background photo hangs as a wall 10 m around the start (4 copies,
                            # every other mirrored) seen from the robot's pose: it pans as the robot turns
                            # and grows as it drives on; false = the fixed photo behind every frame
back_views: true            # true = people walking away from the camera are drawn from behind (their
                            # front cut-out mirrored and darkened, the head darker: not a real back photo)
seed: 20240                 # flicker and noise draws; equal seeds give equal frames for equal poses

# --- files ("" = the repository's own) ---
people_yaml: ""             # cast and camera model; "" = bags/people/people.yaml
background: ""              # background photo; "" = bags/backgrounds/street.jpg
output_dir: ""              # plot and metrics JSON; "" = results/follow_sim
tag: ""                     # file stem of the outputs; "" = <scenario>_<controller>
plot: true                  # write the top-down trajectory PNG

# --- the rest of the loop ---
image_topic: /camera/image_raw/compressed  # sensor_msgs/CompressedImage published here
wheel_topic: /speed         # geometry_msgs/Vector3Stamped wheel speeds (x left, y right, m/s) from navbot
follow_node: /people_and_distance  # the follower: its ~target_state and ~people are scored,
                                   # its ~controller and ~follow_distance_m are read
navbot_node: /navbot        # its ~track_width_m is read if set, else navbot's config/navbot.yaml default

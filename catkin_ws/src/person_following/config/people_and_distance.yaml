# Defaults of `rosrun person_following people_and_distance`. Every parameter is
# private (~name); override any of them on the command line as _name:=value.
# The node logs the resolved values once at start; a bad value stops it with
# a message that names the parameter.

# --- frame source: a camera/video (like the paper) or a topic (for bags) ---
camera: ""                  # "" = read image_topic; 0, /dev/video0 or a video file = open it with OpenCV
image_topic: /camera/image_raw/compressed  # sensor_msgs/Image (bgr8/rgb8/mono8), or CompressedImage if it ends in /compressed;
                            # with camera set, the frames processed are published here as CompressedImage (for rosbag record)
camera_width_px: 640        # requested capture size when camera is set
camera_height_px: 480
stale_timeout_s: 0.5        # no new frame for this long -> publish a zero Twist (and again each period); at most 10
max_frame_delay_s: 0.0      # > 0: drop a frame arriving this much later than the fastest of the
                            # recent ones (frames a dropped link held back); independent of the
                            # two hosts' clocks. 0 = off (bags replayed slower than real time
                            # look ever later). Two hosts: 0.3 (README "Two machines")

# --- detector (README "Detectors": what each measures, licences, where the weights come from) ---
detector: ssdlite           # ssdlite = a one-class pedestrian SSDLite-MobileNetV2 (onnxruntime), the best
                            # in `make compare`; yolo = the paper's COCO YOLO (backend below: opencv is
                            # the paper's exactly); hog = OpenCV's HOG people detector (baseline)
# --- yolo only: the paper's settings ---
model: ""                   # "" = the bundled YOLOv3-tiny; or a darknet .weights (the paper's yolov4-tiny) or .onnx
model_config: ""            # darknet .cfg of `model`; "" = model path with .cfg
input_size_px: 416          # network input (multiple of 32)
confidence: 0.4             # a detection >= this is "high": it may start a track
track_low_confidence: 0.2   # the detector runs at this threshold; [this, confidence) may only continue a track (ByteTrack)
nms: 0.3
threads: 2                  # inference threads (OpenCV or onnxruntime), 0..64; 0 = the library's choice
backend: onnxruntime        # opencv = cv2.dnn (the paper's, the reference); onnxruntime = the same
                            # network exported to ONNX by this project (~2.5x faster, same boxes);
                            # onnxruntime-int8 = that export int8-quantized (faster, boxes differ a little)
letterbox: false            # onnxruntime only: true = keep the aspect (640x480 -> 416x320 at 416,
                            # faster, boxes shift a few px); false = stretch to square as cv2.dnn does
second_pass: zoom           # ssdlite only: a second look that only adds (or rescores) people the whole-
                            # frame colour pass misses. zoom = the best box too weak to start a track,
                            # standing, looked at again in a square around it at twice the pixels or more,
                            # and in the next frame again where it found someone so (far people: the
                            # bags' man_grey at 3-4 m; ~2x the colour pass alone); tiles = the frame's
                            # two overlapping halves in grey-scale (finds a little less, ~2.8x); grey =
                            # the whole frame in grey-scale (the earlier default, ~1.8x); none = the
                            # colour pass alone (the choice for one core)

# --- distance: d* = w*f/Bx (paper Eq. 5) ---
calibration: ""             # calibration YAML written by `calibrate`; "" = the detector's own:
                            # config/calibration.yaml (yolo), config/calibration_<detector>.yaml.
                            # One with lens_focal_length_px (`calibrate --ground` or
                            # --floor-mark-row), or a camera_info_url, also ranges people by their
                            # feet row, on the mount below (camera_height_m, camera_pitch_deg), and
                            # learns each one's width from it (docs/calibration-and-ranging.md)
focal_length_px: 0.0        # > 0 overrides the calibration file's value (and camera_info_url's)
camera_info_url: ""         # the camera_info YAML cameracalibrator.py writes (file:///path or a path):
                            # its fx replaces the calibration file's focal length (the person width
                            # stays the calibration's), and its fy, cy range feet rows on the mount
                            # (camera_height_m, camera_pitch_deg); with camera set, its CameraInfo goes out
                            # beside the republished frames. "" = the calibration's (Eq. 4).
                            # Missing, unreadable or no focal length: the node stops, naming the file
person_width_m: 0.0         # > 0 overrides the calibration file's person width
pose_width: false           # true = the target's width from her keypoints (MediaPipe pose, in her box):
                            # arms out or held objects do not widen it (posewidth.py); costs ~17-25 ms
                            # per keypoint frame, so the node drops below 30 fps on 2 cores
silhouette_width: auto      # the target's width from her silhouette (the same network's person mask, in
                            # her box): ranges by the body, not the box's padding (distance_sweep 0.04 m
                            # worst mean, the box 0.09 m). auto = when the calibration carries
                            # silhouette_per_box (`calibrate --silhouette`; the shipped SSDLite one does,
                            # YOLO's does not: the paper's pipeline) and pose_width is off; true = required;
                            # false = the box. ~13 ms per network frame
pose_every_n_frames: 3      # with pose_width or silhouette_width: the network runs every this many
                            # frames (1..100)

# --- controller ---
controller: proportional    # proportional (smooth, keeps follow_distance_m) | region (the paper's Table 1)

# --- region controller (paper Table 1); its regions also define "middle" for auto-lock ---
left_bound_px: 200          # box centre left of this: turn left
right_bound_px: -200        # box centre right of this: turn right; negative = image width minus this
backward_below_m: 1.0       # middle region, d* <= this: back up
forward_up_to_m: 5.0        # middle region, d* <= this: go forward; beyond: stop
linear_speed_mps: 0.3       # the paper's code sends 2.0; 0.3 m/s is a safe indoor speed
angular_speed_rps: 0.5      # the paper's code sends 4.0

# --- proportional controller ---
follow_distance_m: 1.5      # distance kept from the target
distance_deadband_m: 0.1    # no linear speed within this of follow_distance_m
max_follow_distance_m: 5.0  # beyond this do not drive forward (the paper stops beyond 5 m)
linear_gain_per_s: 2.0      # m/s per m of distance error (on top of the feed-forward below)
angular_gain_per_s: 1.5     # rad/s per rad of bearing (bearing = atan(offset px / focal px))
turn_in_place_rad: 0.5      # forward speed fades to 0 as |bearing| reaches this: turn first
max_linear_mps: 0.6         # navbot's and the firmware's limit: 0.1 m/s over a 0.5 m/s walker to catch up
max_reverse_mps: 0.2
max_angular_rps: 0.8
max_linear_accel_mps2: 1.5  # limits speeding up only: stopping and braking are immediate
max_angular_accel_rps2: 2.0
feedforward_gain: 1.0       # share of the target's own speed (~target_speed_window_s) driven at, so
                            # the robot keeps pace without lagging by speed/gain; 0 = none. Never
                            # backward, at most max_linear_mps
feedforward_fade_m: 0.3     # the feed-forward fades to 0 as the target comes this much nearer than
                            # follow_distance_m (a sudden stop in front of the robot)
moving_speed_mps: 0.1       # the target walks faster than this: moving_deadband_m replaces
moving_deadband_m: 0.02     # distance_deadband_m (a deadband behind a walker is a steady lag)

# --- everyone is an obstacle (both controllers; our addition to the paper) ---
personal_space_m: 0.8       # never drive at anyone in the path nearer than this (target or not); 0 = off
robot_width_m: 0.3          # the robot's width; its path is this plus path_margin_m either side
path_margin_m: 0.25         # a person whose centre is inside the path is in the way (0.25 ~ their half width)
safety_lookahead_s: 1.0     # the path and every person's motion are predicted this far ahead at the
                            # commanded speed: the robot slows as someone nears the line, stops at it,
                            # turns in place if nobody is within turn_clearance_m, resumes when clear
turn_clearance_m: 0.35
give_way_mps: 0.15          # while following, someone in the path nearer than personal_space_m makes the
                            # robot back straight away this fast until they are not (0 = stop only)
camera_height_m: 1.4        # lens above the floor (0-3 m), the mount's one number: the TF's, the feet
                            # row's range's, and, with safety_person_height_m, a box cut by the image's
safety_person_height_m: 1.55  # side (Eq. 5 reads it too far) also gets a distance from its top row; the
                            # nearer one counts (a taller person reads nearer: the safe side)
safety_reaction_s: 0.5      # frame to wheels (detector, serial, motor PID): the robot drives on this long
                            # at its measured speed before a cut acts, so the check starts from there
safety_others_width_ratio: 0.75  # everyone but the target is ranged as if this much narrower than the
                            # calibrated width: Eq. 5 reads a narrower person farther than they are
                            # (a 0.3 m child 35 % too far against 0.406 m); nearer is the safe side

# --- tracking and the target ---
target_policy: lock         # lock = follow one chosen person (auto-lock below, or ~select); nearest = the
                            # paper's: the widest box of each frame, no identity (needs controller: region)
track_lost_frames: 30       # frames an unseen track is kept (predicted) before it is forgotten
lock_time_s: 1.0            # auto-lock on a person in the middle region, in range, for this long
lock_min_distance_m: 0.5    # auto-lock range
lock_max_distance_m: 4.0
occluded_timeout_s: 1.0     # target unseen (stopped, "occluded") this long -> "searching"
search_time_s: 3.0          # "searching" this long -> "lost" (stays stopped)
search_turn_rps: 0.3        # while searching, turn toward the side it left by (0 = do not turn)
accept_similarity: 0.55     # appearance (0..1) the target's own track must keep, else refused
reacquire_similarity: 0.75  # appearance another track needs to be taken as the target
target_memory_s: 60.0       # a restarted node (crash, systemd, roscore restart) that finds its target's
                            # looks saved this recently starts "lost" and re-acquires only her (0 = off)
target_memory_file: ''      # where they are kept; '' = $ROS_HOME/person_following/<node>_<master port>.npz
distance_time_constant_s: 0.3  # low-pass of the target's distance
target_speed_window_s: 0.8  # the target's speed along the camera axis: least-squares slope of her
                            # distance plus the robot's travel over this many seconds of frames
robot_speed_topic: /odom    # nav_msgs/Odometry whose twist.linear.x is the robot's measured forward
                            # speed (navbot's), averaged between frame stamps; "" or not measured
                            # around a frame (none up to 0.5 s before it) = the last commanded speed

# --- output ---
annotate: true              # draw ~annotated (only while it has subscribers)
marker_lifetime_s: 0.5      # ~markers (visualization_msgs/MarkerArray) vanish this long after their frame

# --- where the camera sits on the robot: the static TF base_frame -> camera_frame -> camera_optical_frame
# (REP 103), from camera_height_m above and these; ~target, ~people and ~markers are in base_frame ---
base_frame: base_link       # the robot's body frame (navbot's ~base_frame): the floor below the wheel axle
camera_frame: camera_link   # the camera's body frame (x forward along the optical axis, z up)
camera_optical_frame: camera_optical_frame  # z forward, x right, y down: the frames' and CameraInfo's frame_id
camera_forward_m: 0.0       # the lens ahead of the wheel axle, m (|x| <= 2)
camera_pitch_deg: 0.0       # the optical axis below the horizontal, degrees (positive down, |x| <= 60)

# --- operator station inputs (/estop, /operator/mode, /operator/cmd_vel; see arbitration.py) ---
manual_timeout_s: 0.3       # a manual command older than this gives up its priority (a dead-man: in
                            # manual mode the robot then stops); /estop (latched Bool) masks everything

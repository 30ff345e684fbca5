# Defaults of `rosrun person_following people_and_distance`. Every parameter is
# private (~name); override any of them on the command line as _name:=value.
# The node logs the resolved values once at start; a bad value stops it with
# a message that names the parameter.

# --- frame source: a camera/video (like the paper) or a topic (for bags) ---
camera: ""                  # "" = read image_topic; 0, /dev/video0 or a video file = open it with OpenCV
image_topic: /camera/image_raw/compressed  # sensor_msgs/Image (bgr8/rgb8/mono8), or CompressedImage if it ends in /compressed
camera_width_px: 640        # requested capture size when camera is set
camera_height_px: 480
stale_timeout_s: 0.5        # no new frame for this long -> publish a zero Twist (and again each period)

# --- detector: a COCO YOLO through OpenCV DNN (the paper's settings) ---
model: ""                   # "" = the bundled YOLOv3-tiny; or a darknet .weights (the paper's yolov4-tiny) or .onnx
model_config: ""            # darknet .cfg of `model`; "" = model path with .cfg
input_size_px: 416          # network input (multiple of 32)
confidence: 0.4
nms: 0.3
threads: 2                  # OpenCV threads; 0 = OpenCV's choice

# --- distance: d* = w*f/Bx (paper Eq. 5) ---
calibration: ""             # calibration YAML written by `calibrate`; "" = config/calibration.yaml
focal_length_px: 0.0        # > 0 overrides the calibration file's value
person_width_m: 0.0         # > 0 overrides the calibration file's person width

# --- region controller (paper Table 1) ---
left_bound_px: 200          # box centre left of this: turn left
right_bound_px: -200        # box centre right of this: turn right; negative = image width minus this
backward_below_m: 1.0       # middle region, d* <= this: back up
forward_up_to_m: 5.0        # middle region, d* <= this: go forward; beyond: stop
linear_speed_mps: 0.3       # the paper's code sends 2.0; 0.3 m/s is a safe indoor speed
angular_speed_rps: 0.5      # the paper's code sends 4.0

# --- output ---
annotate: true              # draw ~annotated (only while it has subscribers)

# Defaults of `rosrun person_following camera`: the robot's camera as sensor_msgs/CompressedImage
# (JPEG), so that detection can run on another host. Every parameter is private (~name);
# override it as _name:=value. The node validates every value, logs the resolved set once,
# and a bad value stops it with a message naming it.

device: "0"                 # 0 (camera index), /dev/video0, or a video file (played again when it ends)
width_px: 640               # size asked of the camera; frames of another size are resized to it
height_px: 480
rate_hz: 15.0               # frames published per second at most (a file is played at this rate)
jpeg_quality: 80            # 1..100; 80: ~28 KB per 640x480 frame of the bags, 3.4 Mbit/s at 15 Hz (README "Two machines")
topic: /camera/image_raw/compressed  # published here (must end in /compressed)
frame_id: camera_optical_frame  # header.frame_id of every frame and its CameraInfo (REP 103's optical
                            # frame: people_and_distance broadcasts base_link -> camera_link -> it)
camera_info_url: ""         # the camera_info YAML cameracalibrator.py writes (file:///path or a path):
                            # its sensor_msgs/CameraInfo goes out on <topic's namespace>/camera_info
                            # beside every frame, same stamp and frame_id. "" = none. Missing,
                            # unreadable or no focal length: the node stops with the file named

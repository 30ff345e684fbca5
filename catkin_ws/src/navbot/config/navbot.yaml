# Defaults of the navbot node's private parameters (rosrun navbot navbot _name:=value).
# Every parameter is documented here once; the node reads this file for its defaults,
# validates every value and stops with a message naming the first bad one.

# Serial device of the Arduino Mega (a pty path such as /tmp/ttyMEGA for mega_sim).
port: /dev/ttyACM0
# Serial speed, bits/s; must match the firmware (rosserial's default is 57600).
baud: 57600
# |linear| components of /cmd_vel are clamped to this before relaying, m/s
# (the firmware clamps to MAX_LINEAR_MPS in arduino/navbot/config.h as well).
max_linear_mps: 0.6
# |angular| components of /cmd_vel are clamped to this before relaying, rad/s
# (firmware: MAX_ANGULAR_RADPS).
max_angular_rps: 2.0
# No frame from a synced device for this long means sync is lost: topics are requested
# again, s. A quiet device sends only time requests (ros_lib every 2.5 s, our firmware
# every 5 s, though it also publishes speed at 20 Hz), so keep it above that period.
sync_timeout_s: 6.0
# While the port is missing or failing, the node retries opening it this often, s.
reconnect_period_s: 1.0
# frame_id of /odom (the fixed odometry frame).
odom_frame: odom
# child_frame_id of /odom (the robot body frame: the floor below the wheel-axle midpoint).
base_frame: base_link
# true: broadcast TF odom_frame -> base_frame from the same pose and stamp as each /odom
# message (turn off when something else, e.g. a localisation filter, broadcasts it).
publish_tf: true
# Distance between the two drive wheels' contact points, m (2 x the firmware's
# wheel offset from the centre; a unit test checks it against arduino/navbot/config.h).
track_width_m: 0.215
# Top speed of a wheel as the firmware drives it, m/s (MAX_WHEEL_SPEED_MPS in
# arduino/navbot/config.h; a unit test checks they agree). A reported wheel speed beyond
# twice this is corruption that passed the 8-bit checksum: dropped, counted, not in /odom.
max_wheel_speed_mps: 0.8
# No fresh valid /cmd_vel for this long -> navbot sends zero itself and holds zero until a
# fresh command comes (it never repeats an old one), s. Below the firmware's own 300 ms
# watchdog (CMD_TIMEOUT_MS), so a cut ROS link stops the wheels within about 0.3 s;
# the controller must publish faster than this (people_and_distance: every frame).
cmd_timeout_s: 0.25
# "" = off. A topic (e.g. /people_and_distance/cmd_stamped, geometry_msgs/TwistStamped)
# whose header stamps are the camera frames (stamped on this host) that the controller has
# answered: /cmd_vel is then obeyed only while the newest of them is fresh (below), so
# after a link outage no command held back in a TCP buffer, or computed from an old frame,
# moves the robot (README "Two machines"). Needs a live camera stamped on this host.
frame_stamp_topic: ""
# With frame_stamp_topic: /cmd_vel is refused while the newest answered frame is older
# than this on this host's clock, s. Above one frame period plus the frame-to-command
# latency (p95 ~0.05 s quiet, up to ~0.3 s on a 2-core machine at load 10).
max_frame_age_s: 0.5

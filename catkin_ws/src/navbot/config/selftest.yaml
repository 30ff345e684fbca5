# Defaults of `rosrun navbot selftest` (override as _name:=value). Every parameter is
# documented here once; the self-test validates each and stops with a message naming a bad
# one. It needs no roscore and no navbot node: it talks to the board's port itself.

# Serial device of the Arduino Mega (a pty path such as /tmp/ttyMEGA for mega_sim).
port: /dev/ttyACM0
# Serial speed, bits/s; must equal SERIAL_BAUD in arduino/navbot/config.h.
baud: 57600
# Wheel speeds each wheel is run at, forward and back, m/s (each 0 < s <= 0.3).
speeds_mps: [0.1, 0.2, 0.3]
# How long each run lasts, s (0.5..3). The fastest forward run is the PID step response.
run_s: 1.5
# true: one speed (0.2 m/s) and 1 s runs, about 10 s in all (what the tests use).
quick: false
# 0: wheels off the ground (the wiring test). > 0: on the floor, the robot drives straight
# ahead until its encoders say it went this far (m, at most 3), stops, and asks how far it
# really went (tape measure): ticks per metre measured, against TICKS_PER_M.
floor_distance_m: 0.0
# Where the step-response plot goes (PNG); empty: no plot.
plot: selftest_step_response.png
# true: when the board alone cannot tell two faults apart (motor leads vs encoder A/B, dead
# motor vs dead encoder, motors vs encoders crossed), drive the wheel again and ask on stdin
# what the builder saw. false: never ask; the verdict names both possible fixes.
ask: true
# The firmware's config.h the board was built from; empty: this repository's
# arduino/navbot/config.h.
config_h: ""
# Give up when no rosserial device answers within this long, s.
connect_timeout_s: 8.0

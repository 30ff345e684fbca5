# Defaults of `rosrun operator_station operator_station` (private parameters, _name:=value).
# Every parameter is documented here once; a bad value stops the node naming it.

# Address to serve on. 127.0.0.1 (the default) is reachable from this machine only, over
# plain http (or an SSH tunnel to it); 0.0.0.0 or an interface's address serves the network,
# always over https (wss for the sockets) and behind the token.
host: 127.0.0.1
port: 8080
# The https certificate and its key (PEM files). "" = the station makes its own on first
# start, for the addresses it serves, and keeps it under $ROS_HOME/operator_station/; it
# prints the certificate's SHA-256 fingerprint beside the URL, to compare with the
# browser's before accepting it once. Given, they serve loopback over https too.
certfile: ""
keyfile: ""
# Access token. "" = a random one is generated and printed once at start, in the URL
# to open (http://HOST:PORT/#token=...). Every data or command request needs it.
token: ""
# JPEG quality (1-100) of the video frames, and their highest rate per client, frames/s.
jpeg_quality: 70
max_fps: 15.0
# Manual driving: a held key commands these speeds (m/s forward, rad/s turning).
manual_max_linear_mps: 0.3
manual_max_angular_rps: 0.8
# Robot-side dead-man: the page repeats the held keys every 1/20 s; when nothing has come
# for this long (network lost, browser frozen; a closed tab stops at once) the manual command
# drops to zero, s. Five repeats may be lost; the relay and the wheels' braking take the rest
# of the 0.5 s the robot has to stop in.
manual_timeout_s: 0.25
# Rate of /operator/cmd_vel while a key is held, Hz.
command_rate_hz: 20.0
# Rate of the state pushed to each page, Hz.
state_rate_hz: 10.0
# Namespace of the follower node (its ~select, ~release, ~target_state, ~annotated ...).
follower: /people_and_distance
# No /speed message for this long: the board's link (navbot) is shown as down, s.
link_timeout_s: 0.5

# The call (docs/operator-station.md): video and two-way sound over WebRTC, signalled on
# the page's authenticated control socket. false = the page shows the JPEG stream only.
webrtc: true
# STUN/TURN servers for calls across NATs: a list of URLs ("stun:host:3478") or of
# {urls: [...], username: ..., credential: ...}. [] (the default) = host candidates only:
# the robot calls out to nobody, which works on a LAN and between machines that route.
ice_servers: []
# The call's video: the highest rate the annotated view is encoded at, for every call
# together, frames/s. 30 = the camera's; 15 halves what the calls cost the robot's CPU.
call_max_fps: 30.0
# The robot's microphone and speaker: ALSA device names, or a file path (starting with /
# or .) standing in for either: a sound file played in a loop as the microphone, a WAV
# written afresh by each call as the speaker. "" = none. audio_in "echo" sends the page's
# own sound back (a sound check). A device that cannot open is logged once and the call
# goes on without that sound.
audio_in: default
audio_out: default
# At most this many calls at once (each encodes its own video stream).
max_calls: 4

// The operator page. The access token comes in the URL fragment (#token=...), which the
// browser never sends to a server; this script sends it as a WebSocket subprotocol.
"use strict";

const HASH = new URLSearchParams(location.hash.slice(1));
const TOKEN = HASH.get("token") || "";
const JPEG_ONLY = HASH.get("video") === "jpeg";  // #token=...&video=jpeg: no call
const PROTOCOLS = ["operator", "token." + TOKEN];
const WS = (location.protocol === "https:" ? "wss://" : "ws://") + location.host;
const DRIVE_PERIOD_MS = 50;  // held keys are repeated: the robot stops when they stop coming
const KEYS = {
  ArrowUp: [1, 0], KeyW: [1, 0], ArrowDown: [-1, 0], KeyS: [-1, 0],
  ArrowLeft: [0, 1], KeyA: [0, 1], ArrowRight: [0, -1], KeyD: [0, -1],
};
const $ = (id) => document.getElementById(id);

const CALL_TIMEOUT_MS = 10000;  // no WebRTC connection by then: the JPEG stream instead
const ICE_GATHER_MS = 3000;  // the offer goes with the candidates found by then (no trickle)

// What tests and the benchmark read: frames shown, and stamp -> display latency (JPEG);
// the video in use, the call's state and its frames shown (WebRTC).
window.operator = {
  frames: 0, lastSeq: 0, latencies: [], state: null, errors: [],
  transport: "none", call: "idle", rtcFrames: 0, analyser: null, pc: null, mic: "unknown",
};

let control = null;
const held = new Set();

function send(obj) {
  if (control && control.readyState === WebSocket.OPEN) control.send(JSON.stringify(obj));
}

function axes() {
  let lin = 0, ang = 0;
  for (const k of held) { lin += KEYS[k][0]; ang += KEYS[k][1]; }
  return [Math.max(-1, Math.min(1, lin)), Math.max(-1, Math.min(1, ang))];
}

function driveNow() {
  const [linear, angular] = axes();
  send({ type: "drive", linear, angular });
}

function press(key) {
  if (!(key in KEYS) || held.has(key)) return;
  held.add(key);
  driveNow();
}

function lift(key) {
  if (!held.delete(key)) return;
  driveNow();  // keys up: zero at once (the robot would also time out on its own)
}

setInterval(() => { if (held.size) driveNow(); }, DRIVE_PERIOD_MS);

function connectControl() {
  control = new WebSocket(WS + "/ws/control", PROTOCOLS);
  control.onopen = () => { $("conn").textContent = "connected"; $("conn").className = "badge up"; };
  control.onclose = () => {
    $("conn").textContent = "disconnected"; $("conn").className = "badge down";
    endCall("disconnected");
    setTimeout(connectControl, 1000);
  };
  control.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "state") {
      showState(msg);
      const cfg = msg.call_config;  // only in the first state a socket gets
      if (!cfg) return;
      if (JPEG_ONLY) useJpeg("asked for");
      else if (cfg.enabled) {
        useJpeg("calling");
        startCall(cfg.ice_servers).catch((err) => {
          send({ type: "hangup" });
          endCall("failed: " + err.message);
          useJpeg("WebRTC failed");
        });
      }
      else useJpeg("WebRTC off on the robot");
    } else if (msg.type === "call_answer") answered(msg.sdp);
    else if (msg.type === "call_error") { endCall("refused: " + msg.message); useJpeg("call refused"); }
    else if (msg.type === "error") {
      $("error").textContent = msg.message;
      window.operator.errors.push(msg);
      if (window.operator.errors.length > 50) window.operator.errors.shift();
    } else if (msg.type === "ok") $("error").textContent = "";
  };
}

const fmt = (v, unit, digits = 2) => (v === null || v === undefined ? "-" : v.toFixed(digits) + " " + unit);

function showState(s) {
  window.operator.state = s;
  $("mode").textContent = s.mode;
  $("mode").className = s.mode;
  $("estop").classList.toggle("engaged", s.estop);
  $("target").textContent = (s.target.id >= 0 ? "#" + s.target.id + " " : "") + s.target.state;
  $("distance").textContent = fmt(s.distance_m, "m");
  $("cmd").textContent = fmt(s.cmd.linear_mps, "m/s") + "  " + fmt(s.cmd.angular_rps, "rad/s");
  $("wheels").textContent = "L " + fmt(s.wheels.left_mps, "") + " R " + fmt(s.wheels.right_mps, "m/s");
  $("detector").textContent = s.detector.fps.toFixed(1) + " fps, " + fmt(s.detector.latency_ms, "ms", 0);
  $("link").textContent = s.link_up ? "board up" : "board down";
  $("link").className = "badge " + (s.link_up ? "up" : "down");
}

let jpegSocket = null;

function showTransport(name, why) {
  window.operator.transport = name;
  $("transport").textContent = "video: " + (name === "webrtc" ? "WebRTC" : "JPEG") + (why ? " (" + why + ")" : "");
  $("transport").className = "badge " + (name === "webrtc" ? "up" : "");
  $("video").hidden = name === "webrtc";
  $("rtcvideo").hidden = name !== "webrtc";
}

function useJpeg(why) {
  showTransport("jpeg", why);
  if (!jpegSocket) connectVideo();
}

function stopJpeg() {
  if (!jpegSocket) return;
  const sock = jpegSocket;
  jpegSocket = null;
  sock.close();
}

// --- The call: the robot's view and sound in, this page's microphone out (WebRTC). ---
let pc = null;
let mic = null;  // this page's microphone track, or null (none, or refused)
let talking = false;
let callTimer = null;
let audioCtx = null;
let robotGain = null;

function micOn() {
  if (mic) mic.enabled = talking || $("micopen").checked;
}

function setCallState(text) {
  window.operator.call = text;
  $("callstat").textContent = "call: " + text;
}

function endCall(why) {
  clearTimeout(callTimer);
  if (pc) { pc.close(); pc = null; window.operator.pc = null; }
  if (mic) { mic.stop(); mic = null; }
  setCallState(why);
}

async function startCall(iceServers) {
  endCall("calling");
  const conn = new RTCPeerConnection({ iceServers });
  pc = conn;
  window.operator.pc = conn;
  callTimer = setTimeout(() => {
    if (pc !== conn) return;
    send({ type: "hangup" });
    endCall("no connection");
    useJpeg("WebRTC did not connect");
  }, CALL_TIMEOUT_MS);
  conn.addTransceiver("video", { direction: "recvonly" });
  // The microphone joins when the browser grants it (a hidden tab may wait): the call
  // does not wait for it, and goes on listening only if there is none.
  const voice = conn.addTransceiver("audio", { direction: "sendrecv" });
  openMicrophone(conn, voice);
  conn.ontrack = (ev) => {
    if (ev.track.kind === "video") $("rtcvideo").srcObject = new MediaStream([ev.track]);
    else hearRobot(new MediaStream([ev.track]));
  };
  conn.onconnectionstatechange = () => {
    if (pc !== conn) return;
    setCallState(conn.connectionState);
    if (conn.connectionState === "connected") {
      clearTimeout(callTimer);
      stopJpeg();
      showTransport("webrtc");
    } else if (conn.connectionState === "failed") {
      send({ type: "hangup" });
      endCall("failed");
      useJpeg("WebRTC failed");
    }
  };
  await conn.setLocalDescription(await conn.createOffer());
  await new Promise((done) => {
    if (conn.iceGatheringState === "complete") return done();
    conn.addEventListener("icegatheringstatechange", () => {
      if (conn.iceGatheringState === "complete") done();
    });
    setTimeout(done, ICE_GATHER_MS);
  });
  if (pc !== conn) return;
  send({ type: "call", sdp: conn.localDescription.sdp });
}

// The microphone: only a secure origin (https, or this machine) gets one. Without it the
// call goes on, listening only; the talk controls say why, and so does the robot's state.
function micStatus(status) {
  window.operator.mic = status;
  const off = status !== "on";
  $("talk").disabled = off;
  $("micopen").disabled = off;
  $("micwhy").textContent = off ? status : "";
  $("talk").title = off ? "no talking: " + status : "hold to talk to the person at the robot";
  send({ type: "mic", status });
}

function openMicrophone(conn, voice) {
  if (!window.isSecureContext || !navigator.mediaDevices || !navigator.mediaDevices.getUserMedia) {
    micStatus("microphone needs https");
    return;
  }
  navigator.mediaDevices.getUserMedia({
    // Echo cancellation on (the robot's voice must not come back to it); no noise
    // suppression or gain control, which would fade a steady sound (a machine's hum, a tone).
    audio: { echoCancellation: true, noiseSuppression: false, autoGainControl: false },
    video: false,
  }).then((stream) => {
    const track = stream.getAudioTracks()[0];
    if (pc !== conn || !track) {
      for (const t of stream.getTracks()) t.stop();
      if (!track) micStatus("no microphone");
      return;
    }
    mic = track;
    micOn();
    micStatus("on");
    return voice.sender.replaceTrack(track);
  }).catch((err) => {
    const refused = err && (err.name === "NotAllowedError" || err.name === "SecurityError");
    micStatus(refused ? "refused" : "no microphone");
  });
}

async function answered(sdp) {
  const conn = pc;
  if (!conn) return;
  try {
    await conn.setRemoteDescription({ type: "answer", sdp });
  } catch (err) {
    if (pc !== conn) return;
    send({ type: "hangup" });
    endCall("failed: " + err.message);
    useJpeg("WebRTC failed");
  }
}

// The robot's sound plays through WebAudio: the mute is a gain before the analyser, so
// what the page measures is what the operator hears. (Chromium only pulls a remote
// track's audio into WebAudio while a media element plays it too: #robotaudio, muted.)
function hearRobot(stream) {
  $("robotaudio").srcObject = stream;
  if (!audioCtx) {
    audioCtx = new AudioContext();
    robotGain = audioCtx.createGain();
    const analyser = audioCtx.createAnalyser();
    analyser.fftSize = 4096;
    // No averaging across reads: the level read is the sound now (Chromium smooths per
    // read, so with its default a silenced track took tens of reads to read 0).
    analyser.smoothingTimeConstant = 0;
    robotGain.connect(analyser);
    analyser.connect(audioCtx.destination);
    window.operator.analyser = analyser;
    window.operator.audioRate = audioCtx.sampleRate;
  }
  audioCtx.createMediaStreamSource(stream).connect(robotGain);
  robotGain.gain.value = $("mute").checked ? 0 : 1;
  audioCtx.resume();
}

$("mute").addEventListener("change", () => {
  if (robotGain) robotGain.gain.value = $("mute").checked ? 0 : 1;
});
$("micopen").addEventListener("change", micOn);
$("talk").addEventListener("pointerdown", (ev) => {
  talking = true; $("talk").classList.add("held"); micOn(); ev.preventDefault();
});
for (const end of ["pointerup", "pointerleave", "pointercancel"]) {
  $("talk").addEventListener(end, () => { talking = false; $("talk").classList.remove("held"); micOn(); });
}
// Browsers start sound only after a gesture on the page.
document.addEventListener("pointerdown", () => { if (audioCtx) audioCtx.resume(); });

function countRtcFrames() {
  const v = $("rtcvideo");
  const tick = () => { window.operator.rtcFrames += 1; v.requestVideoFrameCallback(tick); };
  v.requestVideoFrameCallback(tick);
}
countRtcFrames();

function connectVideo() {
  const video = new WebSocket(WS + "/ws/video", PROTOCOLS);
  jpegSocket = video;
  video.binaryType = "arraybuffer";
  let url = null;
  video.onmessage = (ev) => {
    const view = new DataView(ev.data);
    const stampMs = Number(view.getBigUint64(0)) / 1e6;
    const seq = view.getUint32(8);
    const blob = new Blob([new Uint8Array(ev.data, 12)], { type: "image/jpeg" });
    const next = URL.createObjectURL(blob);
    const img = $("video");
    img.onload = () => {
      // Displayed: measure, free the previous frame, ask for the newest one.
      const op = window.operator;
      op.frames += 1;
      op.lastSeq = seq;
      op.latencies.push(Date.now() - stampMs);
      if (op.latencies.length > 1000) op.latencies.shift();
      if (url) URL.revokeObjectURL(url);
      url = next;
      $("videostat").textContent = op.frames + " frames";
      // A frame may finish loading after the call took the video over and closed this socket.
      if (video.readyState === WebSocket.OPEN) video.send("ack");
    };
    img.src = next;
  };
  video.onclose = () => {
    if (jpegSocket !== video) return;  // closed on purpose: the call shows the video
    jpegSocket = null;
    setTimeout(() => { if (window.operator.transport === "jpeg" && !jpegSocket) connectVideo(); }, 1000);
  };
}

function clickOnView(ev, naturalW, naturalH) {
  if (!naturalW) return;
  const rect = ev.currentTarget.getBoundingClientRect();
  const x = (ev.clientX - rect.left) * naturalW / rect.width;
  const y = (ev.clientY - rect.top) * naturalH / rect.height;
  send({ type: "click", x: Math.round(x), y: Math.round(y) });
}
$("video").addEventListener("click", (ev) => clickOnView(ev, ev.currentTarget.naturalWidth, ev.currentTarget.naturalHeight));
$("rtcvideo").addEventListener("click", (ev) => clickOnView(ev, ev.currentTarget.videoWidth, ev.currentTarget.videoHeight));

document.addEventListener("keydown", (ev) => {
  if (ev.code === "Space") { send({ type: "estop" }); ev.preventDefault(); return; }
  const key = ev.code in KEYS ? ev.code : ev.key;
  if (key in KEYS) { press(key); ev.preventDefault(); }
});
document.addEventListener("keyup", (ev) => {
  const key = ev.code in KEYS ? ev.code : ev.key;
  if (key in KEYS) { lift(key); ev.preventDefault(); }
});
// A hidden or unfocused page cannot see key-ups: drop every held key. (The robot does
// not rely on this: it stops on its own when the repeats stop or the socket closes.)
window.addEventListener("blur", () => { for (const k of [...held]) lift(k); });
window.addEventListener("pagehide", () => { held.clear(); driveNow(); });

for (const b of document.querySelectorAll("button.drive")) {
  const key = b.dataset.key;
  b.addEventListener("pointerdown", (ev) => { b.classList.add("held"); press(key); ev.preventDefault(); });
  for (const end of ["pointerup", "pointerleave", "pointercancel"]) {
    b.addEventListener(end, () => { b.classList.remove("held"); lift(key); });
  }
}
$("estop").addEventListener("click", () => send({ type: "estop" }));
$("resume").addEventListener("click", () => send({ type: "resume" }));
$("follow").addEventListener("click", () => send({ type: "mode", mode: "follow" }));
$("release").addEventListener("click", () => send({ type: "release" }));

connectControl();

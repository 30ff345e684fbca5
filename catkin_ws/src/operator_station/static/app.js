// The operator page. The access token comes in the URL fragment (#token=...), which the
// browser never sends to a server; this script sends it as a WebSocket subprotocol.
"use strict";

const TOKEN = new URLSearchParams(location.hash.slice(1)).get("token") || "";
const PROTOCOLS = ["operator", "token." + TOKEN];
const WS = (location.protocol === "https:" ? "wss://" : "ws://") + location.host;
const DRIVE_PERIOD_MS = 50;  // held keys are repeated: the robot stops when they stop coming
const KEYS = {
  ArrowUp: [1, 0], KeyW: [1, 0], ArrowDown: [-1, 0], KeyS: [-1, 0],
  ArrowLeft: [0, 1], KeyA: [0, 1], ArrowRight: [0, -1], KeyD: [0, -1],
};
const $ = (id) => document.getElementById(id);

// What tests and the benchmark read: frames shown, and stamp -> display latency.
window.operator = { frames: 0, lastSeq: 0, latencies: [], state: null, errors: [] };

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
    setTimeout(connectControl, 1000);
  };
  control.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "state") showState(msg);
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

function connectVideo() {
  const video = new WebSocket(WS + "/ws/video", PROTOCOLS);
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
      video.send("ack");
    };
    img.src = next;
  };
  video.onclose = () => setTimeout(connectVideo, 1000);
}

$("video").addEventListener("click", (ev) => {
  const img = ev.currentTarget;
  if (!img.naturalWidth) return;
  const rect = img.getBoundingClientRect();
  const x = (ev.clientX - rect.left) * img.naturalWidth / rect.width;
  const y = (ev.clientY - rect.top) * img.naturalHeight / rect.height;
  send({ type: "click", x: Math.round(x), y: Math.round(y) });
});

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
connectVideo();

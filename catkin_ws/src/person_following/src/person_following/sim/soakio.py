"""What the soak reaches the running chain through: a serial proxy between the simulated Mega
and navbot that corrupts bytes and makes the port vanish, the operator station's control
socket (as a page), and the processes' memory, descriptors and threads. No rospy.
"""

from __future__ import annotations

import asyncio
import json
import os
import random
import select
import threading
import time
import tty
from pathlib import Path

import serial

TOKEN = "soak-operator-token"


CORRUPT_BYTE_P = 0.05
"""In a corruption burst, each byte on the serial line either way is flipped this often."""


SERIAL_BAUD = 57600


IO_CHUNK = 4096


SELECT_S = 0.02


STATION_RETRY_S = 10.0


def station_request(port: int, *messages: dict) -> bool:
    """Send ``messages`` on the station's control socket (then close it, as a page does),
    trying again while the station restarts; False if it never answered."""
    from tornado.httpclient import HTTPClientError
    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    deadline = time.monotonic() + STATION_RETRY_S
    while time.monotonic() < deadline:
        try:
            asyncio.run(asyncio.wait_for(send(port, list(messages)), 5.0))
            return True
        except (TimeoutError, OSError, HTTPClientError, StreamClosedError, WebSocketClosedError):
            time.sleep(0.2)
    return False


async def send(port: int, messages: list[dict], hold_s: float = 0.0) -> None:
    from tornado.httpclient import HTTPRequest
    from tornado.websocket import websocket_connect

    base = f"127.0.0.1:{port}"
    conn = await websocket_connect(
        HTTPRequest(f"ws://{base}/ws/control", headers={"Origin": f"http://{base}"}),
        subprotocols=["operator", "token." + TOKEN],
    )
    try:
        end = time.monotonic() + hold_s
        while True:
            for msg in messages:
                await conn.write_message(json.dumps(msg))
            if time.monotonic() >= end:
                break
            await asyncio.sleep(0.1)  # a held key repeats, as the page does
    finally:
        conn.close()


class SerialProxy:
    """A pty between navbot (``link``) and the simulated Mega: relays both ways, flips bytes
    while ``corrupt``, and vanishes (pty closed, link removed) and comes back."""

    def __init__(self, device_pty: str, link: Path, seed: int) -> None:
        self.link = link
        self.corrupt = False
        self._rng = random.Random(seed)
        self._lock = threading.Lock()
        self._master_fd: int | None = None
        self._slave_fd: int | None = None
        self.device = serial.Serial(device_pty, SERIAL_BAUD, timeout=0)
        self.appear()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def appear(self) -> None:
        with self._lock:
            self._master_fd, self._slave_fd = os.openpty()
            tty.setraw(self._slave_fd)
            self.link.unlink(missing_ok=True)
            self.link.symlink_to(os.ttyname(self._slave_fd))

    def vanish(self) -> None:
        with self._lock:
            self.link.unlink(missing_ok=True)
            for fd in (self._master_fd, self._slave_fd):
                if fd is not None:
                    os.close(fd)
            self._master_fd = self._slave_fd = None

    def _damage(self, data: bytes) -> bytes:
        if not self.corrupt:
            return data
        out = bytearray(data)
        for i in range(len(out)):
            if self._rng.random() < CORRUPT_BYTE_P:
                out[i] ^= self._rng.randrange(1, 256)
        return bytes(out)

    def _run(self) -> None:
        while not self._stop.is_set():
            master = self._master_fd
            fds = [self.device.fd] + ([master] if master is not None else [])
            try:
                ready, _, _ = select.select(fds, [], [], SELECT_S)
            except (OSError, ValueError):  # the pty closed under select: it vanished
                continue
            with self._lock:
                master = self._master_fd
                if master is not None and master in ready:
                    try:
                        data = os.read(master, IO_CHUNK)
                    except OSError:  # EIO while navbot has the pty closed
                        data = b""
                    if data:
                        self.device.write(self._damage(data))
                if self.device.fd in ready:
                    try:
                        data = self.device.read(IO_CHUNK)
                    except serial.SerialException:  # the simulated Mega is gone (shutdown)
                        return
                    if data and master is not None:
                        try:
                            os.write(master, self._damage(data))
                        except OSError:
                            pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.vanish()
        self.device.close()


def proc_sizes(pid: int) -> tuple[int, int, int] | None:
    """(RSS kB, open file descriptors, threads) of ``pid``; None once it is gone."""
    try:
        fields = dict(
            line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
        )
        fds = len(os.listdir(f"/proc/{pid}/fd"))
        return int(fields["VmRSS"].split()[0]), fds, int(fields["Threads"])
    except (OSError, KeyError, ValueError):
        return None


def children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def tree_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())

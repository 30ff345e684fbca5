"""A call through two NATs, relayed by a TURN server (Debian's coturn).

Five network namespaces: the robot (10.80.1.2) behind router A, the operator's chromium
(10.80.2.2) behind router B, both routers masquerading onto a "public" segment
(10.80.0.0/24, a bridge), where coturn listens (10.80.0.3). Router A forwards the
station's https port (as an office router forwards a port to the robot); nothing else
crosses from the public side into either network, so the two hosts' own candidates cannot
reach each other.

- With `_ice_servers` naming coturn (username and credential; `turn:` over UDP and
  `turns:` with coturn's own certificate) the call connects through the relay, with video,
  the robot's tone heard by the page and the page's recorded by the robot while "Hold to
  talk" is held, and the credential is in no log.
- Without it the call fails within the page's 10 s, the page says so, and the JPEG stream
  over wss shows the view instead.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import wait_for
from person_following.testing.twohosts import Host, claim, run
from remote_page import (
    PAGE_TONE_HZ,
    ROBOT_TONE_HZ,
    call_has_video_and_the_robot_s_sound,
    latency_read,
    page_in,
    robot_heard_the_page,
    start_stamped_camera,
)

pytestmark = pytest.mark.ros

ROBOT, ROUTER_A, OPERATOR, ROUTER_B, PUBLIC = "nat-robot", "nat-ra", "nat-op", "nat-rb", "nat-pub"
ROBOT_IP, OPERATOR_IP = "10.80.1.2", "10.80.2.2"
ROUTER_A_WAN, ROUTER_B_WAN, TURN_IP = "10.80.0.1", "10.80.0.2", "10.80.0.3"
PORT, PORT_NO_TURN = 8443, 8444
TURN_USER, TURN_SECRET, REALM = "robot", "turn-secret-4b9d2c", "robot.test"
TOKEN = "nat-test-token-0123456789ab"
CALL_TIMEOUT_S = 10.0  # the page's CALL_TIMEOUT_MS


class Nats:
    """The five namespaces and their links; close() deletes them (and so every link)."""

    def __init__(self) -> None:
        self.made: list[str] = []
        names = (ROBOT, ROUTER_A, OPERATOR, ROUTER_B, PUBLIC)
        claim(names)
        try:
            self._make(names)
        except BaseException:
            self.close()
            raise

    def _make(self, names: tuple[str, ...]) -> None:
        ip = ("ip", "-n")
        for ns in names:
            run("ip", "netns", "add", ns)
            self.made.append(ns)
            run(*ip, ns, "link", "set", "lo", "up")
        run(*ip, PUBLIC, "link", "add", "br0", "type", "bridge")
        run(*ip, PUBLIC, "addr", "add", f"{TURN_IP}/24", "dev", "br0")
        run(*ip, PUBLIC, "link", "set", "br0", "up")
        # The public side drops what is sent to a private address (the hosts' own), as the
        # internet does: a route into a link that goes nowhere. Without one a send fails at
        # once (ENETUNREACH), and coturn closes the allocation that tried it.
        run(*ip, PUBLIC, "link", "add", "void0", "type", "veth", "peer", "void1")
        for end in ("void0", "void1"):
            run(*ip, PUBLIC, "link", "set", end, "up")
        run(*ip, PUBLIC, "route", "add", "default", "dev", "void0")
        for host, router, lan, wan, port in (
            (ROBOT, ROUTER_A, "10.80.1", ROUTER_A_WAN, "pa"),
            (OPERATOR, ROUTER_B, "10.80.2", ROUTER_B_WAN, "pb"),
        ):
            run(*ip, host, "link", "add", "eth0", "type", "veth", "peer", "lan0", "netns", router)
            run(*ip, host, "addr", "add", f"{lan}.2/24", "dev", "eth0")
            run(*ip, host, "link", "set", "eth0", "up")
            run(*ip, host, "route", "add", "default", "via", f"{lan}.1")
            run(*ip, router, "addr", "add", f"{lan}.1/24", "dev", "lan0")
            run(*ip, router, "link", "set", "lan0", "up")
            run(*ip, router, "link", "add", "wan0", "type", "veth", "peer", port, "netns", PUBLIC)
            run(*ip, router, "addr", "add", f"{wan}/24", "dev", "wan0")
            run(*ip, router, "link", "set", "wan0", "up")
            run(*ip, PUBLIC, "link", "set", port, "master", "br0")
            run(*ip, PUBLIC, "link", "set", port, "up")
            ns = ("ip", "netns", "exec", router)
            run(*ns, "sysctl", "-qw", "net.ipv4.ip_forward=1")
            masquerade = ("-t", "nat", "-A", "POSTROUTING", "-o", "wan0", "-j", "MASQUERADE")
            run(*ns, "iptables", *masquerade)
        for port in (PORT, PORT_NO_TURN):  # router A forwards the station's ports, TCP only
            run(
                "ip", "netns", "exec", ROUTER_A,
                "iptables", "-t", "nat", "-A", "PREROUTING", "-i", "wan0", "-p", "tcp",
                "--dport", str(port), "-j", "DNAT", "--to-destination", f"{ROBOT_IP}:{port}",
            )  # fmt: skip

    def close(self) -> None:
        for ns in reversed(self.made):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
        self.made = []


class Rig:
    def __init__(self, tmp: Path) -> None:
        from operator_station import tls
        from operator_station.tones import write_tone

        uri = f"http://{ROBOT_IP}:11311"
        self.robot = Host(ROBOT, ROBOT_IP, uri, tmp / "robot")
        self.operator = Host(OPERATOR, OPERATOR_IP, uri, tmp / "operator")
        self.public = Host(PUBLIC, TURN_IP, uri, tmp / "public")
        self.page_mic = write_tone(tmp / "page_mic.wav", PAGE_TONE_HZ, 10.0)
        self.speaker = tmp / "speaker.wav"
        robot_mic = write_tone(tmp / "robot_mic.wav", ROBOT_TONE_HZ, 10.0)
        turn_cert = tls.own_certificate(tmp / "coturn", [TURN_IP])
        self.public.spawn(
            "coturn",
            [
                "turnserver", "-n", "--no-cli", "--log-file=stdout", "--simple-log", "--verbose",
                f"--listening-ip={TURN_IP}", f"--relay-ip={TURN_IP}",
                "--listening-port=3478", "--tls-listening-port=5349",
                "--lt-cred-mech", f"--user={TURN_USER}:{TURN_SECRET}", f"--realm={REALM}",
                "--allowed-peer-ip=10.80.0.0-10.80.255.255",
                f"--cert={turn_cert.certfile}", f"--pkey={turn_cert.keyfile}",
                f"--userdb={tmp / 'coturn' / 'turndb'}", f"--pidfile={tmp / 'coturn' / 'pid'}",
            ],
        )  # fmt: skip
        self.robot.start_master()
        self.robot.rosrun(
            "people_and_distance", "person_following", "people_and_distance", "_threads:=1"
        )
        ice = json.dumps(
            [
                {
                    "urls": [
                        f"turn:{TURN_IP}:3478?transport=udp",
                        f"turns:{TURN_IP}:5349?transport=tcp",
                    ],
                    "username": TURN_USER,
                    "credential": TURN_SECRET,
                }
            ]
        )
        common = (f"_host:={ROBOT_IP}", f"_token:={TOKEN}", f"_audio_in:={robot_mic}")
        self.robot.rosrun(
            "operator_station",
            "operator_station",
            "operator_station",
            f"_port:={PORT}",
            f"_ice_servers:={ice}",
            f"_audio_out:={self.speaker}",
            *common,
        )
        self.robot.rosrun(
            "station_no_turn",
            "operator_station",
            "operator_station",
            "__name:=operator_station_no_turn",
            f"_port:={PORT_NO_TURN}",
            "_audio_out:=",
            *common,
        )
        for name in ("operator_station", "station_no_turn"):
            wait_for(lambda n=name: "serving on" in self.robot.log(n), 60)
        wait_for(lambda: "Total General servers" in self.public.log("coturn"), 20)
        start_stamped_camera(self.robot)

    def page(self, port: int, *args: str) -> dict:
        url = f"https://{ROUTER_A_WAN}:{port}/#token={TOKEN}"
        return page_in(self.operator, url, self.page_mic, *args)

    def close(self) -> None:
        self.operator.close()
        self.robot.close()
        self.public.close()


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    tmp = tmp_path_factory.mktemp("nat")
    nats = Nats()
    try:
        rig = Rig(tmp)
        try:
            yield rig
        finally:
            rig.close()
    finally:
        nats.close()


def test_the_operator_reaches_the_robot_only_through_router_a_s_forwarded_port(rig: Rig) -> None:
    def connects(ns: str, ip: str, port: int) -> bool:
        probe = f"import socket; socket.create_connection(({ip!r}, {port}), 2).close()"
        argv = ["ip", "netns", "exec", ns, sys.executable, "-c", probe]
        return subprocess.run(argv, capture_output=True, timeout=20).returncode == 0

    assert connects(OPERATOR, ROUTER_A_WAN, PORT)  # the forwarded port
    assert not connects(OPERATOR, ROBOT_IP, PORT)  # the robot's own address: no route
    assert connects(ROBOT, TURN_IP, 5349) and connects(OPERATOR, TURN_IP, 5349)


def test_a_call_through_two_nats_is_relayed_by_turn(rig: Rig) -> None:
    seen = rig.page(PORT, "--talk-s", "3", "--latency-s", "5")
    call_has_video_and_the_robot_s_sound(seen)
    pair = seen["pair"]
    assert "relay" in (pair["local"], pair["remote"]), pair
    assert seen["console_errors"] == [], seen["console_errors"]
    robot_heard_the_page(rig.speaker)
    for name in ("operator_station", "station_no_turn"):
        assert TURN_SECRET not in rig.robot.log(name)
    assert TURN_SECRET not in rig.public.log("coturn")
    print(
        f"through TURN: call set up in {seen['call_setup_s']} s; pair {pair['local']} -> "
        f"{pair['remote']}, {pair['bytes_per_s']:.0f} bytes/s received by the page; "
        + latency_read(seen)
    )


def test_without_turn_the_call_fails_in_time_and_the_page_shows_jpeg(rig: Rig) -> None:
    seen = rig.page(PORT_NO_TURN, "--call-s", str(CALL_TIMEOUT_S + 4))
    assert seen["transport"] == "jpeg" and seen["call"] == "no connection", seen
    assert seen["call_setup_s"] is None
    assert seen["jpeg_frames_2s"] >= 3, seen
    assert seen["console_errors"] == [], seen["console_errors"]

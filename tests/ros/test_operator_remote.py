"""The call from another machine: the robot and the operator's browser on two hosts.

Network namespaces "robot" (10.77.0.1: roscore, people_and_distance on walk.bag,
operator_station serving its address) and "station" (10.77.0.2: Debian's headless
chromium, driven by tests/ros/remote_page.py run inside that namespace, which prints what
the page saw as JSON). The test process only starts things and reads logs and files.

- over https: the station's own certificate (made on first start, its SHA-256 printed
  beside the URL, the one the browser is served), a secure context, the microphone, video,
  the page hearing the robot's 440 Hz tone and the robot recording the page's 880 Hz while
  "Hold to talk" is held, "mute the robot" silencing it, and /cmd_vel zero within 0.5 s of
  the e-stop button and of the page going away while an arrow key drove; the token in no
  URL a log shows but the one printed for the operator (after its "#");
- over http from another host (a TCP relay to a loopback station, as an SSH tunnel's far
  end): no secure context, so no microphone; the call still connects with video and the
  robot's sound, the talk controls are disabled saying why, the robot's state says so, and
  no error reaches the console.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import wait_for
from person_following.testing import twohosts
from person_following.testing.twohosts import Host, TwoHosts
from remote_page import (
    PAGE_TONE_HZ,
    ROBOT_TONE_HZ,
    call_has_video_and_the_robot_s_sound,
    latency_read,
    muted_stopped_and_closed_in_time,
    page_in,
    robot_heard_the_page,
    start_stamped_camera,
)

pytestmark = pytest.mark.ros

TOKEN = "remote-test-token-0123456789"
PORT, TUNNEL_PORT, RELAY_PORT = 8443, 8080, 8081
PROBE = Path(__file__).with_name("remote_page.py")


class Remote:
    def __init__(self, tmp: Path) -> None:
        from operator_station.tones import write_tone

        uri = twohosts.master_uri()
        self.tmp = tmp
        self.robot = Host(twohosts.ROBOT_NS, twohosts.ROBOT_IP, uri, tmp / "robot")
        self.station = Host(twohosts.STATION_NS, twohosts.STATION_IP, uri, tmp / "station")
        self.robot_mic = write_tone(tmp / "robot_mic.wav", ROBOT_TONE_HZ, 10.0)
        self.page_mic = write_tone(tmp / "page_mic.wav", PAGE_TONE_HZ, 10.0)
        self.speaker = tmp / "speaker.wav"
        self.robot.start_master()
        self.robot.rosrun(
            "people_and_distance", "person_following", "people_and_distance", "_threads:=1"
        )
        common = (
            f"_token:={TOKEN}",
            f"_audio_in:={self.robot_mic}",
            f"_audio_out:={self.speaker}",
        )
        self.robot.rosrun(
            "operator_station",
            "operator_station",
            "operator_station",
            f"_host:={twohosts.ROBOT_IP}",
            f"_port:={PORT}",
            *common,
        )
        # The loopback station an SSH tunnel would reach, and the tunnel's far end.
        self.robot.rosrun(
            "tunnel_station",
            "operator_station",
            "operator_station",
            "__name:=operator_station_tunnel",
            f"_port:={TUNNEL_PORT}",
            "_audio_out:=",
            *common[:2],
        )
        self.robot.spawn(
            "relay",
            [
                sys.executable,
                str(PROBE),
                "--relay",
                f"{twohosts.ROBOT_IP}:{RELAY_PORT}",
                f"127.0.0.1:{TUNNEL_PORT}",
            ],
        )
        for name in ("operator_station", "tunnel_station"):
            wait_for(lambda n=name: "serving on" in self.robot.log(n), 60)
        wait_for(lambda: "RELAYING" in self.robot.log("relay"), 20)
        start_stamped_camera(self.robot)

    def page(self, url: str, *args: str) -> dict:
        """What remote_page.py, in the operator's namespace, saw at ``url``."""
        return page_in(self.station, url, self.page_mic, *args)

    def close(self) -> None:
        self.station.close()
        self.robot.close()


@pytest.fixture(scope="module")
def remote(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Remote]:
    tmp = tmp_path_factory.mktemp("remote")
    with TwoHosts():
        rig = Remote(tmp)
        try:
            yield rig
        finally:
            rig.close()


def test_the_station_serves_its_network_address_over_https_with_its_printed_certificate(
    remote: Remote,
) -> None:
    log = remote.robot.log("operator_station")
    url = f"https://{twohosts.ROBOT_IP}:{PORT}/#token={TOKEN}"
    assert f"open {url}" in log
    printed = log.split("certificate SHA-256 ", 1)[1].split()[0]
    cert_dir = remote.robot.tmp / "ros_home" / "operator_station"
    assert (cert_dir / "operator_station.crt").is_file()
    # The loopback station (the tunnel's) stays plain http, and makes no certificate.
    assert f"open http://127.0.0.1:{TUNNEL_PORT}/" in remote.robot.log("tunnel_station")
    seen = remote.page(
        url, "--talk-s", "3", "--mute", "--estop", "--drive-close", "--latency-s", "5"
    )
    assert seen["server_cert_sha256"] == printed
    assert seen["secure"] is True and seen["mic"] == "on" and not seen["talk_disabled"]
    call_has_video_and_the_robot_s_sound(seen)
    assert seen["api_state"]["page_microphones"] == ["on"]
    assert seen["console_errors"] == [], seen["console_errors"]
    muted_stopped_and_closed_in_time(seen)
    print(
        f"https across two hosts: call set up in {seen['call_setup_s']} s; {latency_read(seen)}; "
        f"/cmd_vel zero {seen['estop_stop_s']} s after the e-stop, {seen['tab_close_stop_s']} s "
        "after the driving page went"
    )
    robot_heard_the_page(remote.speaker)
    # The token is in no URL a server logged: only in the one the station prints for the
    # operator, after the "#", which a browser never sends.
    logs = [remote.robot.log("operator_station")]
    logs += [p.read_text() for p in (remote.robot.tmp / "ros_log").rglob("*.log")]
    with_token = [line for text in logs for line in text.splitlines() if TOKEN in line]
    assert with_token and all(
        line.count(TOKEN) == 1 and f"/#token={TOKEN}" in line for line in with_token
    ), with_token


def test_over_http_from_another_host_the_call_goes_on_without_the_microphone_and_says_why(
    remote: Remote,
) -> None:
    url = f"http://{twohosts.ROBOT_IP}:{RELAY_PORT}/#token={TOKEN}"
    seen = remote.page(url)
    assert seen["secure"] is False
    assert seen["mic"] == "microphone needs https"
    assert seen["talk_disabled"] is True
    assert seen["mic_reason_shown"] == "microphone needs https"
    # The call itself: video and the robot's sound, no microphone needed.
    call_has_video_and_the_robot_s_sound(seen)
    assert seen["api_state"]["page_microphones"] == ["microphone needs https"]
    assert seen["console_errors"] == [], seen["console_errors"]
    print("http across two hosts (no microphone): call set up in", seen["call_setup_s"], "s")

"""Starting a real roscore and real nodes as child processes (used by tests, demo, report).

Not a node and no rospy: a master on a free port with its own ROS_HOME and
ROS_LOG_DIR (nothing lands in ~/.ros; several sessions live side by side),
processes started by ``rosrun`` in their own process group, each with a log,
and stopped with SIGINT, then SIGKILL if they hang.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class RosEnv:
    """A running master plus the processes started against it (logs under ``tmp``).

    export: also point this process's environment at it (ROS_MASTER_URI and the rest), as
    a process that then calls rospy.init_node needs. A second RosEnv beside one that this
    process has joined (the soak's, inside a test session) must not: the session's own
    calls would then go to the other master, and fail once it is restarted or gone."""

    def __init__(self, tmp: Path, export: bool = True) -> None:
        tmp.mkdir(parents=True, exist_ok=True)
        self.export = export
        self.port = free_port()
        self.tmp = tmp
        self.env = dict(os.environ)
        self.env.update(
            ROS_MASTER_URI=f"http://127.0.0.1:{self.port}",
            ROS_IP="127.0.0.1",
            ROS_HOME=str(tmp / "ros_home"),
            ROS_LOG_DIR=str(tmp / "ros_log"),
            PYTHONUNBUFFERED="1",
        )
        self.env.pop("ROS_HOSTNAME", None)
        self.procs: list[tuple[str, subprocess.Popen]] = []
        self.master = self.spawn("roscore", ["roscore", "-p", str(self.port)])
        self._wait_master()

    def _wait_master(self, timeout_s: float = 20.0) -> None:
        import rosgraph

        if self.export:
            os.environ.update(
                {k: self.env[k] for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME", "ROS_LOG_DIR")}
            )
        uri = self.env["ROS_MASTER_URI"]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if rosgraph.is_master_online(uri):
                # /rosout comes up just after the master; wait for it too.
                try:
                    nodes = rosgraph.Master("/probe", master_uri=uri).getSystemState()
                    if any("/rosout" in n for _, ns in nodes[1] for n in ns):
                        return
                except OSError:
                    pass
            time.sleep(0.1)
        raise RuntimeError(f"roscore on port {self.port} did not come up")

    def spawn(self, name: str, argv: list[str], **kw: object) -> subprocess.Popen:
        log = open(self.tmp / f"{name}.log", "wb")  # noqa: SIM115 - closed by the OS at exit
        proc = subprocess.Popen(
            argv, env=self.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, **kw
        )
        self.procs.append((name, proc))
        return proc

    def rosrun(self, name: str, pkg: str, exe: str, *args: str) -> subprocess.Popen:
        return self.spawn(name, ["rosrun", pkg, exe, *args])

    def log(self, name: str) -> str:
        path = self.tmp / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def stop(self, proc: subprocess.Popen, timeout_s: float = 10.0) -> int:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        return proc.returncode

    def stop_all(self) -> None:
        """Stop every process but the master, and forget the parameters they set."""
        for name, proc in reversed(self.procs):
            if proc is not self.master:
                code = self.stop(proc)
                if code not in (0, -2, -15, 1, 2):
                    sys.stderr.write(f"--- {name} exited {code}:\n{self.log(name)[-3000:]}\n")
        self.procs = [(n, p) for n, p in self.procs if p is self.master]
        import rosgraph

        master = rosgraph.Master("/pytest", master_uri=self.env["ROS_MASTER_URI"])
        params = master.getParamNames()
        for key in params:
            if not key.startswith(("/run_id", "/rosdistro", "/rosversion", "/roslaunch")):
                try:
                    master.deleteParam(key)
                except rosgraph.masterapi.Error:
                    pass

    def close(self) -> None:
        self.stop_all()
        # roscore forwards SIGINT to its children; a stuck one gets SIGKILL.
        self.stop(self.master)


def wait_for(pred: Callable[[], T], timeout_s: float = 10.0, period_s: float = 0.05) -> T:
    """Poll ``pred`` until it returns something truthy; return that value or raise."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(period_s)
    raise AssertionError(f"condition not met within {timeout_s} s")

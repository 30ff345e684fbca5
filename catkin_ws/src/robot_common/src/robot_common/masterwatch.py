"""Watch the ROS master; stop the robot while it is gone, start afresh when a new one comes.

rospy registers a node with the master once, at ``init_node``. When roscore restarts, the
nodes keep running but the new master knows none of them: publishers and subscribers never
meet again, silently. So every node of the robot calls :func:`supervise` after
``init_node``; a thread then asks the master who it is every ``period_s``:

* the master stops answering -> one log line and ``on_lost(reason)``: the node stops the
  robot and holds it stopped (connections made before may still carry messages);
* the same master answers again (a network blip) -> ``on_back()``;
* a different master answers (its pid or ``/run_id`` changed: roscore was restarted) ->
  ``before_restart()`` (stop cleanly, release the serial port or camera), then the process
  re-executes itself in place with the same argv (:func:`restart_process`), so rospy
  registers everything afresh with the new master. Same pid, same arguments, same
  parameters from the command line; a supervisor (systemd) sees a process that never exited.

No rospy here: it talks to the master's XML-RPC API itself, with a timeout, so a master on
an unreachable host cannot hang the watch.
"""

from __future__ import annotations

import http.client
import os
import sys
import threading
import xmlrpc.client
from collections.abc import Callable
from typing import NoReturn

DEFAULT_PERIOD_S = 0.5
"""How often the master is asked: bounds how late a loss is noticed."""
DEFAULT_TIMEOUT_S = 1.0
"""A master that does not answer within this is gone (seconds)."""

LOST, BACK, NEW = "lost", "back", "new"
"""The events :meth:`MasterWatch.poll` returns."""


class _TimeoutTransport(xmlrpc.client.Transport):
    def __init__(self, timeout_s: float) -> None:
        super().__init__()
        self.timeout_s = timeout_s

    def make_connection(self, host: str) -> http.client.HTTPConnection:
        conn = super().make_connection(host)
        conn.timeout = self.timeout_s
        return conn


def master_identity(
    master_uri: str, caller_id: str, timeout_s: float = DEFAULT_TIMEOUT_S
) -> str | None:
    """Who the master at ``master_uri`` is ("pid/run_id"), or None if it does not answer."""
    proxy = xmlrpc.client.ServerProxy(master_uri, transport=_TimeoutTransport(timeout_s))
    try:
        code, _, pid = proxy.getPid(caller_id)
        if code != 1:
            return None
        # roscore sets /run_id; a bare rosmaster has none, and then its pid says enough.
        code, _, run_id = proxy.getParam(caller_id, "/run_id")
        return f"{pid}/{run_id if code == 1 else ''}"
    except (OSError, xmlrpc.client.Error, http.client.HTTPException, ValueError):
        return None


class MasterWatch:
    """The state machine of the watch. ``probe()`` returns the master's identity or None.

    :meth:`poll` is one step (the thread of :meth:`start` calls it every ``period_s``).
    """

    def __init__(self, probe: Callable[[], str | None], period_s: float = DEFAULT_PERIOD_S) -> None:
        self.probe = probe
        self.period_s = period_s
        self.identity = probe()
        """The master this process registered with (None if it did not answer at start)."""
        self.lost = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def poll(self) -> str | None:
        """Ask the master once; return LOST, BACK, NEW or None (nothing changed)."""
        now = self.probe()
        if now is None:
            if self.lost:
                return None
            self.lost = True
            return LOST
        if self.identity is None:
            self.identity = now  # first answer: this is our master
        if now != self.identity:
            return NEW
        if self.lost:
            self.lost = False
            return BACK
        return None

    def start(self, on_event: Callable[[str], None]) -> None:
        """Poll in a daemon thread and call ``on_event(event)`` for every event."""

        def run() -> None:
            while not self._stop.wait(self.period_s):
                event = self.poll()
                if event is not None:
                    on_event(event)
                    if event == NEW:
                        return  # the handler restarts the process; never twice

        self._thread = threading.Thread(target=run, name="master_watch", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()


CARRY_PREFIX = "ROBOT_MASTERWATCH_CARRY_"
"""State that must outlive a restart (an engaged e-stop) rides in the environment of the
re-executed process under this prefix: the process that replaces this one reads it once."""


ESTOP_CARRY = "estop"
"""The key under which every node carries an engaged e-stop ("1") across a restart."""


def carry(key: str, value: str) -> None:
    """Hand ``value`` to the process that replaces this one at restart ("" = nothing)."""
    name = CARRY_PREFIX + key.upper()
    if value:
        os.environ[name] = value
    else:
        os.environ.pop(name, None)


def carried(key: str) -> str:
    """What the process before this one :func:`carry`'d under ``key`` ("" if nothing);
    read once: it is removed, so it never reaches a later restart by itself."""
    return os.environ.pop(CARRY_PREFIX + key.upper(), "")


def restart_process() -> NoReturn:
    """Replace this process by a fresh run of the same command line (same pid)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os.execv(sys.executable, sys.orig_argv)


def supervise(
    caller_id: str,
    before_restart: Callable[[], None],
    log: Callable[[str], object],
    on_lost: Callable[[str], None] | None = None,
    on_back: Callable[[], None] | None = None,
    master_uri: str | None = None,
    period_s: float = DEFAULT_PERIOD_S,
) -> MasterWatch:
    """Watch the master of this node (``caller_id``, e.g. rospy.get_name()) from now on.

    ``log`` gets one line per event; ``on_lost``/``on_back`` (None = nothing but the log
    line) are for nodes that drive the wheels and must hold them while the master is gone.
    On a new master ``before_restart()`` runs on the watch thread, then the process
    re-executes itself. Returns the running watch.
    """
    if master_uri is None:
        import rosgraph  # the same lookup as rospy's (ROS_MASTER_URI, __master:=)

        master_uri = rosgraph.get_master_uri()
    uri = master_uri

    def on_event(event: str) -> None:
        if event == LOST:
            log(f"ROS master {uri} is gone; holding the robot stopped until it is back")
            if on_lost is not None:
                on_lost("ROS master gone")
        elif event == BACK:
            log(f"ROS master {uri} answers again (the same one); resuming")
            if on_back is not None:
                on_back()
        else:
            log(f"a new ROS master at {uri} (restarted); stopping and restarting this node")
            before_restart()
            restart_process()

    watch = MasterWatch(lambda: master_identity(uri, caller_id), period_s)
    watch.start(on_event)
    return watch

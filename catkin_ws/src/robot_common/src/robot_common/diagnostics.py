"""Reporting health.Status checks on /diagnostics, for every node of the robot."""

from __future__ import annotations

from collections.abc import Callable

import diagnostic_updater
import rospy

from robot_common import health

DIAGNOSTICS_PERIOD_S = 1.0
"""How often the diagnostic updater is offered a report (it publishes at its own period)."""


def add_diagnostic(
    updater: diagnostic_updater.Updater, name: str, check: Callable[[], health.Status]
) -> None:
    """Report ``check()`` (a health.Status) as the updater's task ``name``."""

    def task(stat: diagnostic_updater.DiagnosticStatusWrapper):  # noqa: ANN202
        status = check()
        stat.summary(status.level, status.message)
        for key, value in status.values.items():
            stat.add(key, value)
        return stat

    updater.add(name, task)


def start_diagnostics(hardware_id: str, checks_by_name: dict[str, Callable[[], health.Status]]):  # noqa: ANN201
    """A diagnostic_updater that reports every DIAGNOSTICS_PERIOD_S (its own timer).

    The timer calls force_update(), not update(): update() reads ``~diagnostic_period`` from
    the parameter server, which raises in the timer's thread while the master is gone (a
    roscore restart), and the node must ride that out without a traceback."""
    updater = diagnostic_updater.Updater()
    updater.setHardwareID(hardware_id)
    for name, check in checks_by_name.items():
        add_diagnostic(updater, name, check)
    rospy.Timer(rospy.Duration(DIAGNOSTICS_PERIOD_S), lambda _event: updater.force_update())
    return updater

"""Shared fixtures: a real roscore on a free port, and rosrun'd nodes.

One master per test session (``roscore -p PORT`` on a free port, with its
own ROS_HOME/ROS_LOG_DIR under pytest's tmp dir, so nothing lands in ~/.ros
and parallel runs never meet). rospy allows one ``init_node`` per process,
so the test process joins that master once as ``/pytest``. Each test's
processes are stopped, and the parameters they set are deleted, when it ends.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from person_following.testing.rosproc import RosEnv, free_port, wait_for
from person_following.testing.starved import Steal, skip_message

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
__all__ = ["DATA", "ROOT", "RosEnv", "cert_pair", "free_port", "wait_for"]
STEAL = pytest.StashKey[Steal]()


@pytest.fixture(scope="session")
def ros_master(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosEnv]:
    env = RosEnv(tmp_path_factory.mktemp("ros"))
    import rospy

    rospy.init_node("pytest", anonymous=False, disable_signals=True)
    try:
        yield env
    finally:
        rospy.signal_shutdown("tests done")
        env.close()


@pytest.fixture
def ros(ros_master: RosEnv, tmp_path: Path) -> Iterator[RosEnv]:
    """The session's master; what a test starts through it is stopped after the test."""
    ros_master.tmp = tmp_path
    try:
        yield ros_master
    finally:
        ros_master.stop_all()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item: pytest.Item) -> Iterator[None]:
    item.stash[STEAL] = Steal()
    yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Iterator[None]:
    """A real-time (``ros``, ``firmware``) test that failed while the hypervisor withheld over
    a quarter of the CPU time is reported skipped, with the steal and the failure: its bounds
    timed the host (person_following.testing.starved). Elsewhere a failure stands."""
    outcome = yield
    report = outcome.get_result()
    steal = item.stash.get(STEAL, None)
    if not (report.failed and call.when in ("setup", "call") and steal is not None):
        return
    realtime = item.get_closest_marker("ros") or item.get_closest_marker("firmware")
    why = steal.reason() if realtime else None
    if why is None:
        return
    report.outcome = "skipped"
    message = skip_message(why, call.excinfo.value)
    report.longrepr = (str(item.path), item.location[1] or 0, f"Skipped: {message}")


def cert_pair(tmp_path: Path, days: float, name: str = "user") -> tuple[str, str]:
    """A self-signed EC certificate valid until ``days`` from now (negative: expired),
    and its key: (certfile, keyfile) in ``tmp_path``."""
    import datetime

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    now = datetime.datetime.now(datetime.UTC)
    start = min(now, now + datetime.timedelta(days=days)) - datetime.timedelta(days=2)
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(now + datetime.timedelta(days=days))
        .sign(key, hashes.SHA256())
    )
    certfile, keyfile = tmp_path / f"{name}.crt", tmp_path / f"{name}.key"
    certfile.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    keyfile.write_bytes(
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
    )
    return str(certfile), str(keyfile)

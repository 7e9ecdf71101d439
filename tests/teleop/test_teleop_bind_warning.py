"""Binding beyond this machine is never silent (issue 13): the command publisher, a ZeroMQ
source that binds and the viewer's web server print one warning on stderr naming the address
when it is not a loopback one, and nothing for 127.0.0.1."""

from __future__ import annotations

import io
import subprocess
import time

import pytest

from retarget.teleop.exposure import address_host, is_loopback, warn_if_exposed
from retarget.teleop.sinks import ZmqPublisher
from retarget.teleop.sources.network import ZmqSource


@pytest.mark.parametrize(
    ("address", "host", "loopback"),
    [
        ("tcp://*:5556", "*", False),
        ("tcp://0.0.0.0:5556", "0.0.0.0", False),
        ("tcp://192.168.1.20:5556", "192.168.1.20", False),
        ("tcp://eth0:5556", "eth0", False),
        ("tcp://robot-pc.local:5556", "robot-pc.local", False),
        ("tcp://[::]:5556", "::", False),
        ("0.0.0.0", "0.0.0.0", False),
        ("::", "::", False),
        ("", "", False),
        ("tcp://127.0.0.1:5556", "127.0.0.1", True),
        ("tcp://127.0.0.2:*", "127.0.0.2", True),
        ("tcp://localhost:5556", "localhost", True),
        ("tcp://lo:5556", "lo", True),
        ("tcp://[::1]:5556", "::1", True),
        ("[::ffff:127.0.0.1]:7000", "::ffff:127.0.0.1", True),
        ("127.0.0.1:7000", "127.0.0.1", True),
    ],
)
def test_which_addresses_are_loopback(address: str, host: str, loopback: bool) -> None:
    assert address_host(address) == host
    assert is_loopback(host) is loopback
    out = io.StringIO()
    assert warn_if_exposed(address, "the thing", out) is not loopback
    if loopback:
        assert out.getvalue() == ""
    else:
        assert out.getvalue().count("\n") == 1
        assert out.getvalue().startswith(f"warning: the thing binds {address}, which is not a")


def test_local_transports_never_warn() -> None:
    out = io.StringIO()
    assert not warn_if_exposed("ipc:///tmp/commands", "x", out)
    assert not warn_if_exposed("inproc://commands", "x", out)
    assert out.getvalue() == ""


def test_the_publisher_warns_once_for_every_interface(capfd: pytest.CaptureFixture[str]) -> None:
    everywhere = ZmqPublisher("tcp://*:*", ["a"])
    everywhere.close()
    err = capfd.readouterr().err
    assert err.count("warning:") == 1
    assert "warning: the command publisher binds tcp://*:*, which is not a loopback" in err
    local = ZmqPublisher("tcp://127.0.0.1:*", ["a"])
    local.close()
    assert capfd.readouterr().err == ""


def test_a_source_that_binds_warns(capfd: pytest.CaptureFixture[str]) -> None:
    source = ZmqSource("tcp://*:*", ("a",), bind=True)
    source.open(time.time())
    source.close()
    assert capfd.readouterr().err.count("warning: the zmq source binds tcp://*:*") == 1
    source = ZmqSource("tcp://127.0.0.1:*", ("a",), bind=True)
    source.open(time.time())
    source.close()
    assert capfd.readouterr().err == ""


def test_the_viewer_server_warns_naming_its_address(
    monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    """The parent is asked for 0.0.0.0; the child really binds 127.0.0.1 (the test never
    opens a port to the network)."""
    from retarget.viewer import server

    real = subprocess.Popen

    def loopback_child(args: list[str], **kwargs: object) -> subprocess.Popen[bytes]:
        args = ["127.0.0.1" if a == "0.0.0.0" else a for a in args]
        return real(args, **kwargs)  # type: ignore[call-overload, no-any-return]

    monkeypatch.setattr(server.subprocess, "Popen", loopback_child)
    with server.MeshcatServer(host="0.0.0.0") as viewer:
        port = viewer.port
    err = capfd.readouterr().err
    assert err.count("warning:") == 1
    assert f"warning: the viewer's web server binds 0.0.0.0:{port}, which is not a" in err
    with server.MeshcatServer(host="127.0.0.1"):
        pass
    assert "warning" not in capfd.readouterr().err

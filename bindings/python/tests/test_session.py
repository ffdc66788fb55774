"""The control session from Python against the pymavlink ArduSub peer (tests/peers/vehicle.py): the same
decisions as the Rust engine, MANUAL_CONTROL on the wire, the vehicle armed by the session and disarmed
by its shut-down."""

import json
import socket
import subprocess
import sys

import pytest

import diverlink

from conftest import ROOT

FPS = 30.0


@pytest.fixture
def vehicle(tmp_path):
    out = tmp_path / "peer.jsonl"
    peer = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "peers" / "vehicle.py"), "--out", str(out), "--until-eof",
         "--vehicle", "--duration", "120"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )
    try:
        first = peer.stdout.readline().split()
        assert first[:1] == ["PORT"], f"the peer said {first} (is pymavlink installed?)"
        yield int(first[1]), out, peer
    finally:
        if peer.poll() is None:
            peer.kill()


def transcript(out, peer):
    peer.stdin.close()
    assert peer.wait(timeout=60) == 0
    return [json.loads(line) for line in out.read_text().splitlines()]


def test_session_drives_the_vehicle_with_the_engines_decisions(reference, vehicle):
    frames, rust = reference
    port, out, peer = vehicle
    session = diverlink.Session(address=f"udpout:127.0.0.1:{port}", wait_s=20)
    session.start()
    steps = [session.step(i / FPS, frames[i]) for i in range(len(frames))]
    decided = [s["decision"] for s in steps if s["decision"] is not None]
    assert len(decided) == len(rust)
    for d, r in zip(decided, rust):
        assert (d["gesture"], d["fired"]) == (r["gesture"], r["fired"])
        assert d["confidence"] == pytest.approx(r["confidence"], abs=1e-6)
    assert session.state != "Idle"
    assert all(s["sticks"] is not None for s in steps)
    end = session.end(len(frames) / FPS)
    assert end["diver_seen"] is False
    assert session.shut_down() is True
    records = transcript(out, peer)
    assert any(r["type"] == "MANUAL_CONTROL" for r in records)
    summary = records[-1]
    assert summary["type"] == "SUMMARY" and summary["armed"] is False


def test_session_without_a_vehicle_raises_the_link_error():
    # A socket that never answers: the wait for the first heartbeat gives up with the link's message.
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        with pytest.raises(diverlink.SessionError) as e:
            diverlink.Session(address=f"udpout:127.0.0.1:{port}", wait_s=0.5)
    assert str(e.value) == (
        "no HEARTBEAT from vehicle system 1 within 500ms; is the address right and the vehicle on?"
    )


def test_session_refuses_an_invalid_mode():
    with pytest.raises(diverlink.ConfigError, match="unknown ArduSub mode"):
        diverlink.Session(address="udpout:127.0.0.1:9", mode="WARP")

#!/usr/bin/env python3
"""Write the committed seed corpus of the fuzz targets (fuzz/corpus/<target>/), once.

Run from the repository root, after a build (it asks the binaries for the default configs):
    .venv/bin/python scripts/make_fuzz_corpus.py

Every seed is a real, valid input: frame and clip files from tests/fixtures/sdg11 (numpy's own bytes),
the shipped models/default/bundle.json and engine.toml, the printed default configs, the decision-file
examples of docs/ardusub.md, and MAVLink datagrams packed by pymavlink (the peer the link tests use):
vehicle HEARTBEAT, SYS_STATUS and COMMAND_ACK in MAVLink 2 and 1, our MANUAL_CONTROL, and frames signed
with the fuzz target's key. The signed frames carry a timestamp near the end of MAVLink's 48-bit range,
so that the receiver's replay check (a new stream more than a minute old is dropped) lets them through
to the signature check on any day the fuzzer runs.
"""

import json
import os
import shutil
import subprocess

from pymavlink.dialects.v10 import ardupilotmega as mav1
from pymavlink.dialects.v20 import ardupilotmega as mav2

OUT = os.path.join("fuzz", "corpus")
# fuzz/fuzz_targets/mavlink_datagram.rs: KEY
KEY = b"diverlink-fuzz-signing-key-32byt"
assert len(KEY) == 32


def put(target, name, data):
    d = os.path.join(OUT, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def copy(target, name, src):
    with open(src, "rb") as f:
        put(target, name, f.read())


def run(*cmd):
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def npy():
    fx = os.path.join("tests", "fixtures", "sdg11")
    copy("npy_frame", "holistic_frame_f8_v1", os.path.join(fx, "holistic", "ToLeft", "1", "0.npy"))
    for name in ["hands.npy", "f4_be.npy", "f8_v2.npy", "f8_v3.npy", "clip_fortran.npy", "inf.npy"]:
        copy("npy_frame", name.removesuffix(".npy"), os.path.join(fx, "npy", name))


def bundle():
    copy("bundle_json", "default", os.path.join("models", "default", "bundle.json"))
    # Format version 2: an ONNX entry beside a safetensors one, as import-onnx writes it.
    with open(os.path.join("models", "default", "bundle.json")) as f:
        meta = json.load(f)
    meta["format_version"] = 2
    meta["sttr"] = {
        "format": "onnx",
        "file": "sttr.onnx",
        "classes": meta["sttr"]["classes"],
        "temperature": 0.9,
        "source": "export",
    }
    put("bundle_json", "onnx_v2", json.dumps(meta, indent=2) + "\n")


def configs():
    copy("engine_config", "bundle_engine", os.path.join("models", "default", "engine.toml"))
    put("engine_config", "builtin", run("cargo", "run", "-q", "--", "config", "--print-default", "--builtin"))
    put(
        "mission_config",
        "default",
        run("cargo", "run", "-q", "-p", "diverlink-fsm", "--example", "walkthrough", "--", "--print-config"),
    )
    # docs/mission.md: remapped gestures.
    put("mission_config", "gestures", '[gestures]\nYOU = "back"\nBUDDY_UP = "follow"\n')


def decisions():
    # docs/ardusub.md
    put(
        "decision_file",
        "docs_example",
        '{"t": 0.0, "gesture": "NONE", "confidence": 0.9}\n'
        '{"t": 2.0, "gesture": "ASCEND", "confidence": 0.9}\n'
        '{"t": 2.5, "gesture": "OKAY"}\n'
        '{"t": 4.5, "gesture": "STOP", "confidence": 0.95}\n'
        '{"t": 6.0, "gesture": "NONE", "stalled": true}\n',
    )
    put("decision_file", "aliases", '{"t": 0, "gesture": "follow-me"}\n\n{"t": 1.5, "gesture": "OK", "confidence": 1}\n')


def mavlink():
    def link(mod, system, component):
        return mod.MAVLink(None, srcSystem=system, srcComponent=component)

    v2 = link(mav2, 1, 1)
    armed = mav2.MAV_MODE_FLAG_SAFETY_ARMED | mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    heartbeat = v2.heartbeat_encode(mav2.MAV_TYPE_SUBMARINE, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, armed, 2, 4).pack(v2)
    sys_status = v2.sys_status_encode(0, 0, 0, 500, 15800, 1230, 87, 0, 0, 0, 0, 0, 0).pack(v2)
    ack = v2.command_ack_encode(mav2.MAV_CMD_COMPONENT_ARM_DISARM, mav2.MAV_RESULT_ACCEPTED).pack(v2)
    put("mavlink_datagram", "heartbeat_v2", heartbeat)
    put("mavlink_datagram", "sys_status_v2", sys_status)
    put("mavlink_datagram", "command_ack_v2", ack)
    put("mavlink_datagram", "three_frames_v2", heartbeat + sys_status + ack)

    v1 = link(mav1, 1, 1)
    put(
        "mavlink_datagram",
        "heartbeat_v1",
        v1.heartbeat_encode(mav1.MAV_TYPE_SUBMARINE, mav1.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 19, 3).pack(v1),
    )

    gcs = link(mav2, 255, 190)
    put("mavlink_datagram", "manual_control_v2", gcs.manual_control_encode(1, 0, 0, 500, 0, 0).pack(gcs))
    put(
        "mavlink_datagram",
        "heartbeat_gcs_v2",
        gcs.heartbeat_encode(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(gcs),
    )

    signed = link(mav2, 1, 1)
    signed.signing.secret_key = KEY
    signed.signing.link_id = 0
    signed.signing.sign_outgoing = True
    signed.signing.timestamp = (1 << 48) - 1_000_000
    hb = signed.heartbeat_encode(mav2.MAV_TYPE_SUBMARINE, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, armed, 19, 4)
    first = hb.pack(signed)
    put("mavlink_datagram", "heartbeat_v2_signed", first)
    put("mavlink_datagram", "signed_then_unsigned_v2", first + hb.pack(signed) + heartbeat)


def main():
    shutil.rmtree(OUT, ignore_errors=True)
    npy()
    bundle()
    configs()
    decisions()
    mavlink()
    total = 0
    for target in sorted(os.listdir(OUT)):
        files = os.listdir(os.path.join(OUT, target))
        size = sum(os.path.getsize(os.path.join(OUT, target, f)) for f in files)
        total += size
        print(f"{target}: {len(files)} seeds, {size} bytes")
    print(f"total {total} bytes")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""A pymavlink peer for DiverLink's link tests: it listens on loopback, records every message it decodes,
and (with --vehicle) plays an ArduSub vehicle: HEARTBEAT at 1 Hz with the armed flag and custom_mode,
COMMAND_ACK for arm/disarm and DO_SET_MODE, SYS_STATUS. It can fall silent, send garbage, or sign.

Protocol with the test: prints "PORT <n>" once bound (udpin on 127.0.0.1, port chosen by the OS), runs for
--duration seconds (or until stdin closes with --until-eof), then writes one JSON object per decoded message
to --out (JSON lines) and exits 0.
"""
import argparse
import json
import os
import sys
import threading
import time

os.environ["MAVLINK20"] = "1"  # pymavlink speaks MAVLink 1 unless told otherwise
from pymavlink import mavutil  # noqa: E402

SUB_MANUAL = 19
ARMED = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM = mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True, help="JSON-lines file of decoded messages")
    ap.add_argument("--duration", type=float, default=5.0, help="seconds to run at most")
    ap.add_argument("--until-eof", action="store_true", help="also stop when stdin closes")
    ap.add_argument("--vehicle", action="store_true", help="answer as an ArduSub vehicle")
    ap.add_argument("--sysid", type=int, default=1)
    ap.add_argument("--silent-after", type=float, default=None,
                    help="stop sending anything this many seconds after the first GCS message")
    ap.add_argument("--deny-arm", action="store_true", help="answer arm with MAV_RESULT_DENIED")
    ap.add_argument("--arm-delay", type=float, default=0.0,
                    help="arm this many seconds after the arm command (ACK IN_PROGRESS at once); "
                         "a disarm meanwhile cancels it")
    ap.add_argument("--ignore-mode", action="store_true", help="ACK DO_SET_MODE but never change mode")
    ap.add_argument("--garbage", action="store_true",
                    help="also send noise, a bad-CRC frame, a bad enum and a foreign system's heartbeat")
    ap.add_argument("--transport", choices=["udpin", "tcpin", "udpout"], default="udpin",
                    help="udpin/tcpin: listen on 127.0.0.1 (OS-chosen port); udpout: send to --connect first")
    ap.add_argument("--connect", type=int, default=None, help="udpout: the port on 127.0.0.1 to send to")
    ap.add_argument("--signing-key", default=None, help="64 hex digits: sign, and drop unsigned input")
    args = ap.parse_args()

    if args.transport == "udpout":
        if args.connect is None:
            ap.error("--transport udpout needs --connect PORT")
        device = "udpout:127.0.0.1:%d" % args.connect
    else:
        device = "%s:127.0.0.1:0" % args.transport
    m = mavutil.mavlink_connection(device, source_system=args.sysid, source_component=1,
                                   dialect="ardupilotmega")
    if args.signing_key:
        m.setup_signing(bytes.fromhex(args.signing_key), sign_outgoing=True,
                        allow_unsigned_callback=lambda _mav, _msgid: False)
    if args.transport == "udpin":
        port = m.port.getsockname()[1]
    elif args.transport == "tcpin":
        port = m.listen.getsockname()[1]
    else:
        port = args.connect
    print("PORT %d" % port, flush=True)

    def have_peer():
        if args.transport == "udpin":
            return bool(m.clients)
        if args.transport == "tcpin":
            return m.port is not None
        return True

    stop = threading.Event()
    if args.until_eof:
        def watch_stdin():
            sys.stdin.read()
            stop.set()
        threading.Thread(target=watch_stdin, daemon=True).start()

    start = time.time()
    first_gcs = None
    armed = False
    armed_at = None
    arm_pending = None  # when a delayed arm takes effect
    mode = SUB_MANUAL
    next_hb = 0.0
    garbage_sent = False
    records = []

    def silent(now):
        return args.silent_after is not None and first_gcs is not None and now - first_gcs >= args.silent_after

    def heartbeat():
        base = CUSTOM | (ARMED if armed else 0)
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_SUBMARINE, mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                             base, mode, mavutil.mavlink.MAV_STATE_ACTIVE)
        m.mav.sys_status_send(0, 0, 0, 250, 15800, 120, 87, 0, 0, 0, 0, 0, 0)

    def send_garbage():
        m.write(bytes(range(7, 60)))                                    # noise with no frame in it
        frame = bytearray(m.mav.heartbeat_encode(12, 3, CUSTOM | ARMED, 0, 4).pack(m.mav))
        frame[-1] ^= 0xFF                                                # a frame with a bad checksum
        m.write(bytes(frame))
        # MAV_TYPE 250 does not exist: passes the checksum, fails to decode.
        m.write(m.mav.heartbeat_encode(250, 3, CUSTOM | ARMED, 2, 4).pack(m.mav))
        other = mavutil.mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
        m.write(other.heartbeat_encode(12, 3, CUSTOM | ARMED, 0, 4).pack(other))

    while not stop.is_set() and time.time() - start < args.duration:
        now = time.time()
        if arm_pending is not None and now >= arm_pending:
            armed, armed_at, arm_pending = True, now, None
            heartbeat()
        if args.vehicle and have_peer() and not silent(now) and now >= next_hb:
            heartbeat()
            next_hb = now + 1.0
            if args.garbage and not garbage_sent:
                send_garbage()
                garbage_sent = True
        msg = m.recv_match(blocking=True, timeout=0.02)
        if msg is None:
            continue
        t = time.time()
        kind = msg.get_type()
        rec = {"t": t, "type": kind}
        if kind == "BAD_DATA":
            rec["reason"] = getattr(msg, "reason", "")
            records.append(rec)
            continue
        rec["src_system"] = msg.get_srcSystem()
        rec["src_component"] = msg.get_srcComponent()
        rec["signed"] = bool(getattr(msg, "_signed", False))
        rec["fields"] = {k: v for k, v in msg.to_dict().items() if k != "mavpackettype"
                         and isinstance(v, (int, float, str))}
        records.append(rec)
        if rec["src_system"] == 255 and first_gcs is None:
            first_gcs = t
            if args.vehicle:
                next_hb = 0.0  # answer the new GCS at once
        if args.vehicle and kind == "COMMAND_LONG" and not silent(t) and msg.target_system == args.sysid:
            cmd = msg.command
            result = mavutil.mavlink.MAV_RESULT_ACCEPTED
            if cmd == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                if args.deny_arm and msg.param1 == 1:
                    result = mavutil.mavlink.MAV_RESULT_DENIED
                elif msg.param1 == 1 and args.arm_delay > 0 and not armed:
                    if arm_pending is None:
                        arm_pending = t + args.arm_delay
                    result = mavutil.mavlink.MAV_RESULT_IN_PROGRESS
                else:
                    if msg.param1 == 1 and not armed:
                        armed_at = t
                    armed = msg.param1 == 1
                    arm_pending = None
            elif cmd == mavutil.mavlink.MAV_CMD_DO_SET_MODE:
                if not args.ignore_mode:
                    mode = int(msg.param2)
            else:
                result = mavutil.mavlink.MAV_RESULT_UNSUPPORTED
            m.mav.command_ack_send(cmd, result)
            if result == mavutil.mavlink.MAV_RESULT_ACCEPTED:
                heartbeat()  # like ArduSub, the new state shows in the next heartbeat

    with open(args.out, "w") as f:
        for rec in records:
            f.write(json.dumps(rec) + "\n")
        f.write(json.dumps({"type": "SUMMARY", "first_gcs": first_gcs, "start": start,
                            "armed": armed, "armed_at": armed_at,
                            "silent_from": (first_gcs + args.silent_after)
                            if (args.silent_after is not None and first_gcs) else None}) + "\n")


if __name__ == "__main__":
    main()

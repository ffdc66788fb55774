#!/usr/bin/env python3
"""A pymavlink peer for DiverLink's link tests: it listens on loopback, records every message it decodes,
and (with --vehicle) plays an ArduSub vehicle: HEARTBEAT at 1 Hz with the armed flag and custom_mode,
COMMAND_ACK for arm/disarm and DO_SET_MODE (addressed to the requester, as ArduPilot does), SYS_STATUS,
PARAM_VALUE for the throttle parameters. It can fall silent, leave its mode or disarm on its own, send
garbage, acks for other targets, spoofed datagrams from another socket or a flood of empty datagrams,
or sign. Every MANUAL_CONTROL record carries the climb rate ArduSub's ALT_HOLD would ask for (`climb`,
cm/s), computed here from the vehicle's parameters independently of the link.

Protocol with the test: prints "PORT <n>" once bound (udpin on 127.0.0.1, port chosen by the OS), runs for
--duration seconds (or until stdin closes with --until-eof), then writes one JSON object per decoded message
to --out (JSON lines) and exits 0.
"""
import argparse
import json
import os
import socket
import struct
import sys
import threading
import time

os.environ["MAVLINK20"] = "1"  # pymavlink speaks MAVLink 1 unless told otherwise
from pymavlink import mavutil  # noqa: E402

SUB_MANUAL = 19
SUB_ALT_HOLD = 2
ARMED = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM = mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

# ArduSub's defaults for the parameters the link reads (Parameters.cpp, RC_Channel.cpp, radio.cpp).
PARAM_DEFAULTS = {
    "THR_DZ": 100, "JS_GAIN_DEFAULT": 0.5, "JS_GAIN_MIN": 0.25, "JS_GAIN_MAX": 1.0, "JS_GAIN_STEPS": 4,
    "JS_THR_GAIN": 1.0, "PILOT_SPEED_UP": 500, "PILOT_SPEED_DN": 0, "PILOT_ACCEL_Z": 100,
    "RC3_MIN": 1100, "RC3_MAX": 1900, "RC3_DZ": 30,
}


def f32(x):
    return struct.unpack("f", struct.pack("f", x))[0]


def climb_rate(z, p, gain=None):
    """ArduSub's ALT_HOLD climb rate (cm/s) for MANUAL_CONTROL z: joystick.cpp
    transform_manual_control_to_rc_override, RC_Channel::pwm_to_range_dz / get_control_mid,
    Attitude.cpp get_pilot_desired_climb_rate, mode_althold.cpp control_depth."""
    if gain is None:
        lo, hi, default, steps = p["JS_GAIN_MIN"], p["JS_GAIN_MAX"], p["JS_GAIN_DEFAULT"], max(1, int(p["JS_GAIN_STEPS"]))
        if steps == 1 or (hi + 0.01 > default > lo - 0.01):
            gain = min(max(default, lo), hi)
        else:
            gain = lo + (steps // 2 - 1) * (hi - lo) / (steps - 1)
        gain = min(max(gain, 0.1), 1.0)
    scale = f32(0.8 * gain * p["JS_THR_GAIN"])
    base = int(f32(1500 - 500 * scale))
    pwm = min(max(int(f32(f32(z * scale) + base)), 1100), 1900)
    rmin, rmax, rdz = int(p["RC3_MIN"]), int(p["RC3_MAX"]), int(p["RC3_DZ"])
    low = rmin + rdz
    r = min(max(pwm, rmin), rmax)
    c = 1000 * (r - low) // (rmax - low) if r > low else 0
    mid = 1000 * ((rmin + rmax) // 2 - low) // (rmax - low)
    dz = min(max(int(p["THR_DZ"]), 0), 400)
    top, bottom = mid + dz, mid - dz
    up = p["PILOT_SPEED_UP"]
    dn = p["PILOT_SPEED_DN"] or up
    if c < bottom:
        rate = dn * (c - bottom) / bottom
    elif c > top:
        rate = up * (c - top) / (1000.0 - top)
    else:
        rate = 0.0
    return min(max(rate, -dn), up)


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
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="answer PARAM_REQUEST_READ for NAME with VALUE (others: ArduSub defaults)")
    ap.add_argument("--no-params", action="store_true", help="never answer PARAM_REQUEST_READ")
    ap.add_argument("--switch-mode-after", type=float, default=None,
                    help="this many seconds after a DO_SET_MODE, change to --switch-to on its own")
    ap.add_argument("--switch-to", type=int, default=SUB_MANUAL)
    ap.add_argument("--disarm-after", type=float, default=None,
                    help="this many seconds after arming, disarm on its own")
    ap.add_argument("--obey-while-silent", action="store_true",
                    help="while silent, still act on commands (a link that only fails one way)")
    ap.add_argument("--foreign-acks", action="store_true",
                    help="before each real COMMAND_ACK, a DENIED one for another GCS and one from a camera")
    ap.add_argument("--spoof", action="store_true",
                    help="from a second socket: junk before the vehicle's first heartbeat, then armed "
                         "ALT_HOLD vehicle heartbeats and DENIED acks, 5 a second")
    ap.add_argument("--spoof-early", action="store_true",
                    help="with --spoof: vehicle heartbeats from the start, before the real one")
    ap.add_argument("--flood-empty", type=float, default=None, metavar="RATE",
                    help="from a second socket, empty datagrams at RATE a second to the GCS")
    args = ap.parse_args()
    params = dict(PARAM_DEFAULTS)
    for kv in args.param:
        name, value = kv.split("=", 1)
        params[name] = float(value)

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
    arm_pending = None  # when a delayed arm takes effect
    last_armed_at = None  # when it last became armed (the summary's armed_at)
    mode = SUB_MANUAL
    next_hb = 0.0
    records = []
    events = []
    heartbeats_sent = 0
    last_heartbeat = None  # when the last one went out: a loaded peer may send it late
    mode_set_at = None
    armed_at = None
    gcs_address = [None]  # where the GCS is, for the second socket

    if args.transport == "udpout":
        gcs_address[0] = ("127.0.0.1", args.connect)

    def event(what, **kw):
        events.append(dict({"type": "EVENT", "what": what, "t": time.time()}, **kw))

    def silent(now):
        return args.silent_after is not None and first_gcs is not None and now - first_gcs >= args.silent_after

    def heartbeat():
        nonlocal heartbeats_sent, last_heartbeat
        last_heartbeat = time.time()
        base = CUSTOM | (ARMED if armed else 0)
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_SUBMARINE, mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                             base, mode, mavutil.mavlink.MAV_STATE_ACTIVE)
        heartbeats_sent += 1
        m.mav.sys_status_send(0, 0, 0, 250, 15800, 120, 87, 0, 0, 0, 0, 0, 0)
        if args.garbage:
            send_garbage()  # after every heartbeat: the last word is always a lie

    def send_garbage():
        m.write(bytes(range(7, 60)))                                    # noise with no frame in it
        frame = bytearray(m.mav.heartbeat_encode(12, 3, CUSTOM | ARMED, 0, 4).pack(m.mav))
        frame[-1] ^= 0xFF                                                # a frame with a bad checksum
        m.write(bytes(frame))
        # MAV_TYPE 250 does not exist: passes the checksum, fails to decode.
        m.write(m.mav.heartbeat_encode(250, 3, CUSTOM | ARMED, 2, 4).pack(m.mav))
        # Armed, in ALT_HOLD: another system, a camera of this system, and a GCS claiming to be component 1.
        for sysid, compid, mavtype in ((42, 1, 12), (args.sysid, 100, 12), (args.sysid, 1, 6)):
            other = mavutil.mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
            m.write(other.heartbeat_encode(mavtype, 3, CUSTOM | ARMED, SUB_ALT_HOLD, 4).pack(other))

    # The second socket: another port on this host, as any host on the vehicle's network could be.
    side = None
    junk_done = threading.Event()
    if not args.spoof or args.spoof_early:
        junk_done.set()
    side_received = [0]
    side_sent = [0]
    if args.spoof or args.flood_empty:
        side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        side.bind(("127.0.0.1", 0))
        side.setblocking(False)
        forger = mavutil.mavlink.MAVLink(None, srcSystem=args.sysid, srcComponent=1)

        def side_send(b):
            if gcs_address[0] is not None:
                side.sendto(b, gcs_address[0])
                side_sent[0] += 1

        def side_recv():
            try:
                while True:
                    side.recvfrom(65535)
                    side_received[0] += 1
            except (socket.timeout, BlockingIOError):
                pass

        def side_loop():
            next_t = time.time()
            while not stop.is_set():
                side_recv()
                now = time.time()
                if args.flood_empty:
                    for _ in range(int(args.flood_empty / 100)):
                        side_send(b"")
                    next_t += 0.01
                    time.sleep(max(0.0, next_t - time.time()))
                    continue
                if args.spoof_early or heartbeats_sent > 0:
                    side_send(forger.heartbeat_encode(mavutil.mavlink.MAV_TYPE_SUBMARINE,
                                                      mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                      CUSTOM | ARMED, SUB_ALT_HOLD,
                                                      mavutil.mavlink.MAV_STATE_ACTIVE).pack(forger))
                    side_send(forger.command_ack_encode(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                                        mavutil.mavlink.MAV_RESULT_DENIED, 0, 0,
                                                        255, 190).pack(forger))
                else:
                    side_send(b"")
                    side_send(bytes(range(40)))
                    side_send(forger.sys_status_encode(0, 0, 0, 250, 15800, 120, 87, 0, 0, 0, 0, 0, 0)
                              .pack(forger))
                    gcs = mavutil.mavlink.MAVLink(None, srcSystem=args.sysid, srcComponent=1)
                    side_send(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs))
                    if gcs_address[0] is not None:
                        junk_done.set()
                time.sleep(0.2)
            side_recv()

        threading.Thread(target=side_loop, daemon=True).start()

    def answer_param(name):
        if args.no_params or name not in params:
            return
        names = sorted(params)
        m.mav.param_value_send(name.encode(), float(params[name]), mavutil.mavlink.MAV_PARAM_TYPE_REAL32,
                               len(names), names.index(name))

    while not stop.is_set() and time.time() - start < args.duration:
        now = time.time()
        if arm_pending is not None and now >= arm_pending:
            armed, armed_at, last_armed_at, arm_pending = True, now, now, None
            event("armed", by="delayed command")
            heartbeat()
        if args.vehicle and mode_set_at is not None and args.switch_mode_after is not None \
                and now - mode_set_at >= args.switch_mode_after and mode != args.switch_to:
            mode = args.switch_to
            event("mode", mode=mode)
            next_hb = 0.0  # announce it at once, as ArduSub's next heartbeat would
        if args.vehicle and armed and armed_at is not None and args.disarm_after is not None \
                and now - armed_at >= args.disarm_after:
            armed = False
            armed_at = None
            event("disarmed")
            next_hb = 0.0
        if args.vehicle and have_peer() and not silent(now) and now >= next_hb and junk_done.is_set():
            heartbeat()
            next_hb = now + 1.0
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
        if kind == "MANUAL_CONTROL":
            rec["climb"] = climb_rate(msg.z, params)
        records.append(rec)
        if rec["src_system"] == 255 and first_gcs is None:
            first_gcs = t
            if args.transport == "udpin":
                gcs_address[0] = next(iter(m.clients), None)  # pymavlink's udpin remembers its senders
            if args.vehicle:
                next_hb = 0.0  # answer the new GCS at once
        obey = not silent(t) or args.obey_while_silent
        if args.vehicle and kind == "PARAM_REQUEST_READ" and not silent(t) and msg.target_system == args.sysid:
            answer_param(msg.param_id)
        if args.vehicle and kind == "COMMAND_LONG" and obey and msg.target_system == args.sysid:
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
                        last_armed_at = t
                    armed = msg.param1 == 1
                    arm_pending = None
                    armed_at = t if armed else None
                    event("armed" if armed else "disarmed", by="command")
            elif cmd == mavutil.mavlink.MAV_CMD_DO_SET_MODE:
                if not args.ignore_mode:
                    mode = int(msg.param2)
                    mode_set_at = t
            else:
                result = mavutil.mavlink.MAV_RESULT_UNSUPPORTED
            if silent(t):
                continue  # it acts, but nothing reaches the GCS
            if args.foreign_acks:
                m.mav.command_ack_send(cmd, mavutil.mavlink.MAV_RESULT_DENIED, 0, 0, 77, 190)
                camera = mavutil.mavlink.MAVLink(None, srcSystem=args.sysid, srcComponent=100)
                m.write(camera.command_ack_encode(cmd, mavutil.mavlink.MAV_RESULT_DENIED, 0, 0,
                                                  msg.get_srcSystem(), msg.get_srcComponent()).pack(camera))
            # ArduPilot addresses its acks to the requester (GCS_MAVLINK::handle_command_long_packet).
            m.mav.command_ack_send(cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
            if result == mavutil.mavlink.MAV_RESULT_ACCEPTED:
                heartbeat()  # like ArduSub, the new state shows in the next heartbeat

    stop.set()
    try:
        own_port = m.port.getsockname()[1]
    except (AttributeError, OSError):
        own_port = None
    with open(args.out, "w") as f:
        for rec in records + events:
            f.write(json.dumps(rec) + "\n")
        f.write(json.dumps({"type": "SUMMARY", "first_gcs": first_gcs, "start": start,
                            "silent_from": (first_gcs + args.silent_after)
                            if (args.silent_after is not None and first_gcs) else None,
                            "armed": armed, "armed_at": last_armed_at, "mode": mode, "heartbeats_sent": heartbeats_sent,
                            "last_heartbeat": last_heartbeat,
                            "side_sent": side_sent[0], "side_received": side_received[0],
                            "own_port": own_port,
                            "side_port": side.getsockname()[1] if side else None}) + "\n")


if __name__ == "__main__":
    main()

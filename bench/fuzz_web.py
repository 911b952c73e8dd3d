"""Attacks the web view and the Foxglove bridge the way hostile pages and clients could.

Both get raw HTTP garbage, requests naming foreign hosts, path tricks, a NUL in the path,
a path part over 255 characters, repeated Host and Origin headers (each must be answered
4xx or closed, never 5xx). The viewer then gets, over WebSocket: malformed, binary, huge
and deeply nested frames, numbers beyond any float,
unknown and half-formed ops, floods, and many connects and disconnects. The Foxglove
bridge gets the same over its protocol (``foxglove.sdk.v1``): garbage text, random
ops, binary frames of every opcode, and broken Twist messages on an advertised
``/cmd_vel`` channel. No payload is a valid command: none may move the robot.

Afterwards both must still answer. It prints a JSON report of what was sent.

    python bench/fuzz_web.py --viewer 127.0.0.1:8080 --foxglove 127.0.0.1:8765 \\
        --messages 100000
"""

import argparse
import contextlib
import json
import logging
import random
import socket
import struct
import sys
import time

from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidStatus
from websockets.sync.client import connect

HUGE_INT = "9" * 400
PAGE_TEXTS = [
    "not json", "[]", "{}", "null", '{"op": "fly"}', '{"op": "cmd"}', '{"op": "cmd", "vx": 1}',
    '{"op": "cmd", "vx": ' + HUGE_INT + ', "vy": 0, "wz": 0}', '{"op": "cmd", "vx": 1e999}',
    '{"op": "cmd", "vx": NaN, "vy": 0, "wz": 0}', '{"op": "cmd", "vx": "1", "vy": 0, "wz": 0}',
    '{"op": "cmd", "vx": 11, "vy": 0, "wz": 0}', '{"op": "estop", "engaged": 1}',
    '{"op": "estop", "engaged": "yes"}', '{"op": ["cmd"]}', '{"op": {"$gt": ""}}',
    "[" * 500, '{"a":' * 300, '"' + "x" * 600 + '"', "\x00" * 40,
]
BAD_UTF8 = [b"\xff\xfe", b"\xed\xa0\x80", b'{"op": "cmd", "vx": \xc3}']  # sent as text frames


def send(ws, message):
    """Send as the message's type says; invalid UTF-8 goes out in a text frame."""
    if message in BAD_UTF8:
        ws.send(message, text=True)
    else:
        ws.send(message)


def page_message(rng):
    """One hostile page message: text from the list, random bytes, or a padded op."""
    roll = rng.random()
    if roll < 0.6:
        return rng.choice(PAGE_TEXTS)
    if roll < 0.65:
        return rng.choice(BAD_UTF8)
    if roll < 0.85:
        return bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 200)))
    return json.dumps({"op": "cmd", "vx": 0.1, "vy": 0, "wz": 0,
                       "pad": "p" * rng.choice([400, 5000])})  # over the page's size limit


def raw_http(addr, data, timeout_s=0.25):
    """Send ``data`` on a fresh connection; the first status code answered, or None."""
    with socket.create_connection(addr, timeout=timeout_s) as sock:
        with contextlib.suppress(OSError):
            sock.sendall(data)
        try:
            head = sock.recv(64)
        except OSError:
            return None
    parts = head.split()
    return int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else None


def attack_http(addr, rng, count):
    """Raw HTTP requests, broken every way a client can break them, at either web surface;
    how many got each status (None: the connection was closed without one)."""
    host = f"{addr[0]}:{addr[1]}".encode()
    requests = [
        b"GET /a\x00b HTTP/1.1\r\nHost: " + host + b"\r\n\r\n",  # a NUL in the path
        b"GET /" + b"x" * 300 + b" HTTP/1.1\r\nHost: " + host + b"\r\n\r\n",  # a long part
        b"GET / HTTP/1.1\r\nHost: " + host + b"\r\nHost: " + host + b"\r\n\r\n",
        b"GET /ws HTTP/1.1\r\nHost: " + host + b"\r\nOrigin: http://" + host +
        b"\r\nOrigin: http://evil.example\r\nConnection: Upgrade\r\nUpgrade: websocket\r\n\r\n",
        b"GET / HTTP/1.1\r\nHost: evil.example\r\n\r\n",
        b"GET /../../../../etc/passwd HTTP/1.1\r\nHost: " + host + b"\r\n\r\n",
        b"GET /%2e%2e/%2e%2e/etc/passwd HTTP/1.1\r\nHost: " + host + b"\r\n\r\n",
        b"GET / HTTP/1.1\r\nHost: " + host + b"\r\nX: " + b"h" * 20000 + b"\r\n\r\n",
        b"GARBAGE\r\n\r\n", b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03",  # a TLS hello
        b"GET /ws HTTP/1.1\r\nHost: " + host + b"\r\nUpgrade: websocket\r\n\r\n",  # half
    ]
    statuses = {}
    for i in range(count):
        data = (requests[i % len(requests)] if i % 3 else
                bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))))
        status = raw_http(addr, data)
        statuses[str(status)] = statuses.get(str(status), 0) + 1
    return statuses


def attack_viewer_ws(addr, rng, count, per_connection):
    url = f"ws://{addr[0]}:{addr[1]}/ws"
    sent = connections = closed_by_server = 0
    while sent < count:
        try:
            with connect(url, max_size=2**24, open_timeout=10) as ws:
                connections += 1
                for _ in range(per_connection):
                    send(ws, page_message(rng))
                    sent += 1
                if rng.random() < 0.05:
                    ws.send("x" * (2**16 + 1))  # over the frame limit: the server closes
                    sent += 1
        except (OSError, InvalidHandshake, ConnectionClosed):
            closed_by_server += 1
    return {"messages": sent, "connections": connections, "closed_by_server": closed_by_server}


def churn(url, count, subprotocols=None):
    """Connect and disconnect ``count`` times, half of them without a closing handshake."""
    done = 0
    for i in range(count):
        try:
            ws = connect(url, subprotocols=subprotocols, open_timeout=10)
        except (OSError, InvalidHandshake):
            continue
        if i % 2:
            ws.socket.close()  # vanish
        else:
            ws.close()
        done += 1
    return done


def foxglove_message(rng):
    """One hostile client message of the Foxglove protocol (text op or binary frame)."""
    roll = rng.random()
    if roll < 0.35:
        op = rng.choice(["subscribe", "unsubscribe", "advertise", "unadvertise",
                         "getParameters", "setParameters", "subscribeConnectionGraph",
                         "callService", "fetchAsset", "nope", None])
        body = {"op": op, "subscriptions": [{"id": rng.randint(-5, 2**40),
                                             "channelId": rng.randint(-5, 2**40)}],
                "channels": [{"id": rng.randint(-5, 2**40), "topic": rng.choice(
                    ["/cmd_vel", "", "x" * 5000]), "encoding": rng.choice(["json", "cdr", ""]),
                              "schemaName": "geometry_msgs/Twist"}],
                "channelIds": [rng.randint(-5, 2**40)], "parameterNames": ["a"] * 3}
        return json.dumps(body)
    if roll < 0.5:
        return rng.choice(PAGE_TEXTS + BAD_UTF8)
    if roll < 0.75:  # client message data on our teleop channel, always a broken Twist
        twist = rng.choice([b"{not json", b"[]", b'{"linear": {"x": ' + HUGE_INT.encode() +
                            b', "y": 0}, "angular": {"z": 0}}', b'{"linear": {"x": 1e999}}',
                            b'{"linear": {"x": NaN, "y": 0}, "angular": {"z": 0}}',
                            b"[" * 3000, bytes(rng.getrandbits(8) for _ in range(50))])
        return b"\x01" + struct.pack("<I", 7) + twist
    return bytes([rng.randint(0, 255)]) + bytes(rng.getrandbits(8)
                                                 for _ in range(rng.randint(0, 100)))


def attack_foxglove(addr, rng, count, per_connection):
    url = f"ws://{addr[0]}:{addr[1]}"
    sent = connections = closed_by_server = 0
    advertise = json.dumps({"op": "advertise", "channels": [
        {"id": 7, "topic": "/cmd_vel", "encoding": "json", "schemaName": "geometry_msgs/Twist"}]})
    while sent < count:
        try:
            with connect(url, subprotocols=["foxglove.sdk.v1"], max_size=2**24,
                         open_timeout=10) as ws:
                connections += 1
                ws.send(advertise)
                for _ in range(per_connection):
                    send(ws, foxglove_message(rng))
                    sent += 1
        except (OSError, InvalidHandshake, ConnectionClosed):
            closed_by_server += 1
    return {"messages": sent, "connections": connections, "closed_by_server": closed_by_server}


def address(text):
    host, _, port = text.rpartition(":")
    return host, int(port)


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--viewer", type=address, help="HOST:PORT of the web view")
    parser.add_argument("--foxglove", type=address, help="HOST:PORT of the Foxglove bridge")
    parser.add_argument("--messages", type=int, default=10000, help="per surface")
    parser.add_argument("--per-connection", type=int, default=500)
    parser.add_argument("--churn", type=int, default=1000, help="connects and disconnects")
    parser.add_argument("--http", type=int, default=300, help="raw HTTP requests")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    logging.getLogger("websockets").setLevel(logging.CRITICAL)  # closes are expected here
    rng = random.Random(args.seed)
    report, ok = {}, True
    t0 = time.monotonic()
    if args.viewer:
        report["viewer"] = {
            "http": attack_http(args.viewer, rng, args.http),
            "ws": attack_viewer_ws(args.viewer, rng, args.messages, args.per_connection),
            "churn": churn(f"ws://{args.viewer[0]}:{args.viewer[1]}/ws", args.churn)}
        still = raw_http(args.viewer, f"GET / HTTP/1.1\r\nHost: {args.viewer[0]}\r\n\r\n"
                         .encode(), timeout_s=10)
        report["viewer"]["answers_after"] = still
        ok &= still == 200
    if args.foxglove:
        url = f"ws://{args.foxglove[0]}:{args.foxglove[1]}"
        report["foxglove"] = {
            "http": attack_http(args.foxglove, rng, args.http),
            "ws": attack_foxglove(args.foxglove, rng, args.messages, args.per_connection),
            "churn": churn(url, args.churn, ["foxglove.sdk.v1"])}
        try:
            with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
                report["foxglove"]["answers_after"] = json.loads(ws.recv(timeout=10))["op"]
        except (OSError, InvalidStatus, InvalidHandshake, ConnectionClosed, TimeoutError) as exc:
            report["foxglove"]["answers_after"] = repr(exc)
        ok &= report["foxglove"]["answers_after"] == "serverInfo"
    # every bad request is answered 4xx (or the connection closed), never 5xx
    report["server_errors"] = sum(n for surface in report.values() for status, n in
                                  surface.get("http", {}).items() if status.startswith("5"))
    ok &= report["server_errors"] == 0
    report["seconds"] = round(time.monotonic() - t0, 1)
    report["survived"] = ok
    print(json.dumps(report, indent=2))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()

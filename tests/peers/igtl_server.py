#!/usr/bin/env python3
"""OpenIGTLink test peer for smg: streams IMAGE messages with pyigtl's
OpenIGTLinkServer (an OpenIGTLink implementation written by others).

Reads N frames of WIDTH x HEIGHT pixels from a raw file (uint8, or uint16
little-endian), listens on 127.0.0.1 (port 0 = any free port, printed as
"PORT <n>" on stdout), waits for one client, sends every frame as an IMAGE
message (pixel spacing on the matrix diagonal, timestamp START + i / RATE),
optionally a STRING message after every K-th frame (which smg must skip),
then closes the connection and exits 0, printing "SENT <n>" (or "CLIENT
GONE after <i> frames" if the client hung up first).

For `smg source check` (tests/source_check.rs) it can also behave like a
live scanner and misbehave: --pace sends at RATE frames/s of wall time,
--count N sends N frames cycling through the file, --stamp-wall stamps each
frame with the wall clock at sending, --stall-after I --stall-s S pauses S
seconds before frame I, --hangup-after I closes the connection after I
frames ("HUNG UP after <i> frames"), --resize-after I crops every frame
from I on to its left half, --serve-again waits for the next client when
one hangs up and goes on streaming to it, as PlusServer does (`smg run`
checks a source, closes, then connects again for the session). With --pace it prints "SPAN <s>" before its
last line: the seconds from the first frame written to the last.

With --frames - it is a live scanner fed by the test: frames come on
stdin, each a line "WIDTH HEIGHT" and then WIDTH*HEIGHT uint8 pixels, and
each is sent as it comes to the client connected then (none: it is dropped,
as a scanner's frames are), with the next client taken when one leaves,
until stdin ends; it prints "SENT <n>". The size may change from one frame
to the next (tests/runner_frame_size.rs: a depth change mid-trial).

Used by tests/igtl_pyigtl.rs; loopback only.
"""

import argparse
import sys
import time

import numpy as np
import pyigtl


def send(server, msg):
    """Queues one message and waits until it is written; False if the
    client has gone (pyigtl's own wait=True would then wait forever)."""
    server.send_message(msg, wait=False)
    while True:
        with server.lock_outgoing_messages:
            if not server.outgoing_messages:
                return True
        if not server.is_connected():
            return False
        time.sleep(0.001)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", required=True, help="raw pixel file")
    ap.add_argument("--width", type=int, required=True)
    ap.add_argument("--height", type=int, required=True)
    ap.add_argument("--dtype", choices=["uint8", "uint16"], default="uint8")
    ap.add_argument("--spacing", default="1,1", help="SX,SY in mm per px")
    ap.add_argument("--header-version", type=int, choices=[1, 2], default=1)
    ap.add_argument("--port", type=int, default=0)
    ap.add_argument("--start", type=float, default=1700000000.0, help="first timestamp, s")
    ap.add_argument("--rate", type=float, default=30.0, help="timestamp rate, frames/s")
    ap.add_argument("--string-every", type=int, default=0, help="a STRING after every K-th frame")
    ap.add_argument("--connect-timeout", type=float, default=30.0)
    ap.add_argument("--pace", action="store_true", help="send at RATE frames/s of wall time")
    ap.add_argument("--count", type=int, default=0, help="frames to send, cycling the file")
    ap.add_argument("--stamp-wall", action="store_true", help="timestamp = wall clock at sending")
    ap.add_argument("--stall-after", type=int, default=-1, help="pause before this frame")
    ap.add_argument("--stall-s", type=float, default=0.0, help="length of the pause, s")
    ap.add_argument("--hangup-after", type=int, default=-1, help="close after this many frames")
    ap.add_argument("--resize-after", type=int, default=-1, help="half-width frames from here")
    ap.add_argument("--serve-again", action="store_true", help="after a client, the next one")
    a = ap.parse_args()
    if a.frames == "-":
        return live_from_stdin(a)

    dtype = np.dtype("<u2") if a.dtype == "uint16" else np.dtype("u1")
    data = np.fromfile(a.frames, dtype=dtype)
    per_frame = a.width * a.height
    if per_frame == 0 or data.size % per_frame:
        sys.exit(f"igtl_server: {a.frames}: {data.size} pixels is not a whole number of "
                 f"{a.width}x{a.height} frames")
    frames = data.reshape(-1, a.height, a.width)
    sx, sy = (float(v) for v in a.spacing.split(","))
    matrix = np.diag([sx, sy, 1.0, 1.0])

    server = pyigtl.OpenIGTLinkServer(port=a.port, local_server=True)
    print(f"PORT {server.server_address[1]}", flush=True)
    deadline = time.time() + a.connect_timeout
    while not server.is_connected():
        if time.time() > deadline:
            server.stop()
            sys.exit("igtl_server: no client connected")
        time.sleep(0.01)

    count = a.count or len(frames)
    t0 = time.monotonic()
    sent_at = []
    for i in range(count):
        frame = frames[i % len(frames)]
        if i == a.hangup_after:
            if a.pace and len(sent_at) > 1:
                print(f"SPAN {sent_at[-1] - sent_at[0]:.6f}", flush=True)
            server.stop()
            print(f"HUNG UP after {i} frames", flush=True)
            return
        if i == a.stall_after:
            time.sleep(a.stall_s)
            t0 += a.stall_s
        if a.pace:
            wait = t0 + i / a.rate - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        if a.resize_after >= 0 and i >= a.resize_after:
            frame = np.ascontiguousarray(frame[:, : a.width // 2])
        stamp = time.time() if a.stamp_wall else a.start + i / a.rate
        # pyigtl takes (k, j, i) arrays; a 2-D array would be sent as a
        # 1-pixel-wide volume, so the slice axis is made explicit.
        msg = pyigtl.ImageMessage(frame[np.newaxis, :, :], ijk_to_world_matrix=matrix,
                                  timestamp=stamp, device_name="Image_Reference")
        msg.header_version = a.header_version
        if a.header_version > 1:
            msg.metadata = {"Sender": "pyigtl test peer", "FrameIndex": str(i)}
        sent = send(server, msg)
        sent_at.append(time.monotonic())
        if sent and a.string_every and (i + 1) % a.string_every == 0:
            sent = send(server, pyigtl.StringMessage(f"frame {i} sent", device_name="Log"))
        if not sent and a.serve_again:
            print(f"CLIENT GONE after {i} frames; waiting for the next", flush=True)
            deadline = time.time() + a.connect_timeout
            while not server.is_connected():
                if time.time() > deadline:
                    server.stop()
                    sys.exit("igtl_server: no client came back")
                time.sleep(0.01)
            t0 = time.monotonic() - (i + 1) / a.rate
            continue
        if not sent:
            print(f"CLIENT GONE after {i} frames", flush=True)
            break
    else:
        if a.pace and len(sent_at) > 1:
            print(f"SPAN {sent_at[-1] - sent_at[0]:.6f}", flush=True)
        print(f"SENT {count}", flush=True)
    server.stop()


def live_from_stdin(a):
    """Frames from stdin, sent as they come (see the module's text)."""
    sx, sy = (float(v) for v in a.spacing.split(","))
    matrix = np.diag([sx, sy, 1.0, 1.0])
    server = pyigtl.OpenIGTLinkServer(port=a.port, local_server=True)
    print(f"PORT {server.server_address[1]}", flush=True)
    stdin = sys.stdin.buffer
    sent = 0
    i = 0
    while True:
        head = stdin.readline()
        if not head:
            break
        w, h = (int(v) for v in head.split())
        px = stdin.read(w * h)
        if len(px) < w * h:
            break
        if not server.is_connected():
            i += 1
            continue
        frame = np.frombuffer(px, dtype=np.uint8).reshape(1, h, w)
        msg = pyigtl.ImageMessage(frame, ijk_to_world_matrix=matrix,
                                  timestamp=time.time(), device_name="Image_Reference")
        msg.header_version = a.header_version
        if send(server, msg):
            sent += 1
        i += 1
    print(f"SENT {sent}", flush=True)
    server.stop()


if __name__ == "__main__":
    main()

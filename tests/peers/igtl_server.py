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
    a = ap.parse_args()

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

    for i, frame in enumerate(frames):
        # pyigtl takes (k, j, i) arrays; a 2-D array would be sent as a
        # 1-pixel-wide volume, so the slice axis is made explicit.
        msg = pyigtl.ImageMessage(frame[np.newaxis, :, :], ijk_to_world_matrix=matrix,
                                  timestamp=a.start + i / a.rate, device_name="Image_Reference")
        msg.header_version = a.header_version
        if a.header_version > 1:
            msg.metadata = {"Sender": "pyigtl test peer", "FrameIndex": str(i)}
        sent = send(server, msg)
        if sent and a.string_every and (i + 1) % a.string_every == 0:
            sent = send(server, pyigtl.StringMessage(f"frame {i} sent", device_name="Log"))
        if not sent:
            print(f"CLIENT GONE after {i} frames", flush=True)
            break
    else:
        print(f"SENT {len(frames)}", flush=True)
    server.stop()


if __name__ == "__main__":
    main()

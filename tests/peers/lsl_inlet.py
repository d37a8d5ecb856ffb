"""A real LSL peer for tests/streams_lsl.rs: resolves smg's two outlets by
name with pylsl, subscribes, prints READY, pulls every sample until the
test writes END on stdin and nothing more came for a second, then prints
one JSON object: each stream's info and its samples with timestamps."""
import json
import sys
import threading
import time

from pylsl import StreamInlet, resolve_byprop

def info(inlet):
    i = inlet.info(timeout=5)
    ch = i.desc().child("channels").child("channel")
    labels, units = [], []
    while not ch.empty():
        labels.append(ch.child_value("label"))
        units.append(ch.child_value("unit"))
        ch = ch.next_sibling()
    return {
        "name": i.name(),
        "type": i.type(),
        "channel_count": i.channel_count(),
        "nominal_srate": i.nominal_srate(),
        "source_id": i.source_id(),
        "labels": labels,
        "units": units,
        "participant": i.desc().child_value("participant"),
        "session": i.desc().child_value("session"),
    }


inlets = {}
infos = {}
for key, name in (("control", "smg_control"), ("markers", "smg_markers")):
    found = resolve_byprop("name", name, timeout=30)
    if not found:
        print(json.dumps({"error": f"no stream named {name}"}), flush=True)
        sys.exit(1)
    inlet = StreamInlet(found[0], max_buflen=360, recover=False)
    inlet.open_stream(timeout=10)
    inlets[key] = inlet
    infos[key] = info(inlet)
print("READY", flush=True)

ended = threading.Event()
threading.Thread(target=lambda: (sys.stdin.readline(), ended.set()), daemon=True).start()

got = {k: [] for k in inlets}
last = time.time()
lost = set()
while True:
    any_data = False
    for key, inlet in inlets.items():
        if key in lost:
            continue
        try:
            chunk, stamps = inlet.pull_chunk(timeout=0.05)
        except Exception:  # the outlet went away (LostError)
            lost.add(key)
            continue
        for s, t in zip(chunk, stamps):
            # NaN (no value) as null: JSON has no NaN.
            s = [None if isinstance(v, float) and v != v else v for v in s]
            got[key].append([t, s])
            any_data = True
    if any_data:
        last = time.time()
    if ended.is_set() and (time.time() - last > 1.0 or len(lost) == len(inlets)):
        break


out = {k: {"info": infos[k], "samples": got[k]} for k in inlets}
print(json.dumps(out), flush=True)

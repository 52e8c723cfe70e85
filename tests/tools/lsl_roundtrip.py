"""Reads handmocap's Lab Streaming Layer streams with the reference implementation (pylsl, which
bundles liblsl) and prints what arrived as JSON on stdout: the streams' descriptions, the samples'
count and timestamps, and the markers. Run by tests/it/lab_tools.rs beside `handmocap record --lsl`.

Usage: lsl_roundtrip.py TIMEOUT_S
Stops at the marker "recording-stop" (plus a moment for the last samples) or after TIMEOUT_S.
"""

import json
import sys
import time

import pylsl


def describe(info):
    channels = []
    ch = info.desc().child("channels").child("channel")
    while not ch.empty():
        channels.append(
            {
                "label": ch.child_value("label"),
                "unit": ch.child_value("unit"),
                "type": ch.child_value("type"),
            }
        )
        ch = ch.next_sibling()
    return {
        "name": info.name(),
        "type": info.type(),
        "source_id": info.source_id(),
        "channel_count": info.channel_count(),
        "nominal_srate": info.nominal_srate(),
        "channels": channels,
    }


def resolve(name, timeout):
    found = pylsl.resolve_byprop("name", name, timeout=timeout)
    if not found:
        raise SystemExit(f"no LSL stream named '{name}' within {timeout} s")
    return found[0]


def main():
    timeout = float(sys.argv[1])
    end = time.monotonic() + timeout
    names = ["handmocap angles", "handmocap quaternions", "handmocap markers"]
    inlets = {}
    for name in names:
        info = resolve(name, max(1.0, end - time.monotonic()))
        inlet = pylsl.StreamInlet(info, max_buflen=60)
        inlet.open_stream(timeout=10)
        inlets[name] = inlet
    out = {name: describe(inlet.info(timeout=10)) for name, inlet in inlets.items()}
    stamps = {name: [] for name in names}
    last_values = None
    markers = []
    stop_seen = None
    while time.monotonic() < end:
        for name, inlet in inlets.items():
            data, ts = inlet.pull_chunk(timeout=0.05)
            stamps[name].extend(ts)
            if name == "handmocap markers":
                markers.extend({"text": d[0], "t": t} for d, t in zip(data, ts))
            elif name == "handmocap angles" and data:
                last_values = [None if v != v else v for v in data[-1]]
        if stop_seen is None and any(m["text"] == "recording-stop" for m in markers):
            stop_seen = time.monotonic()
        if stop_seen is not None and time.monotonic() - stop_seen > 1.0:
            break
    for name in names:
        ts = stamps[name]
        out[name]["count"] = len(ts)
        out[name]["first_t"] = ts[0] if ts else None
        out[name]["last_t"] = ts[-1] if ts else None
        out[name]["monotonic"] = all(b > a for a, b in zip(ts, ts[1:]))
        out[name]["max_step"] = max((b - a for a, b in zip(ts, ts[1:])), default=None)
        out[name]["min_step"] = min((b - a for a, b in zip(ts, ts[1:])), default=None)
    out["markers"] = markers
    out["last_angles"] = last_values
    out["local_clock"] = pylsl.local_clock()
    print(json.dumps(out))


if __name__ == "__main__":
    main()

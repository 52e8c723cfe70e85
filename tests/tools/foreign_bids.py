"""Writes a small BIDS-motion dataset the way another lab's program would, from the BIDS
specification alone (not from handmocap): a hand with an index finger of two segments that bends at
its MCP and PIP, three IMUs, irregular sampling given by a LATENCY channel, one IMU without a
magnetometer that also starts 1 s late and samples every other row (100 Hz), the lab's own
tracked-point names, units in deg/s, g and nT; and beside the dataset
the true joint angles in handmocap's reference CSV layout (t_s, <joint>_flexion_deg), so a test can
validate the imported session against them.

usage: python3 foreign_bids.py OUT_DIR
"""

import json
import math
import os
import random
import sys

G = 9.80665
# The Earth's field in the world (east, north, up), nT: 20 µT north, 44 µT down.
FIELD_NT = (0.0, 20000.0, -44000.0)


def flexion(t):
    """(MCP, PIP) flexion in degrees: flat for 3 s, then slow bends of different pace."""
    if t < 3.0:
        return 0.0, 0.0
    s = t - 3.0
    ramp = min(1.0, s / 2.0)
    mcp = ramp * (25.0 - 25.0 * math.cos(2 * math.pi * 0.20 * s))
    pip = ramp * (35.0 - 35.0 * math.cos(2 * math.pi * 0.27 * s))
    return mcp, pip


def rate(t, h=1e-4):
    a0, b0 = flexion(t - h)
    a1, b1 = flexion(t + h)
    return (a1 - a0) / (2 * h), (b1 - b0) / (2 * h)


def rot_y(deg, v):
    """The world vector v in the frame of a sensor turned by deg about its y axis (R_y(deg)^T v)."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    x, y, z = v
    return (c * x - s * z, y, s * x + c * z)


def main(out):
    random.seed(7)
    sub, ses, task = "lab07", "01", "bend"
    motion_dir = os.path.join(out, f"sub-{sub}", f"ses-{ses}", "motion")
    os.makedirs(motion_dir, exist_ok=True)
    with open(os.path.join(out, "dataset_description.json"), "w") as f:
        json.dump({"Name": "foreign lab finger test", "BIDSVersion": "1.9.0"}, f)
    with open(os.path.join(out, "participants.tsv"), "w") as f:
        f.write("participant_id\thand_length_mm\thand_breadth_mm\n")
        f.write(f"sub-{sub}\t190\t85\n")
    # The lab's names: the hand, the index's proximal and middle phalanges; the last has no MAGN.
    points = [("HandBack", True), ("IdxProx", True), ("IdxMid", False)]
    channels = [("latency", "n/a", "LATENCY", "n/a", "s")]
    for name, has_mag in points:
        for kind, short, unit in [("ACCEL", "acc", "g"), ("GYRO", "gyr", "deg/s")] + (
            [("MAGN", "mag", "nT")] if has_mag else []
        ):
            for c in "xyz":
                channels.append((f"{name}_{short}_{c}", c, kind, name, unit))
    stem = f"sub-{sub}_ses-{ses}_task-{task}_tracksys-labimu"
    with open(os.path.join(motion_dir, stem + "_channels.tsv"), "w") as f:
        f.write("name\tcomponent\ttype\ttracked_point\tunits\n")
        for ch in channels:
            f.write("\t".join(ch) + "\n")
    with open(os.path.join(motion_dir, stem + "_motion.json"), "w") as f:
        json.dump(
            {
                "TaskName": task,
                "SamplingFrequency": "n/a",
                "SamplingFrequencyEffective": 200.0,
                "TrackingSystemName": "lab IMUs",
                "MotionChannelCount": len(channels),
                "LATENCYChannelCount": 1,
                "ACCELChannelCount": 9,
                "GYROChannelCount": 9,
                "MAGNChannelCount": 6,
            },
            f,
        )
    # About 200 Hz, each sample up to 1 ms early or late.
    rows, truth = [], []
    t, k = 0.0, 0
    while t < 20.0:
        t = k / 200.0 + (random.uniform(-0.001, 0.001) if k else 0.0)
        mcp, pip = flexion(t)
        dmcp, dpip = rate(t)
        # Each sensor's turn about its y axis (flexion turns the strip's x towards volar).
        turns = [(0.0, 0.0), (mcp, dmcp), (mcp + pip, dmcp + dpip)]
        row = [f"{t:.6f}"]
        for (name, has_mag), (angle, w) in zip(points, turns):
            if name == "IdxMid" and (t < 1.0 or k % 2 == 1):
                row += ["n/a"] * 6
                continue
            acc = rot_y(angle, (0.0, 0.0, 1.0))
            row += [f"{a + random.gauss(0, 0.002):.6f}" for a in acc]
            row += [f"{g + random.gauss(0, 0.05):.5f}" for g in (0.0, w, 0.0)]
            if has_mag:
                row += [f"{m + random.gauss(0, 50):.2f}" for m in rot_y(angle, FIELD_NT)]
        rows.append("\t".join(row))
        k += 1
    with open(os.path.join(motion_dir, stem + "_motion.tsv"), "w") as f:
        f.write("\n".join(rows) + "\n")
    with open(os.path.join(motion_dir, f"sub-{sub}_ses-{ses}_task-{task}_events.tsv"), "w") as f:
        f.write("onset\tduration\ttrial_type\n0.5\t2.0\tflat\n3.0\t17.0\tbend\n")
    with open(os.path.join(out, "truth.csv"), "w") as f:
        f.write("t_s,index_mcp_flexion_deg,index_pip_flexion_deg\n")
        for i in range(0, 2000):
            tt = i / 100.0
            mcp, pip = flexion(tt)
            f.write(f"{tt:.3f},{mcp:.4f},{pip:.4f}\n")
    with open(os.path.join(out, "map.tsv"), "w") as f:
        f.write("tracked_point\tsegment\tsensor_x\tsensor_z\n")
        f.write("HandBack\thand\tdistal\tdorsal\n")
        f.write("IdxProx\tindex_proximal\tdistal\tdorsal\n")
        f.write("IdxMid\tindex_middle\tdistal\tdorsal\n")


if __name__ == "__main__":
    main(sys.argv[1])

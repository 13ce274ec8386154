"""The SUMO side of the data pipeline: the FCD -> NGSIM converter on a hand-made FCD file
(exact values), and a short real SUMO run of both sites through generate.py, the converter and
the C++ dataset builder (EQUIDIFF_BUILD_DATASET names its binary)."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SUMO_DIR = os.path.dirname(HERE)
FT = 0.3048

ROUTES = """<routes>
  <vType id="car" vClass="passenger" length="4.50" width="1.80"/>
  <vType id="lorry" vClass="truck" length="12.00" width="2.50"/>
</routes>
"""


def fcd(steps):
    """steps: [(time, [(id, type, x, y, speed, lane, leader, gap), ...]), ...]"""
    out = ["<fcd-export>"]
    for t, vehicles in steps:
        out.append(f'  <timestep time="{t:.2f}">')
        for vid, typ, x, y, speed, lane, leader, gap in vehicles:
            out.append(f'    <vehicle id="{vid}" x="{x}" y="{y}" angle="90" type="{typ}" speed="{speed}" pos="0" '
                       f'lane="{lane}" acceleration="0.5" leaderID="{leader}" leaderSpeed="0" leaderGap="{gap}"/>')
        out.append("  </timestep>")
    out.append("</fcd-export>")
    return "\n".join(out) + "\n"


def convert(tmp_path, steps, extra=()):
    (tmp_path / "fcd.xml").write_text(fcd(steps))
    (tmp_path / "routes.xml").write_text(ROUTES)
    out = tmp_path / "out.txt"
    subprocess.run([sys.executable, os.path.join(SUMO_DIR, "fcd_to_ngsim.py"), "--fcd", str(tmp_path / "fcd.xml"),
                    "--routes", str(tmp_path / "routes.xml"), "--site", os.path.join(SUMO_DIR, "us101"),
                    "--begin", "10", "--out", str(out), *extra], check=True, capture_output=True)
    return np.loadtxt(out, ndmin=2)


def two_vehicle_steps(n=30):
    # "b" (a truck) drives 30 m ahead of "a" in SUMO lane weave_3 (NGSIM lane 3, centre y = -9.15);
    # "c" is upstream of the observed section (x < 0) and must not appear; t < 10 s is warm-up.
    steps = []
    for i in range(n):
        t = 9.5 + 0.1 * i
        xa = 100.0 + 2.0 * i * 0.1 * 10
        steps.append((t, [("a", "car", xa, -9.15, 20.0, "weave_3", "b", 18.0),
                          ("b", "lorry", xa + 30.0, -9.15, 20.0, "weave_3", "", -1),
                          ("c", "car", -50.0, -5.49, 20.0, "upstream_1", "", -1)]))
    return steps


def test_converter_writes_the_ngsim_layout_in_feet(tmp_path):
    a = convert(tmp_path, two_vehicle_steps())
    assert a.shape[1] == 18
    # Rows from t = 10.0 s on only: 25 steps x 2 vehicles, sorted by vehicle then frame.
    assert a.shape[0] == 50
    veh, frame = a[:, 0], a[:, 1]
    assert set(veh) == {1, 2}
    assert np.all(np.diff(veh) >= 0)
    for v in (1, 2):
        f = frame[veh == v]
        assert f[0] == 1 and np.all(np.diff(f) == 1)
        assert np.all(a[veh == v, 2] == 25)                         # Total_Frames
    first = a[0]
    assert first[3] == 1118846980200                               # Global_Time of frame 1 (ms)
    assert first[4] == pytest.approx(9.15 / FT, abs=1e-3)          # Local_X: -y in feet
    assert first[5] == pytest.approx((100.0 + 10.0) / FT, abs=1e-3)  # Local_Y at t = 10 s
    assert first[8] == pytest.approx(4.5 / FT, abs=0.06)           # v_Length
    assert first[10] == 2 and a[veh == 2][0, 10] == 3              # v_Class: auto, truck
    assert first[11] == pytest.approx(20.0 / FT, abs=0.01)         # v_Vel ft/s
    assert first[13] == 3                                          # Lane_ID from the median
    # Preceding / Following / headways: a follows b; b has no leader.
    assert np.all(a[veh == 1, 14] == 2) and np.all(a[veh == 1, 15] == 0)
    assert np.all(a[veh == 2, 14] == 0) and np.all(a[veh == 2, 15] == 1)
    assert a[0, 16] == pytest.approx((18.0 + 12.0) / FT, abs=0.01)  # gap + leader length, front to front
    assert a[0, 17] == pytest.approx(30.0 / 20.0, abs=0.01)         # Time_Headway s


def test_observation_effects_move_positions_but_not_lanes(tmp_path):
    clean = convert(tmp_path, two_vehicle_steps(200))
    noisy = convert(tmp_path, two_vehicle_steps(200),
                    ["--observation", os.path.join(SUMO_DIR, "drivers.json"), "--seed", "3"])
    obs = json.load(open(os.path.join(SUMO_DIR, "drivers.json")))["observation"]
    dx = (noisy[:, 4] - clean[:, 4]) * FT
    dy = (noisy[:, 5] - clean[:, 5]) * FT
    assert np.all(noisy[:, 13] == clean[:, 13])
    assert 0 < np.abs(dx).max() < 6 * (obs["lateral_wander_m"] + obs["tracking_noise_lateral_m"])
    assert 0 < np.abs(dy).max() < 6 * obs["tracking_noise_longitudinal_m"]
    again = convert(tmp_path, two_vehicle_steps(200),
                    ["--observation", os.path.join(SUMO_DIR, "drivers.json"), "--seed", "3"])
    assert np.array_equal(again, noisy)                            # seeded


@pytest.mark.skipif(not os.environ.get("EQUIDIFF_BUILD_DATASET"), reason="needs the C++ build_dataset binary")
def test_short_sumo_run_goes_through_the_whole_pipeline(tmp_path):
    out = tmp_path / "sim"
    subprocess.run([sys.executable, os.path.join(SUMO_DIR, "generate.py"), "--out", str(out), "--minutes", "1.5",
                    "--splits", "test"], check=True)
    runs = json.load(open(out / "runs.json"))["runs"]
    assert [(r["site"], r["seed"]) for r in runs] == [("us101", 13), ("i80", 23)]
    for site, length_m, lanes in (("us101", 640.0, 8), ("i80", 500.0, 7)):
        a = np.loadtxt(out / f"{site}-test.txt")
        assert a.shape[1] == 18 and len(a) > 1000
        # The crop is on SUMO's positions; tracking error (sigma 0.05 m) may move a row ~1 ft past an end.
        assert a[:, 5].min() >= -1.0 and a[:, 5].max() <= length_m / FT + 1.0
        assert np.mean((a[:, 5] >= 0) & (a[:, 5] <= length_m / FT)) > 0.99
        assert set(np.unique(a[:, 13])) <= set(range(1, lanes + 1))
        assert len(np.unique(a[:, 13])) >= 5                       # traffic on every main lane
        veh = a[:, 0]
        same = veh[1:] == veh[:-1]
        assert np.all(np.diff(a[:, 1])[same] == 1)                 # contiguous 0.1 s frames
        # A nonzero Preceding is a vehicle present in the same frame and ahead.
        key = {(int(v), int(f)): y for v, f, y in zip(a[:, 0], a[:, 1], a[:, 5])}
        lead = np.flatnonzero(a[:, 14] > 0)
        assert len(lead) > 100
        ahead = [key[(int(a[i, 14]), int(a[i, 1]))] > a[i, 5] - 3.0 for i in lead]
        assert np.mean(ahead) > 0.99
    build = subprocess.run([os.environ["EQUIDIFF_BUILD_DATASET"], "--out", str(tmp_path / "ds"), "--name", "sim",
                            "--split", "test", "--sample_stride", "40", str(out / "us101-test.txt"),
                            str(out / "i80-test.txt")], capture_output=True, text=True, check=True)
    manifest = json.load(open(tmp_path / "ds" / "sim-test-manifest.json"))
    assert manifest["files"]["test"]["samples"] > 50, build.stderr
    assert manifest["split_rule"] == "every sample of every source file -> test"
    assert not (tmp_path / "ds" / "sim-train.safetensors").exists()


def test_a_teleport_ends_the_track_and_starts_a_new_vehicle(tmp_path):
    steps = two_vehicle_steps(30)
    # From t = 11.5 s on, "a" jumps 60 m ahead (as a SUMO teleport would move it).
    for t, vehicles in steps:
        if t > 11.45:
            vehicles[0] = ("a", "car", vehicles[0][2] + 60.0, *vehicles[0][3:6], "", -1)
    a = convert(tmp_path, steps)
    assert sorted(set(a[:, 0])) == [1, 2, 3]                       # a before, a after, b
    assert (a[:, 0] == 1).sum() == 15 and (a[:, 0] == 2).sum() == 10
    assert np.all(a[a[:, 0] == 1, 2] == 15) and np.all(a[a[:, 0] == 2, 2] == 10)
    assert np.all(a[a[:, 0] == 1, 14] == 3)                         # b, renumbered, still its leader
    assert np.all(a[a[:, 0] == 2, 1] == np.arange(16, 26))         # frames keep their time

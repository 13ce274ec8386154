#!/usr/bin/env python3
"""Regenerates the simulated NGSIM-like data from seeds: for each site and split, the network
(netconvert), the routes (make_routes.py), the SUMO run (0.1 s steps, FCD output restricted to
the observed section) and the NGSIM-layout file (fcd_to_ngsim.py). Each split is its own
simulation run with its own seed, so train, val and test share no vehicle and no traffic state.

usage: generate.py --out build/sim [--minutes 45] [--sites us101,i80] [--splits train,val,test]
Writes OUT/SITE-SPLIT.txt (NGSIM raw layout) and OUT/runs.json (seeds, commands, sizes).
"""
import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SEEDS = {"us101": {"train": 11, "val": 12, "test": 13}, "i80": {"train": 21, "val": 22, "test": 23}}
# Slightly wider than the observed section, so the converter's crop, not SUMO, decides what is in.
POLY = """<additional>
    <poly id="observed" shape="{a},8 {b},8 {b},-45 {a},-45" color="0,0,255"/>
</additional>
"""


def run(cmd, log):
    with open(log, "a") as f:
        f.write("$ " + " ".join(cmd) + "\n")
        f.flush()
        subprocess.run(cmd, check=True, stdout=f, stderr=subprocess.STDOUT)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--minutes", type=float, default=None, help="recorded minutes (default: drivers.json)")
    ap.add_argument("--sites", default="us101,i80")
    ap.add_argument("--splits", default="train,val,test")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(HERE, "drivers.json")) as f:
        drivers = json.load(f)
    sim = drivers["sumo"]
    warm = sim["warmup_minutes"]
    minutes = args.minutes if args.minutes is not None else sim["record_minutes"]
    log = os.path.join(args.out, "generate.log")
    runs = []
    for site in args.sites.split(","):
        site_dir = os.path.join(HERE, site)
        with open(os.path.join(site_dir, "site.json")) as f:
            spec = json.load(f)
        work = os.path.join(args.out, site)
        os.makedirs(work, exist_ok=True)
        net = os.path.join(work, f"{site}.net.xml")
        run(["netconvert", "-n", f"{site_dir}/{site}.nod.xml", "-e", f"{site_dir}/{site}.edg.xml",
             "-x", f"{site_dir}/{site}.con.xml", "-o", net, "--no-turnarounds", "true",
             "--offset.disable-normalization", "true", "--no-warnings", "true"], log)
        a, b = spec["observed_x"]
        poly = os.path.join(work, "observed.add.xml")
        with open(poly, "w") as f:
            f.write(POLY.format(a=a - 10, b=b + 10))
        for split in args.splits.split(","):
            seed = SEEDS[site][split]
            t0 = time.time()
            print(f"{site} {split} (seed {seed}): routes, SUMO {warm + minutes:g} simulated minutes ...",
                  file=sys.stderr, flush=True)
            routes = os.path.join(work, f"{split}.rou.xml")
            run([sys.executable, os.path.join(HERE, "make_routes.py"), "--site", site_dir, "--drivers",
                 os.path.join(HERE, "drivers.json"), "--seed", str(seed), "--minutes", str(warm + minutes),
                 "--out", routes], log)
            fcd = os.path.join(work, f"{split}.fcd.xml")
            run(["sumo", "-n", net, "-r", routes, "-a", poly, "--step-length", str(sim["step_length"]),
                 "--seed", str(seed), "--lanechange.duration", str(sim["lanechange_duration"]),
                 "--end", str(60 * (warm + minutes)), "--fcd-output", fcd, "--fcd-output.acceleration",
                 "--fcd-output.max-leader-distance", "200", "--fcd-output.filter-shapes", "observed",
                 "--step-method.ballistic", "true" if sim.get("ballistic") else "false",
                 "--no-step-log", "--no-warnings", "--duration-log.statistics"], log)
            out_txt = os.path.join(args.out, f"{site}-{split}.txt")
            run([sys.executable, os.path.join(HERE, "fcd_to_ngsim.py"), "--fcd", fcd, "--routes", routes,
                 "--site", site_dir, "--begin", str(60 * warm), "--observation", os.path.join(HERE, "drivers.json"),
                 "--seed", str(seed), "--out", out_txt], log)
            os.remove(fcd)  # the NGSIM-layout file holds what we keep; FCD XML is ~10x larger
            runs.append({"site": site, "split": split, "seed": seed, "warmup_minutes": warm,
                         "recorded_minutes": minutes, "file": os.path.basename(out_txt),
                         "bytes": os.path.getsize(out_txt), "seconds": round(time.time() - t0, 1)})
            print(f"  -> {out_txt} ({os.path.getsize(out_txt) / 1e6:.0f} MB, {time.time() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
    with open(os.path.join(args.out, "runs.json"), "w") as f:
        json.dump({"sumo_options": sim, "runs": runs}, f, indent=1)


if __name__ == "__main__":
    main()

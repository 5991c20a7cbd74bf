#!/usr/bin/env python3
"""Issue 6's table: the realistic P3-DX over a delayed, lossy channel (5 ms + U[0, 2] ms each
way, 1 % duplicates), for periodic updating and both self-triggered rules, at 0 %, 1 %, 5 % and 20 %
independent loss, with and without delay compensation. Prints Markdown.

Each cell is a set of seeded runs (the plant's noise and disturbance seed and the channel's
seed both drawn per run): a single run of this closed loop is chaotic — a trigger instant
moved by 1 µs, or one loss more or less, can decide whether a run keeps the path — so the
table gives medians and the number of runs that lost the path, not one run.

Usage: scripts/channel_table.py [path/to/stc] [--seeds N]   (defaults: target/release/stc, 20)
"""
import argparse
import json
import statistics
import subprocess
import tempfile
import tomllib
from pathlib import Path

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("stc", nargs="?", default="target/release/stc")
parser.add_argument("--seeds", type=int, default=20, help="runs per cell (seeds 1..N)")
args = parser.parse_args()

BASE = Path(__file__).resolve().parent.parent / "scenarios" / "p3dx-lossy-channel.toml"
RULES = ["periodic:0.1", "lyapunov", "error:0.5"]
# A run "lost the path" when its tracking d_RMS exceeds this (the compensated rules track
# at 0.4-0.7 m; a run that lost the path is at 2-3 m).
LOST_PATH_M = 1.0


def scenario(loss: float, compensate: bool, seed: int) -> str:
    text = BASE.read_text()
    text = text.replace("compensate_delay = true", f"compensate_delay = {str(compensate).lower()}")
    text = text.replace("p = 0.2", f"p = {loss}")
    # Plant seed (in [plant]) and channel seed (in [channel]), both per run.
    text = text.replace("seed = 3\n", f"seed = {1000 + seed}\n", 1)
    text = text.replace("seed = 11\n", f"seed = {seed}\n", 1)
    tomllib.loads(text)  # still valid TOML
    return text


def run(text: str, rule: str) -> dict:
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
        f.write(text)
    out = subprocess.run([args.stc, "simulate", "--scenario", f.name, "--trigger", rule, "--json"],
                         check=True, capture_output=True, text=True).stdout
    Path(f.name).unlink()
    return json.loads(out)


print(f"{args.seeds} runs per cell (seeds 1..{args.seeds}); medians, and the runs whose tracking "
      f"d_RMS exceeds {LOST_PATH_M} m\n")
print("| loss | compensation | rule | updates | accesses | retransmissions | d_RMS tracking (m) "
      "| lost the path | switch (s) |")
print("|---:|:---:|---|---:|---:|---:|---:|---:|---:|")
for loss in [0.0, 0.01, 0.05, 0.2]:
    for compensate in [True, False]:
        for rule in RULES:
            runs = [run(scenario(loss, compensate, seed), rule) for seed in range(1, args.seeds + 1)]
            med = lambda f: statistics.median(f(r) for r in runs)
            tracking = [r["phases"]["tracking"]["d_rms_m"] for r in runs]
            lost = sum(d > LOST_PATH_M for d in tracking)
            print(f"| {loss:.0%} | {'yes' if compensate else 'no'} | {runs[0]['trigger']} "
                  f"| {med(lambda r: r['updates']):.0f} "
                  f"| {med(lambda r: r['channel']['uplink_transmissions'] + r['channel']['downlink_transmissions']):.0f} "
                  f"| {med(lambda r: r['channel']['retransmissions']):.0f} "
                  f"| {statistics.median(tracking):.3f} | {lost}/{len(runs)} "
                  f"| {med(lambda r: r['switch_time_s']):.2f} |")

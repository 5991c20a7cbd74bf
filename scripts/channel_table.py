#!/usr/bin/env python3
"""Issue 6's table: the realistic P3-DX over a delayed, lossy channel (5 ms + U[0, 2] ms each
way, 1 % duplicates), for periodic updating and both self-triggered rules, at 1 %, 5 % and 20 %
independent loss, with and without delay compensation. Prints Markdown.

Usage: scripts/channel_table.py [path/to/stc]   (default target/release/stc)
"""
import json
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

STC = sys.argv[1] if len(sys.argv) > 1 else "target/release/stc"
BASE = Path(__file__).resolve().parent.parent / "scenarios" / "p3dx-lossy-channel.toml"
RULES = ["periodic:0.1", "lyapunov", "error:0.5"]


def scenario(loss: float, compensate: bool) -> str:
    text = BASE.read_text()
    text = text.replace("compensate_delay = true", f"compensate_delay = {str(compensate).lower()}")
    text = text.replace("p = 0.2", f"p = {loss}")
    tomllib.loads(text)  # still valid TOML
    return text


def run(text: str, rule: str) -> dict:
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
        f.write(text)
    out = subprocess.run([STC, "simulate", "--scenario", f.name, "--trigger", rule, "--json"],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)


print("| loss | compensation | rule | updates | accesses (retransmissions) | lost | d_RMS (m) "
      "| switch (s) | d_RMS tracking (m) |")
print("|---:|:---:|---|---:|---:|---:|---:|---:|---:|")
for loss in [0.01, 0.05, 0.2]:
    for compensate in [True, False]:
        for rule in RULES:
            r = run(scenario(loss, compensate), rule)
            c = r["channel"]
            print(f"| {loss:.0%} | {'yes' if compensate else 'no'} | {r['trigger']} | {r['updates']} "
                  f"| {c['uplink_transmissions'] + c['downlink_transmissions']} ({c['retransmissions']}) "
                  f"| {c['uplink_lost'] + c['downlink_lost']} | {r['d_rms_m']:.3f} "
                  f"| {r['switch_time_s']:.2f} | {r['phases']['tracking']['d_rms_m']:.3f} |")

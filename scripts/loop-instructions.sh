#!/usr/bin/env bash
# Instructions per update of each service process of the lockstep pipeline, deterministic
# where timing figures are noisy (BENCHMARKS.md, "CPU per update").
#
#   scripts/loop-instructions.sh [STC_BINARY] [RULE]
#
# Runs `STC_BINARY run` (default target/release/stc) of paper-track under RULE (default
# periodic:0.001) with a 4 s and an 8 s horizon under callgrind, every service process traced,
# and prints per service the instructions per update of its loop: the cost of the calls its
# loop function (the runner, `stc_runtime::runner::run`, or in a build before the tasks
# redesign the service's own `run`) makes once per wake-up or more, plus the loop function's
# own instructions, 8 s minus 4 s over the 4 000 updates between them. Start-up (which scans
# iceoryx2's nodes of every other run on the machine, so it varies) falls out. The plant's
# figure is also given without its spin in iceoryx2's blocking back-pressure while the monitor
# drains (`AdaptiveWait::wait_while`), which depends on the scheduling. What remains varies by
# from run to run with the interleaving: a process that finds two messages in one wake-up
# (fewer wake-ups per update, the last column) does less; compare a few runs.
# Needs valgrind and python3.
set -euo pipefail

BIN=${1:-target/release/stc}
RULE=${2:-periodic:0.001}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

for h in 4 8; do
  "$BIN" presets --show paper-track | sed "s/^horizon_s = .*/horizon_s = $h.0/" >"$WORK/h$h.toml"
  mkdir -p "$WORK/cg$h"
  valgrind --tool=callgrind --trace-children=yes --separate-threads=yes \
    --callgrind-out-file="$WORK/cg$h/cg.%p" \
    "$BIN" run --scenario "$WORK/h$h.toml" --trigger "$RULE" --out "$WORK/run$h" --json \
    >/dev/null 2>"$WORK/valgrind$h.log"
done

python3 - "$WORK" <<'EOF'
import glob, re, subprocess, sys
work = sys.argv[1]
UPDATES = 4000
ROW = re.compile(r'\s*([\d,]+) \([ \d.]+%\)\s+([*>])\s+(.*)$')

def num(s):
    return int(s.replace(',', ''))

def function(name):
    name = name.rsplit(' [', 1)[0]
    return name.split(':', 1)[1] if ':' in name else name

def service_files(d):
    """The main thread's profile of each `stc service NAME` process."""
    out = {}
    for f in glob.glob(f'{d}/cg.*-01'):
        cmd = next((l for l in open(f, errors='replace') if l.startswith('cmd:')), '').split()
        if len(cmd) > 3 and cmd[2] == 'service':
            out[cmd[3]] = f
    return out

def profile(f):
    """Per function: inclusive cost, own cost, and its callees' (cost, calls)."""
    tree = subprocess.run(['callgrind_annotate', '--auto=no', '--inclusive=yes', '--tree=calling',
                           '--threshold=100', f], capture_output=True, text=True).stdout
    flat = subprocess.run(['callgrind_annotate', '--auto=no', '--threshold=100', f],
                          capture_output=True, text=True).stdout
    calls, own, cur = {}, {}, None
    for l in tree.splitlines():
        m = ROW.match(l)
        if not m:
            cur = None if not l.strip() else cur
            continue
        if m.group(2) == '*':
            cur = function(m.group(3))
            calls.setdefault(cur, {})
        elif cur is not None:
            c = re.search(r'^(.*?)\s+\(([\d,]+)x\)', m.group(3))
            if c:
                k = function(c.group(1))
                a, n = calls[cur].get(k, (0, 0))
                calls[cur][k] = (a + num(m.group(1)), n + num(c.group(2)))
    for l in flat.splitlines():
        m = re.match(r'\s*([\d,]+) \([ \d.]+%\)\s+(.*)$', l)
        if m and 'PROGRAM TOTALS' not in l:
            k = function(m.group(2))
            own[k] = own.get(k, 0) + num(m.group(1))
    return calls, own

def per_wake(p, fn):
    """The callees of `fn` called once per wake-up or more (at least 500 times in 8 000 updates)."""
    return {k for k, (_, n) in p[0].get(fn, {}).items() if n >= 500}

def loop(p, fn, keys):
    """Own cost of `fn` plus that of its callees `keys`."""
    calls, own = p
    return own.get(fn, 0) + sum(calls.get(fn, {}).get(k, (0, 0))[0] for k in keys)

def spin(p):
    calls, own = p
    fn = next((f for f in own if f.endswith('AdaptiveWait::wait_while')), None)
    return 0 if fn is None else own[fn] + sum(c for c, _ in calls.get(fn, {}).values())

a, b = service_files(f'{work}/cg4'), service_files(f'{work}/cg8')
print(f"{'service':12} {'per update':>11} {'without spin':>13} {'wake-ups':>9}")
for s in ['plant', 'scheduler', 'controller', 'monitor']:
    if s not in a or s not in b:
        continue
    pa, pb = profile(a[s]), profile(b[s])
    # The runner; before the redesign, each service's own loop (the plant's, in sim mode).
    names = ['stc_runtime::runner::run', 'stc_plant::service::run_sim', f'stc_{s}::service::run']
    fn = next((n for n in names if per_wake(pb, n)), None)
    if fn is None:
        continue
    keys = per_wake(pb, fn)
    per = (loop(pb, fn, keys) - loop(pa, fn, keys)) / UPDATES
    sp = (spin(pb) - spin(pa)) / UPDATES
    wait = next((k for k in keys if k.endswith('Reactor::wait')), None)
    wakes = 0.0 if wait is None else (pb[0][fn][wait][1] - pa[0][fn].get(wait, (0, 0))[1]) / UPDATES
    print(f"{s:12} {per:11.0f} {per - sp:13.0f} {wakes:9.3f}")
EOF

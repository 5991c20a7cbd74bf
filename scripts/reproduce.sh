#!/usr/bin/env bash
# Regenerates every number and figure of EXPERIMENTS.md:
#   docs/results/  the paper's Tables 1-3 (text, Markdown, CSV), the error-rule sweeps and
#                  the sensitivity runs;
#   docs/figures/  the paper's figures (PNG) for the three presets.
# Usage: scripts/reproduce.sh            (builds target/release/stc first)
#        STC=/path/to/stc scripts/reproduce.sh
# Takes about a minute on 2 cores. Results do not depend on the machine or on --jobs.
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ -z "${STC:-}" ]]; then
    cargo build --release -p stc
    STC=target/release/stc
fi
RESULTS=docs/results
FIGURES=docs/figures
mkdir -p "$RESULTS" "$FIGURES"

run() { # run NAME ARGS...: stdout to NAME.txt, timing line on the terminal
    local name=$1
    shift
    echo "+ stc $*" >&2
    "$STC" "$@" > "$RESULTS/$name.txt"
}

# The tables (100 runs per strategy, seed 1, as in EXPERIMENTS.md).
for t in 1 2 3; do
    run "table$t" montecarlo --table "$t" --runs 100 --seed 1 \
        --csv "$RESULTS/table$t.csv" --markdown "$RESULTS/table$t.md"
done

# The sweeps that chose the error rule's thresholds.
for t in 1 2 3; do
    run "sweep$t" montecarlo --table "$t" --runs 100 --seed 1 --sweep-error \
        --csv "$RESULTS/sweep$t.csv" --markdown "$RESULTS/sweep$t.md"
done

# Sensitivity to the (unpublished) initial-pose distributions.
run table1-radius-20 montecarlo --table 1 --start-radius 20 --markdown "$RESULTS/table1-radius-20.md"
run table2-radius-10 montecarlo --table 2 --start-radius 10 --markdown "$RESULTS/table2-radius-10.md"
run table2-radius-70 montecarlo --table 2 --start-radius 70 --markdown "$RESULTS/table2-radius-70.md"

# Issue 6's table: the realistic P3-DX over the delayed, lossy channel, 20 seeds per cell.
echo "+ scripts/channel_table.py $STC" >&2
python3 scripts/channel_table.py "$STC" > "$RESULTS/channel.md"

# The figures: Fig. 3-4 (paper-reach), 5-6 (paper-track), 9-11 (paper-experiment).
for p in paper-reach paper-track paper-experiment; do
    echo "+ stc plot --preset $p --out $FIGURES --format png" >&2
    "$STC" plot --preset "$p" --out "$FIGURES" --format png > /dev/null
done
echo "done: $RESULTS/ and $FIGURES/" >&2

#!/usr/bin/env bash
# One sitting of the speed measurements behind docs/hardware.md "Real-time budget" and README
# "Performance", in one go on an otherwise idle machine, every result kept in OUT:
#
#   benchmarks/speed_sitting.sh OUT [BASELINE]      # BASELINE: a commit to compare (28af90a)
#
# 1. one control step of every shipped mechanism x controller and of the robots built
#    outside the package (bench_controller_step.py --foreign, 3 interleaved rounds);
# 2. Slotine-Li's readiness on two foreign 8-body robots, first run and from the regressor
#    cache, with the kernels' one-time compilation (bench_slotine_li_ready.py);
# 3. circle_full sampled at 1 ms against the MuJoCo script, whole processes (peer_mujoco.py);
# 4. the continuous `drake-rbfn simulate circle_full`, this tree against BASELINE, whole
#    processes interleaved (BASELINE checked out in a git worktree, run with the same
#    interpreter through PYTHONPATH);
# 5. the paper's reproduction and its check against the recorded numbers.
#
# The 64-trial Slotine-Li tune (docs/tuning.md) takes tens of minutes and is its own command:
#   /usr/bin/time drake-rbfn tune circle_slotine_li --out OUT/tune_circle_slotine_li --workers 2
set -euo pipefail
out="${1:?usage: benchmarks/speed_sitting.sh OUT [BASELINE]}"
baseline="${2:-28af90a}"
here="$(cd "$(dirname "$0")/.." && pwd)"
python="${PYTHON:-python}"
mkdir -p "$out"
echo "load average at the start: $(cut -d' ' -f1-3 /proc/loadavg)" | tee "$out/load.txt"

"$python" "$here/benchmarks/bench_controller_step.py" --foreign --steps 1000 --rounds 3 \
    --json "$out/step.json" | tee "$out/step.txt"
"$python" "$here/benchmarks/bench_slotine_li_ready.py" --rounds 3 --json "$out/ready.json" \
    | tee "$out/ready.txt"
"$python" "$here/benchmarks/peer_mujoco.py" --case circle_full --sampled --processes \
    --rounds 3 --json "$out/peer_sampled.json" | tee "$out/peer_sampled.txt"

old="$(mktemp -d)/baseline"
git -C "$here" worktree add --detach "$old" "$baseline" >/dev/null
trap 'git -C "$here" worktree remove --force "$old"' EXIT
: > "$out/continuous.txt"
for round in 1 2 3; do
  for tree in baseline this; do
    src="$here/src"; [ "$tree" = baseline ] && src="$old/src"
    start=$(date +%s.%N)
    PYTHONPATH="$src" "$python" -m drake_rbfn.cli simulate circle_full --out "$out/sim_$tree" \
        > "$out/sim_$tree.log" 2>&1
    end=$(date +%s.%N)
    echo "$tree round $round: $(echo "$end - $start" | bc) s whole process; $(grep -o 'wall [0-9.]* s' "$out/sim_$tree.log")" \
        | tee -a "$out/continuous.txt"
  done
done

start=$(date +%s.%N)
"$python" -m drake_rbfn.cli reproduce --out "$out/reproduce" --jobs 2 > "$out/reproduce.log" 2>&1
end=$(date +%s.%N)
echo "reproduce: $(echo "$end - $start" | bc) s" | tee "$out/reproduce.txt"
"$python" "$here/../shared/paper_cases/check.py" "$out/reproduce/summary.json" \
    | tee -a "$out/reproduce.txt" || true
echo "load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$out/load.txt"

#!/usr/bin/env bash
# Training throughput of two versions of the code on this machine, interleaved: for each round, the issue-17 command
# (`bench_train.py --preset small --threads 2`: one process, everything trained) and the shipped tracking stage's
# setting (two data-parallel processes x 1 thread, num_workers=0, freeze_backbone=true), each on OLD (a commit, run
# from a temporary git worktree) and on this working tree; round 2 runs them in the reverse order. One JSON per run
# (bench_train.py's output) into OUT; a summary table (clips / s and the ratio to OLD's issue command in that round)
# at the end, and the median over the rounds of the shipped stage's ratio. Needs an otherwise idle machine: every
# figure is a wall-clock rate.
#   OLD=<commit> [ROUNDS=2] [STEPS=20] [OUT=docs/results/throughput/s18] bash benchmarks/throughput_code_ab.sh
set -euo pipefail
cd "$(dirname "$0")/.."
. .venv/bin/activate
: "${OLD:?set OLD to the commit to compare against}"
ROUNDS=${ROUNDS:-2}
STEPS=${STEPS:-20}
OUT=${OUT:-docs/results/throughput/s18}
mkdir -p "$OUT"
old_tree=$(mktemp -d)
trap 'git worktree remove --force "$old_tree" >/dev/null 2>&1 || rm -rf "$old_tree"' EXIT
git worktree add --detach "$old_tree" "$OLD" >/dev/null
run() {  # code(old|new) name args...
  local code=$1 name=$2; shift 2
  local src=src; [ "$code" = old ] && src="$old_tree/src"
  PYTHONPATH=$src python benchmarks/bench_train.py --preset small --steps "$STEPS" "$@" \
    2>/dev/null | python -c 'import json,sys; t=sys.stdin.read(); print(t[t.index("{"):])' > "$OUT/r${round}_${code}_${name}.json"
  echo "round $round $code $name: $(python -c 'import json,sys; print(round(json.load(open(sys.argv[1]))["clips_per_s"], 3))' "$OUT/r${round}_${code}_${name}.json") clips/s"
}
issue=(--threads 2)
stage=(--nproc 2 --threads 1 --set num_workers=0 --set freeze_backbone=true)
for round in $(seq 1 "$ROUNDS"); do
  if [ $((round % 2)) = 1 ]; then
    run old issue_command "${issue[@]}"; run new issue_command "${issue[@]}"
    run new shipped_stage "${stage[@]}"; run old shipped_stage "${stage[@]}"
  else
    run old shipped_stage "${stage[@]}"; run new shipped_stage "${stage[@]}"
    run new issue_command "${issue[@]}"; run old issue_command "${issue[@]}"
  fi
done
python - "$OUT" "$ROUNDS" <<'PY'
import json, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
print("| run | " + " | ".join(f"round {r} clips / s | ratio" for r in range(1, rounds + 1)) + " |")
print("|---|" + "---|---|" * rounds)
for code in ("old", "new"):
    for name in ("issue_command", "shipped_stage"):
        cells = []
        for r in range(1, rounds + 1):
            base = json.load(open(f"{out}/r{r}_old_issue_command.json"))["clips_per_s"]
            v = json.load(open(f"{out}/r{r}_{code}_{name}.json"))["clips_per_s"]
            cells.append(f"{v:.3f} | {v / base:.2f}")
        print(f"| {code} code, {name.replace('_', ' ')} | " + " | ".join(cells) + " |")
for code in ("old", "new"):  # the host drifts between rounds: the median of the within-round ratios
    median = statistics.median(json.load(open(f"{out}/r{r}_{code}_shipped_stage.json"))["clips_per_s"]
                               / json.load(open(f"{out}/r{r}_old_issue_command.json"))["clips_per_s"]
                               for r in range(1, rounds + 1))
    print(f"{code} code, shipped stage / old code's issue command: median {median:.2f} over {rounds} rounds")
PY

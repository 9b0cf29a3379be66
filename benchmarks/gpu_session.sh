#!/usr/bin/env bash
# One GPU call of issue 25's experiments: time to quality of the default recipe (alone on the GPU),
# then sweeps side by side (benchmarks/sweep.py, every run of every sweep at once), then the four
# benchmark sets of every run on the CPU env (benchmarks/evaluate_runs.py), packed into OUT/runs.tgz.
#
#   bash benchmarks/gpu_session.sh OUT TTQ_SEED|- DEADLINE_S 'STEPS|SEEDS|NAME=ARGS|NAME=ARGS' ...
#   bash benchmarks/gpu_session.sh $OUT - 400 "36454400|0 1 2|TG3=--gamma 0.97 ..." "34226176|1 2|recipe="
#
# TTQ_SEED "-" skips the time-to-quality stage; EVAL=0 skips the evaluation (run it on any CPU later). Each JAX process gets 8% of the GPU's memory, so that
# up to 12 runs share one card, and MPS (where it starts) runs their small kernels at once.
# Runs longer than one call: TIME_BUDGET=S sets the runs' --time-budget (the steps then drive the
# schedules), the deadline stops them with SIGTERM (each writes its checkpoint), KEEP=1 packs every run
# folder with its latest checkpoint into OUT/keep.tgz, and RESUME_FROM=DIR (that file, brought to the
# next call) unpacks it and continues each run (sweep.py --resume).
# OUT gets few files (a call brings back 8 at most): machine.txt, runs.tgz (every log, run folder and
# result, no checkpoints), keep.tgz and ttq_sK.json.
set -u
OUT=$(realpath "$1") TTQ_SEED=$2 DEADLINE=$3
shift 3
REPO=$(realpath "$(dirname "$0")/..")
R=/tmp/gpu_session
mkdir -p "$R"
cd "$R" || exit 1  # not the checkout: its quad_envs/ folder would shadow the installed package
export XLA_PYTHON_CLIENT_MEM_FRACTION=0.08 PYTHONUNBUFFERED=1
{ nvidia-smi -L; lscpu | grep 'Model name'; nproc; } >"$OUT/machine.txt" 2>&1
if [ "${MPS:-1}" = 1 ] && command -v nvidia-cuda-mps-control >/dev/null; then
  if nvidia-cuda-mps-control -d && timeout 60 python -c "import jax.numpy as n; print(n.ones(3).sum())"; then
    echo "MPS on" >>"$OUT/machine.txt"
  else
    echo quit | nvidia-cuda-mps-control; echo "MPS failed, off" >>"$OUT/machine.txt"
  fi
fi
resume=()
if [ -n "${RESUME_FROM:-}" ]; then
  for f in "$RESUME_FROM"/*.tgz; do tar xzf "$f" -C "$R" || exit 1; done
  resume=(--resume)
fi
budget=()
[ -n "${TIME_BUDGET:-}" ] && budget=(--time-budget "$TIME_BUDGET")
if [ "$TTQ_SEED" != "-" ]; then
  timeout 240 python "$REPO/benchmarks/time_to_quality.py" --time-budget 120 --out "$R/ttq_s$TTQ_SEED" \
    --json "$R/ttq_s$TTQ_SEED.json" -- --seed "$TTQ_SEED" >"$R/ttq_s$TTQ_SEED.log" 2>&1
  echo "ttq: rc $?, $(tail -1 "$R/ttq_s$TTQ_SEED.log")"
  cp "$R/ttq_s$TTQ_SEED.json" "$OUT/" 2>/dev/null
fi
i=0
for spec in "$@"; do
  IFS='|' read -r -a part <<<"$spec"
  configs=()
  for c in "${part[@]:2}"; do configs+=(--config "$c"); done
  n=$(( $(wc -w <<<"${part[1]}") * ${#configs[@]} ))  # every run of the sweep at once
  # shellcheck disable=SC2086
  timeout $((DEADLINE + 120)) python "$REPO/benchmarks/sweep.py" "$R/sweep$i" --seeds ${part[1]} \
    --total-steps "${part[0]}" --parallel "$n" --deadline "$DEADLINE" "${budget[@]}" "${resume[@]}" \
    "${configs[@]}" >>"$R/sweep$i.log" 2>&1 &
  i=$((i + 1))
done
wait
cat "$R"/sweep*.log 2>/dev/null
if [ "${EVAL:-1}" = 1 ]; then
  find "$R" -name policy.npz -printf '%h\n' | sort | JAX_PLATFORMS=cpu xargs -P 12 -I{} \
    sh -c "timeout 150 python '$REPO/benchmarks/evaluate_runs.py' {} >{}/evaluate.log 2>&1; echo '{}: rc' \$?"
fi
tar czf "$OUT/runs.tgz" -C "$R" --exclude=checkpoints --exclude='jax_checkpoint*' --exclude='*tfevents*' .
if [ "${KEEP:-0}" = 1 ]; then
  (cd "$R" && tar czf "$OUT/keep.tgz" --exclude='*.prev.*' --exclude='*tfevents*' $(dirname sweep*/*/run.json))
fi

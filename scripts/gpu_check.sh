#!/usr/bin/env bash
# The HP-MountainCar-v0 pipeline on CUDA and on the CPU: each run's stage times (timings.csv)
# side by side, and the step-50 table of each (results.csv). Run it on a machine with a GPU:
#   bash scripts/gpu_check.sh [OUT_DIR] [extra hp-analyze run options, e.g. --quick]
# Without a CUDA device it says so and exits with status 3, running nothing.
# GPU_CHECK_DEVICE=cpu runs the script's own check without a GPU (both runs on the CPU).
set -euo pipefail
PY=${PY:-.venv/bin/python}
OUT=${1:-runs/gpu_check}
shift || true
ACCEL=${GPU_CHECK_DEVICE:-cuda}
if [ "$ACCEL" = cuda ]; then
    if ! "$PY" -c "import sys, torch; sys.exit(0 if torch.cuda.is_available() else 1)"; then
        echo "gpu_check: no CUDA device here (torch.cuda.is_available() is False): not run"
        exit 3
    fi
    "$PY" -c "import torch; print('GPU:', torch.cuda.get_device_name(0), '| torch', torch.__version__)"
fi
mkdir -p "$OUT"
for run in accelerator:"$ACCEL" cpu:cpu; do
    folder=${run%%:*} device=${run#*:}
    "$PY" -m sb3_hiddenparam run --env HP-MountainCar-v0 --device "$device" \
        --out "$OUT/$folder" --no-progress "$@" > "$OUT/$folder.log" 2>&1 || {
        tail -20 "$OUT/$folder.log"; exit 1; }
done
"$PY" - "$OUT" "$ACCEL" <<'EOF'
import sys
from pathlib import Path

import pandas as pd

out = Path(sys.argv[1])
accel = sys.argv[2] if sys.argv[2] != "cpu" else "cpu, as the accelerator"
folders = {accel: out / "accelerator", "cpu": out / "cpu"}
times = {d: pd.read_csv(f / "timings.csv").set_index("part")["seconds"] for d, f in folders.items()}
table = pd.DataFrame({f"{d} (s)": t for d, t in times.items()})
table["speed-up"] = table["cpu (s)"] / table[f"{accel} (s)"]
print("\nStage times\n")
print(table.round(2).to_markdown())
results = {d: pd.read_csv(f / "results.csv") for d, f in folders.items()}
last = {d: r[r["step"] == r["step"].max()].set_index("features")["mean"] for d, r in results.items()}
compare = pd.DataFrame(last)
compare["difference"] = compare[accel] - compare["cpu"]
print("\nLast step (mean over the evaluation sets)\n")
print(compare.round(3).to_markdown())
EOF

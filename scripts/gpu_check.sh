#!/usr/bin/env bash
# The HP-MountainCar-v0 pipeline on CUDA and on the CPU: each run's stage times (timings.csv)
# side by side, and the last-step table of each (results.csv). Run it on a machine with a GPU:
#   bash scripts/gpu_check.sh [OUT_DIR] [extra hp-analyze run options, e.g. --quick]
# Without a CUDA device it says so and exits with status 3, running nothing.
# GPU_CHECK_DEVICE=cpu runs the script's own check without a GPU (both runs on the CPU).
# Both runs are made in one process by scripts/gpu_check.py.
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
exec "$PY" "$(dirname "$0")/gpu_check.py" "$OUT" "$ACCEL" "$@"

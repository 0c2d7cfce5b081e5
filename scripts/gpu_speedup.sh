#!/usr/bin/env bash
# The paper's figure-1a setting on an NVIDIA GPU: batch 1, H = 256, N from 1 to 100, every method of
# `python -m minirt bench-inference` (the four kernels and minirt's own net), kernels replayed as CUDA
# graphs. It takes about two minutes on one GPU and writes results/speedup_gpu.json (and a copy under
# $OUT when that is set, as on a lent device machine). Run it from the repository root:
#
#     bash scripts/gpu_speedup.sh            # refuses to replace a stored result
#     bash scripts/gpu_speedup.sh --overwrite
#
# It needs a Python whose torch sees a CUDA device ($PYTHON, else python3); minirt is installed into
# it from this checkout (no dependencies fetched) if it cannot import minirt yet.
set -euo pipefail
PYTHON=${PYTHON:-python3}
OUTFILE=results/speedup_gpu.json
"$PYTHON" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)" || {
    echo "error: $PYTHON has no CUDA device (torch.cuda.is_available() is false)" >&2; exit 2; }
"$PYTHON" -c "import minirt" 2>/dev/null || "$PYTHON" -m pip install -q --no-deps -e .
"$PYTHON" -m minirt bench-inference --device cuda --cuda-graph --batches 1 --threads 1 \
    --layers 1 2 3 5 10 20 30 50 100 --out "$OUTFILE" "$@"
if [ -n "${OUT:-}" ]; then cp "$OUTFILE" "$OUT/"; fi

#!/usr/bin/env bash
# Run the scaling and basin benchmarks on a GPU machine and keep the results in
# benchmarks/results/gpu/ (and under $OUT when set, a folder that a remote runner copies back).
#
#   bash benchmarks/gpu.sh [--quick]
#
# Needs a Python environment with the package and a CUDA build of jax (`pip install -e .` and
# `pip install -U "jax[cuda12]"`); the device machine has no network, so carry a prepared
# environment or use one installed there. The package itself never needs a GPU.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -f .venv/bin/activate ]; then . .venv/bin/activate; fi
QUICK="${1:-}"
export KRESLING_BENCH_RESULTS="$PWD/benchmarks/results/gpu"
export XLA_PYTHON_CLIENT_PREALLOCATE=false   # so memory_stats shows what the runs use
mkdir -p "$KRESLING_BENCH_RESULTS"
nvidia-smi > "$KRESLING_BENCH_RESULTS/nvidia-smi.txt" 2>&1 || true
python - <<'PY' | tee "$KRESLING_BENCH_RESULTS/devices.txt"
import jax
print("jax", jax.__version__, "backend", jax.default_backend(), "devices", jax.devices())
if jax.default_backend() != "gpu":
    print("WARNING: no GPU backend; the numbers below are CPU numbers")
PY
status=0
run() { echo "== $*"; timeout "${BENCH_TIMEOUT:-1500}" "$@" || { echo "FAILED ($?): $*"; status=1; }; }
run python benchmarks/scaling.py $QUICK
if python -c "import kresling_jax.basins" 2>/dev/null; then
  run python benchmarks/basin_accuracy.py $QUICK
  if [ -f benchmarks/basin_throughput.py ]; then run python benchmarks/basin_throughput.py $QUICK; fi
fi
if [ -n "${OUT:-}" ]; then cp -r "$KRESLING_BENCH_RESULTS" "$OUT/"; fi
exit $status

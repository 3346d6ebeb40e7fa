#!/usr/bin/env bash
# Issue 13's figures back to back on one machine (run it alone: nothing else on the cores).
# usage: bash benchmarks/side_by_side.sh PROTOTYPE_SPECIMEN.h5 [LOG]
#   PROTOTYPE_SPECIMEN.h5: `erodem pack examples/prototype.toml -o PROTOTYPE_SPECIMEN.h5`
set -u
cd "$(dirname "$0")/.."
spec=${1:?the packed prototype specimen}; log=${2:-side_by_side.log}
export OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=2
echo "== start $(date -u +%H:%M:%S) load $(cat /proc/loadavg)" >> "$log"
python benchmarks/dem_throughput.py --case a --steps 200 >/dev/null 2>&1   # compile caches (not timed)
echo "== peers $(date -u +%H:%M:%S)" >> "$log"
bash ../shared/peers/run.sh 40k 1 2 >> "$log" 2>&1
echo "== erodem $(date -u +%H:%M:%S) load $(cat /proc/loadavg)" >> "$log"
python benchmarks/dem_throughput.py --case a --threads 1 2 >> "$log" 2>&1
python benchmarks/dem_throughput.py --case a --threads 1 2 >> "$log" 2>&1
echo "== pack $(date -u +%H:%M:%S) load $(cat /proc/loadavg)" >> "$log"
python benchmarks/pack_time.py --cases test-model,prototype --threads 2 >> "$log" 2>&1
echo "== prototype wall time $(date -u +%H:%M:%S) load $(cat /proc/loadavg)" >> "$log"
python benchmarks/prototype_wall_time.py examples/prototype-ramp.toml --specimen "$spec" --threads 2 --window 0.002 >> "$log" 2>&1
echo "== end $(date -u +%H:%M:%S)" >> "$log"

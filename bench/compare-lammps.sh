#!/usr/bin/env bash
# Runs icetank's standard bonded problem in LAMMPS and in icetank on the same machine and core
# count, and prints both throughputs (particle-steps per second) and their ratio.
#   bench/compare-lammps.sh [ELEMENTS=50220] [STEPS=2000] [CORES=2] [WARMUP=3000]
# LAMMPS comes from PyPI (`lammps[mpi]`: BPM, GRANULAR, MPICH) in a throwaway virtual
# environment (set LAMMPS_VENV to reuse one).
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-50220}
STEPS=${2:-2000}
CORES=${3:-2}
WARMUP=${4:-3000}

venv=${LAMMPS_VENV:-}
if [ -z "$venv" ]; then
  venv=$(mktemp -d)/lammps-venv
fi
if [ ! -x "$venv/bin/lmp" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q 'lammps[mpi]'
fi

# The same cell count as `icetank bench --particles N` (icetank_core::bench::cells_for).
read -r NX NY < <(python3 -c "
n=$N; ny=max(1,round((n/(10*59/34))**0.5)); nx=max(1,round(n/(10*ny))); print(nx, ny)")

cargo build --release -q
work=$(mktemp -d)
trap 'rm -rf "$work"; [ -z "${LAMMPS_VENV:-}" ] && rm -rf "$(dirname "$venv")"' EXIT
"$venv/bin/mpirun" -np "$CORES" "$venv/bin/lmp" -in bench/standard.lmp -log "$work/log.lammps" \
  -var nx "$NX" -var ny "$NY" -var warmup "$WARMUP" -var steps "$STEPS" > "$work/out.txt" 2>&1 || {
  tail -30 "$work/out.txt"; exit 1; }
loop=$(grep "^Loop time" "$work/log.lammps" | tail -1)
lmp_time=$(echo "$loop" | awk '{print $4}')
lmp_atoms=$(echo "$loop" | awk '{print $(NF-1)}')
bonds0=$(grep -m1 "new total" "$work/out.txt" | awk "{print \$NF}" || echo "?")
bw=$(grep "ICETANK_BONDS_AFTER_WARMUP" "$work/out.txt" | awk '{print $2}')
be=$(grep "ICETANK_BONDS_AT_END" "$work/out.txt" | awk '{print $2}')
lmp_rate=$(python3 -c "print($lmp_atoms*$STEPS/$lmp_time)")
bondfrac=$(grep -A 12 "^Loop time" "$work/log.lammps" | tail -12 | grep "^Bond" | awk '{print $NF}' || true)

ice=$(./target/release/icetank bench --particles "$N" --steps "$STEPS" --warmup "$WARMUP" --threads "$CORES" --json)
ice_rate=$(echo "$ice" | python3 -c "import json,sys; print(json.load(sys.stdin)['particle_steps_per_s'])")
ice_kernel=$(echo "$ice" | python3 -c "import json,sys; print(json.load(sys.stdin)['kernel'])")
ice_broken=$(echo "$ice" | python3 -c "import json,sys; d=json.load(sys.stdin); print(d['broken_bonds_after_warmup'], d['broken_bonds'], d['n_bonds'])")

echo "standard problem, $lmp_atoms elements ($NX × $NY cells), $STEPS steps after $WARMUP warm-up, $CORES cores"
printf "LAMMPS  (%s MPI ranks): %.4e particle-steps/s  (bond share of the step: %s%%)\n" "$CORES" "$lmp_rate" "${bondfrac:-?}"
printf "icetank (%s threads, %s kernel):   %.4e particle-steps/s\n" "$CORES" "$ice_kernel" "$ice_rate"
python3 -c "print('ratio icetank / LAMMPS: %.2f' % ($ice_rate/$lmp_rate))"
python3 -c "
b0=float('${bonds0}') if '${bonds0}'!='?' else float('nan'); bw=float('${bw}'); be=float('${be}')
print('broken bonds  LAMMPS: %d after warm-up, %d at the end (of %d)' % (b0-bw, b0-be, b0))"
read -r iw ie nb <<< "$ice_broken"
echo "broken bonds icetank: $iw after warm-up, $ie at the end (of $nb)"

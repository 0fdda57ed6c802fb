#!/usr/bin/env bash
# What `--record` costs `hips demo`: runs the demo N times with and without --record,
# alternating (so machine load hits both alike), and prints the wall times and the median
# overhead as JSON. CPU time (user + sys of the process) is reported beside the wall time: on a
# shared machine it is the steadier of the two.
#
#   bench/record_overhead.sh [HIPS_BINARY] [N] [-- extra demo args, e.g. --oracle]
#
# Default binary: target/release/hips. The demo's own `elapsed_s` (the HIPS loop, without the
# preplan search) is reported beside the wall time.
set -euo pipefail
bin=${1:-target/release/hips}
n=${2:-3}
shift $(( $# >= 2 ? 2 : $# ))
[[ "${1:-}" == "--" ]] && shift
extra=("$@")
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
plain=() ; rec=() ; plain_loop=() ; rec_loop=() ; plain_cpu=() ; rec_cpu=()
for i in $(seq 1 "$n"); do
  for mode in plain rec; do
    args=(demo --out "$tmp/$mode$i" "${extra[@]}")
    [[ $mode == rec ]] && args+=(--record "$tmp/$mode$i.mcap")
    t0=$(date +%s.%N)
    /usr/bin/time -f "%U %S" -o "$tmp/$mode$i.time" "$bin" "${args[@]}" > "$tmp/$mode$i.log" 2>&1
    t1=$(date +%s.%N)
    wall=$(echo "$t1 - $t0" | bc)
    cpu=$(awk '{print $1 + $2}' "$tmp/$mode$i.time")
    loop=$(python3 -c "import json,sys;print(json.load(open(sys.argv[1]))['elapsed_s'])" "$tmp/$mode$i/summary.json")
    if [[ $mode == plain ]]; then plain+=("$wall"); plain_loop+=("$loop"); plain_cpu+=("$cpu"); else rec+=("$wall"); rec_loop+=("$loop"); rec_cpu+=("$cpu"); fi
  done
done
size=$(stat -c %s "$tmp/rec1.mcap")
python3 - "$size" "${#plain[@]}" "${plain[@]}" "${rec[@]}" "${plain_loop[@]}" "${rec_loop[@]}" "${plain_cpu[@]}" "${rec_cpu[@]}" <<'EOF'
import json, statistics, sys
size = int(sys.argv[1]); n = int(sys.argv[2]); v = [float(x) for x in sys.argv[3:]]
plain, rec, pl, rl, pc, rc = (v[k*n:(k+1)*n] for k in range(6))
mp, mr = statistics.median(plain), statistics.median(rec)
med = statistics.median
print(json.dumps({
    "runs": n, "wall_s_plain": plain, "wall_s_record": rec,
    "loop_s_plain": pl, "loop_s_record": rl,
    "median_overhead_percent": 100 * (mr - mp) / mp,
    "cpu_s_plain": pc, "cpu_s_record": rc,
    "median_cpu_overhead_percent": 100 * (med(rc) - med(pc)) / med(pc),
    "median_loop_overhead_percent": 100 * (statistics.median(rl) - statistics.median(pl)) / statistics.median(pl),
    "mcap_bytes": size,
}, indent=1))
EOF

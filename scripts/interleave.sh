#!/usr/bin/env bash
# Interleaved miss-rate comparison (issue 8's soak target, measured so that the machine's
# drift cannot decide it): short blocks of, in turn,
#   ring         the raw iceoryx2 ring (as scripts/soak.sh runs it) on the loop's CPU,
#   graph        the default graph, realtime 1 kHz, placed (`--loop-cpu`), saving an .rrd,
#   ring+beside  the ring on the loop's CPU while a default graph runs on the other CPUs
#                (what the ring does when the rest of the machine is as busy as the graph
#                keeps it),
#   graph+control  the placed graph with the soak's control traffic (a `balance swap` every
#                10 s, a `balance push` every 7 s; not in the default set),
# repeated for some rounds; then the misses of each variant, per block and in total.
# Not part of `cargo test`; run it alone on the machine (it measures timing); needs jq and
# a release build (BALANCE=/path/to/balance for another binary).
#
#   scripts/interleave.sh                      # 4 rounds of 30-s blocks (about 7 minutes)
#   scripts/interleave.sh --rounds 8 --seconds 60 --loop-cpu 0
#   scripts/interleave.sh --variants graph,graph+control --seconds 60
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
balance="${BALANCE:-$root/target/release/balance}"
rounds=4
seconds=30
variants=(ring graph ring_beside)
loop_cpu=auto
while [ $# -gt 0 ]; do
  case "$1" in
    --rounds) rounds=$2; shift 2 ;;
    --seconds) seconds=$2; shift 2 ;;
    --loop-cpu) loop_cpu=$2; shift 2 ;;
    --variants) IFS=, read -r -a variants <<<"${2//+/_}"; shift 2 ;;
    -h|--help) sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "interleave: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
for v in rounds seconds; do
  if ! [[ "${!v}" =~ ^[0-9]+$ ]] || [ "${!v}" -lt 1 ]; then
    echo "interleave: --$v must be a whole number of at least 1 (got ${!v})" >&2; exit 2
  fi
done
[ -x "$balance" ] || { echo "interleave: no binary at $balance; run \`cargo build --release\` first" >&2; exit 2; }
command -v jq >/dev/null || { echo "interleave: needs jq (apt-get install jq)" >&2; exit 2; }
all=$(taskset -cp $$ | sed 's/.*: //')
cpus=$(tr ',' '\n' <<<"$all" | awk -F- '{ for (c = $1; c <= ($2 == "" ? $1 : $2); c++) print c }')
[ "$(wc -l <<<"$cpus")" -ge 2 ] || { echo "interleave: needs two CPUs or more (this shell may use $all)" >&2; exit 2; }
[ "$loop_cpu" = auto ] && loop_cpu=$(tail -1 <<<"$cpus")
grep -qx "$loop_cpu" <<<"$cpus" || { echo "interleave: --loop-cpu $loop_cpu is not one of the CPUs $all" >&2; exit 2; }
others=$(grep -vx "$loop_cpu" <<<"$cpus" | paste -sd,)
# This script keeps off the loop's CPU, as the soak's does.
taskset -a -p -c "$others" $$ >/dev/null
work="$(mktemp -d "${TMPDIR:-/tmp}/balance-interleave-XXXXXX")"
trap 'rm -rf "$work"' EXIT
# Pauses that start no process (as in scripts/soak.sh).
mkfifo "$work/pause"
exec {pause_fd}<>"$work/pause"
pause() { read -r -t "$1" -u "$pause_fd" _ || true; }
rate=1000

ring() {
  local d="interleave-ring-$$" n=$(( seconds * rate ))
  taskset -c "$loop_cpu" "$balance" bench-ring --domain "$d" --index 1 --count "$n" --wait event &
  local r1=$!
  taskset -c "$loop_cpu" "$balance" bench-ring --domain "$d" --index 2 --count "$n" --wait event &
  local r2=$!
  taskset -c "$loop_cpu" "$balance" bench-ring --domain "$d" --index 0 --count "$n" --rate-hz "$rate" \
    --wait event --out "$work/ring.json"
  wait "$r1" "$r2"
  "$balance" clean --domain "$d" >/dev/null
  echo "$(jq .deadline_misses "$work/ring.json") $n"
}
graph() {
  taskset -c "$all" "$balance" launch --mode realtime --rate-hz "$rate" --duration "$seconds" --quiet \
    --viewer none --save "$work/g.rrd" --loop-cpu "$loop_cpu" --summary "$work/g.json" >/dev/null 2>"$work/g.err" ||
    { tail -3 "$work/g.err" >&2; echo "interleave: the graph failed" >&2; exit 1; }
  jq -r '"\(.deadline_misses) \(.ticks)"' "$work/g.json"
}
graph_control() {
  local d="interleave-graph-$$" t=0 n=0 swaps=(pid lqr fuzzy lqr)
  taskset -c "$all" "$balance" launch --mode realtime --rate-hz "$rate" --duration "$seconds" --quiet \
    --viewer none --save "$work/g.rrd" --loop-cpu "$loop_cpu" --domain "$d" --summary "$work/g.json" \
    >/dev/null 2>"$work/g.err" &
  local g=$!
  until "$balance" status --domain "$d" >/dev/null 2>&1 || ! kill -0 "$g" 2>/dev/null; do pause 0.2; done
  while kill -0 "$g" 2>/dev/null; do
    pause 1; t=$(( t + 1 ))
    if [ $(( t % 10 )) = 0 ]; then "$balance" swap "${swaps[$(( n++ % 4 ))]}" --domain "$d" >/dev/null 2>&1 || true; fi
    if [ $(( t % 7 )) = 0 ]; then "$balance" push 0.02 --domain "$d" >/dev/null 2>&1 || true; fi
  done
  wait "$g" || { tail -3 "$work/g.err" >&2; echo "interleave: the graph failed" >&2; exit 1; }
  jq -r '"\(.deadline_misses) \(.ticks)"' "$work/g.json"
}
ring_beside() {
  # A graph on the other CPUs for longer than the ring runs, started a few seconds before.
  taskset -c "$others" "$balance" launch --mode realtime --rate-hz "$rate" --duration $(( seconds + 8 )) \
    --quiet --viewer none --save "$work/b.rrd" >/dev/null 2>&1 &
  local g=$!
  sleep 4
  ring
  wait "$g" || true
}

for v in "${variants[@]}"; do
  case "$v" in
    ring|graph|ring_beside|graph_control) : >"$work/$v" ;;
    *) echo "interleave: unknown variant ${v/_/+} (ring, graph, ring+beside, graph+control)" >&2; exit 2 ;;
  esac
done
names=$(printf '%s, ' "${variants[@]}" | sed 's/_/+/g; s/, $//')
echo "interleave: $rounds rounds of ${seconds}-s blocks ($names), loop CPU $loop_cpu, others $others"
for r in $(seq "$rounds"); do
  for v in "${variants[@]}"; do
    result=$($v)
    echo "$result" >>"$work/$v"
    printf '  round %d  %-14s %s misses of %s\n' "$r" "${v/_/+}" $result
  done
done
echo
echo "interleave report (misses / ticks, per block in order):"
for v in "${variants[@]}"; do
  awk -v name="${v/_/+}" '{ m += $1; t += $2; b = b sprintf("%s%d", NR > 1 ? " " : "", $1) }
    END { printf "  %-14s %6d of %8d (%.3f %%)   blocks: %s\n", name, m, t, 100 * m / t, b }' "$work/$v"
done

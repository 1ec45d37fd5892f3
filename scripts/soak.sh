#!/usr/bin/env bash
# Soak test (issue 8; not part of `cargo test`): the default graph in realtime at 1 kHz for
# a long run, with a `balance swap` every 10 s and a `balance push` every 7 s, then a report
# of deadline misses (against a raw iceoryx2 ring run for as long on the same machine: half
# of it before the graph and half after, in one-minute runs, so that a drift of the machine
# over the session weighs on both alike), the RSS growth of every process (VmRSS from
# /proc/<pid>/status after a warm-up and near the end) and the files the domain left behind.
# Exits 1 if a target is missed:
#   misses per tick <= the ring's, RSS growth <= 5 % for every process, zero leftovers.
#
#   scripts/soak.sh                  # 5 minutes of ring, 10 of graph, 5 of ring
#   scripts/soak.sh --minutes 1      # a quick try
#   scripts/soak.sh --seconds 90 --no-ring --no-logger
#   scripts/soak.sh --loop-cpu 0     # the loop on CPU 0 (default: the last CPU; --no-pin: none)
#   TMPDIR=/dev/shm scripts/soak.sh  # the recording in RAM (no disk write-back)
#
# Placement (`run.loop_cpu`) is on by default when there are two CPUs or more, and the ring's
# three processes then run on the loop's CPU too, so both sides get the same placement.
#
# Needs a release build (`cargo build --release`; BALANCE=/path/to/balance to use another
# binary) and jq. On a shared machine run it alone: it measures timing.
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
balance="${BALANCE:-$root/target/release/balance}"
seconds=600
ring=1
logger=1
warmup=10
loop_cpu=auto
while [ $# -gt 0 ]; do
  case "$1" in
    --minutes) seconds=$(( $2 * 60 )); shift 2 ;;
    --seconds) seconds=$2; shift 2 ;;
    --no-ring) ring=0; shift ;;
    --no-logger) logger=0; shift ;;
    --loop-cpu) loop_cpu=$2; shift 2 ;;
    --no-pin) loop_cpu=none; shift ;;
    -h|--help) sed -n '2,21p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "soak: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
if ! [[ "$seconds" =~ ^[0-9]+$ ]] || [ "$seconds" -lt 30 ]; then
  echo "soak: the run must last at least 30 s (got $seconds); give --seconds 30 or more" >&2
  exit 2
fi
[ -x "$balance" ] || { echo "soak: no binary at $balance; run \`cargo build --release\` first" >&2; exit 2; }
command -v jq >/dev/null || { echo "soak: needs jq (apt-get install jq)" >&2; exit 2; }

if [ "$loop_cpu" = auto ]; then
  # The last CPU this shell may use ("0,1" or "0-3" -> 1 or 3), if it may use two or more.
  last=$(taskset -cp $$ 2>/dev/null | sed 's/.*: //' | tr ',' '\n' | tail -1 | sed 's/.*-//')
  if [ "$(nproc)" -ge 2 ] && [ -n "$last" ]; then loop_cpu=$last; else loop_cpu=none; fi
fi
pin=(); ring_pin=(); graph_cpus=()
if [ "$loop_cpu" != none ]; then
  pin=(--loop-cpu "$loop_cpu"); ring_pin=(taskset -c "$loop_cpu")
  # The launcher may use every CPU this script may: its children place themselves.
  graph_cpus=(taskset -c "$(taskset -cp $$ | sed 's/.*: //')")
  # This script and what it starts (the swap, push and status calls) keep off the loop's CPU,
  # as the logger and the shadows do: the ring's CPU has nothing else either.
  others=$(taskset -cp $$ | sed 's/.*: //' | tr ',' '\n' |
    awk -F- -v l="$loop_cpu" '{ for (c = $1; c <= ($2 == "" ? $1 : $2); c++) if (c != l) printf "%s%d", (n++ ? "," : ""), c }')
  taskset -a -p -c "$others" $$ >/dev/null
fi
rate=1000
domain="soak-$$"
ring_domain="soak-ring-$$"
work="$(mktemp -d "${TMPDIR:-/tmp}/balance-soak-XXXXXX")"
launcher=""
cleanup() {
  if [ -n "$launcher" ] && kill -0 "$launcher" 2>/dev/null; then
    kill -INT "$launcher" 2>/dev/null || true
    wait "$launcher" 2>/dev/null || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT
# The script's own pauses start no process: every process started while the graph runs (even a
# `sleep`) costs the loop misses on this VM, and the ring's half has none. `read -t` on a FIFO
# that nobody writes is bash's own timed wait.
mkfifo "$work/pause"
exec {pause_fd}<>"$work/pause"
pause() { read -r -t "$1" -u "$pause_fd" _ || true; }

# VmRSS and RssAnon [kB] of a process, "gone gone" if it has exited.
rss() {
  awk '/^VmRSS:/ {v=$2} /^RssAnon:/ {a=$2} END {if (v == "") print "gone gone"; else print v, a}' \
    "/proc/$1/status" 2>/dev/null || echo "gone gone"
}
# "pid role" for the launcher and each of its children.
processes() {
  echo "$launcher launcher"
  for pid in $(pgrep -P "$launcher"); do
    role=$(tr '\0' ' ' < "/proc/$pid/cmdline" 2>/dev/null | awk '{ for (i = 2; i <= NF; i++) if ($i == "--name") { print $2 "-" $(i+1); exit } print $2 }')
    echo "$pid ${role:-?}"
  done
}
leftover_files() {
  find /dev/shm /tmp/iceoryx2 -name "balance_$1_*" 2>/dev/null | wc -l
}

# The raw ring, in runs of at most 60 s, for $1 seconds; appends each run's misses and round
# trips ("misses trips") to $work/ring.blocks.
ring_blocks() {
  local left=$1 n
  while [ "$left" -gt 0 ]; do
    n=$(( left < 60 ? left : 60 ))
    local count=$(( n * rate ))
    "${ring_pin[@]}" "$balance" bench-ring --domain "$ring_domain" --index 1 --count "$count" --wait event &
    local r1=$!
    "${ring_pin[@]}" "$balance" bench-ring --domain "$ring_domain" --index 2 --count "$count" --wait event &
    local r2=$!
    "${ring_pin[@]}" "$balance" bench-ring --domain "$ring_domain" --index 0 --count "$count" --rate-hz "$rate" \
      --wait event --out "$work/ring.json"
    wait "$r1" "$r2"
    echo "$(jq .deadline_misses "$work/ring.json") $count" >>"$work/ring.blocks"
    "$balance" clean --domain "$ring_domain" >/dev/null
    left=$(( left - n ))
  done
}
ring_first=$(( seconds / 2 ))
if [ "$ring" = 1 ]; then
  echo "soak: the raw iceoryx2 ring (3 processes, event waits, as the graph's; CPUs: ${loop_cpu/none/any}), first half: ${ring_first} s"
  ring_blocks "$ring_first"
fi

echo "soak: ${seconds} s realtime at ${rate} Hz in domain $domain (swap every 10 s, push every 7 s)"
sinks=(--viewer none)
if [ "$logger" = 1 ]; then sinks=(--viewer none --save "$work/soak.rrd"); fi
"${graph_cpus[@]}" "$balance" launch --mode realtime --rate-hz "$rate" --duration "$seconds" --domain "$domain" \
  --quiet --summary "$work/summary.json" "${sinks[@]}" "${pin[@]}" >"$work/stdout" 2>"$work/stderr" &
launcher=$!

start=$SECONDS
until "$balance" status --domain "$domain" --json >/dev/null 2>&1; do
  if ! kill -0 "$launcher" 2>/dev/null; then cat "$work/stderr" >&2; echo "soak: the graph did not start" >&2; exit 1; fi
  if [ $(( SECONDS - start )) -gt 60 ]; then echo "soak: the graph did not start within 60 s" >&2; exit 1; fi
  pause 0.2
done
t0=$SECONDS

swaps=(pid lqr fuzzy lqr)
swap_ok=0; swap_failed=0; push_ok=0; push_failed=0
next_swap=10; next_push=7; push_sign=1; n_swap=0
next_minute=60; last_misses=0; last_ticks=0; : >"$work/graph.blocks"
sampled_start=0; sampled_end=0
declare -A role_of rss_start anon_start rss_end anon_end
while kill -0 "$launcher" 2>/dev/null; do
  elapsed=$(( SECONDS - t0 ))
  if [ "$sampled_start" = 0 ] && [ "$elapsed" -ge "$warmup" ]; then
    while read -r pid role; do
      role_of[$pid]=$role
      read -r rss_start[$pid] anon_start[$pid] <<<"$(rss "$pid")"
    done < <(processes)
    sampled_start=1
  fi
  if [ "$sampled_end" = 0 ] && [ "$elapsed" -ge $(( seconds - 5 )) ]; then
    for pid in "${!role_of[@]}"; do
      read -r rss_end[$pid] anon_end[$pid] <<<"$(rss "$pid")"
    done
    sampled_end=1
  fi
  if [ "$elapsed" -ge "$next_minute" ]; then
    if st=$("$balance" status --domain "$domain" --json 2>/dev/null); then
      m=$(jq .deadline_misses <<<"$st"); t=$(jq .ticks <<<"$st")
      echo "$(( m - last_misses )) $(( t - last_ticks ))" >>"$work/graph.blocks"
      last_misses=$m; last_ticks=$t
    fi
    next_minute=$(( next_minute + 60 ))
  fi
  if [ "$elapsed" -ge "$next_swap" ] && [ "$elapsed" -lt $(( seconds - 5 )) ]; then
    to=${swaps[$(( n_swap % ${#swaps[@]} ))]}
    if "$balance" swap "$to" --domain "$domain" >/dev/null 2>>"$work/control.err"; then
      swap_ok=$(( swap_ok + 1 )); else swap_failed=$(( swap_failed + 1 )); fi
    n_swap=$(( n_swap + 1 )); next_swap=$(( next_swap + 10 ))
  fi
  if [ "$elapsed" -ge "$next_push" ] && [ "$elapsed" -lt $(( seconds - 5 )) ]; then
    impulse=$([ "$push_sign" = 1 ] && echo 0.02 || echo -0.02)
    if "$balance" push "$impulse" --domain "$domain" >/dev/null 2>>"$work/control.err"; then
      push_ok=$(( push_ok + 1 )); else push_failed=$(( push_failed + 1 )); fi
    push_sign=$(( -push_sign )); next_push=$(( next_push + 7 ))
  fi
  pause 0.2
done
set +e
wait "$launcher"; launch_status=$?
set -e
launcher=""
graph_leftovers=$(leftover_files "$domain")
[ -d "/tmp/balance-$domain" ] && graph_leftovers=$(( graph_leftovers + 1 ))

ring_misses=""
if [ "$ring" = 1 ]; then
  echo "soak: the raw ring, second half: $(( seconds - ring_first )) s"
  ring_blocks $(( seconds - ring_first ))
  ring_misses=$(awk '{ m += $1 } END { print m }' "$work/ring.blocks")
  count=$(awk '{ c += $2 } END { print c }' "$work/ring.blocks")
fi
# The per-tick miss rates [%] of the blocks in file $1, in order.
rates() { awk '$2 > 0 { printf "%s%.3f", (n++ ? " " : ""), 100 * $1 / $2 }' "$1"; }
# "min / median / max" of the per-tick miss rates [%] of the blocks in file $1.
spread() {
  awk '$2 > 0 { print 100 * $1 / $2 }' "$1" | sort -g | awk '{ v[NR] = $1 } END {
    if (NR == 0) { print "n/a"; exit }
    med = (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2
    printf "%.3f / %.3f / %.3f %% over %d minute(s)", v[1], med, v[NR], NR }'
}

fail=0
# Sets $v to PASS or FAIL (and $fail); not called in $(…), whose subshell would lose $fail.
verdict() { if [ "$1" = 1 ]; then v=PASS; else v=FAIL; fail=1; fi; }
pct() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.4f", (b > 0 ? 100 * a / b : 0) }'; }

echo
echo "soak report: ${seconds} s, realtime ${rate} Hz, default graph (lqr, pid, fuzzy$([ "$logger" = 1 ] && echo ", logger to .rrd")); loop CPU ${loop_cpu} (the ring's too)"
if [ ! -s "$work/summary.json" ] || [ "$(jq -r '.error // empty' "$work/summary.json")" != "" ]; then
  echo "  the run failed (launcher exit status $launch_status):"
  tail -5 "$work/stderr" | sed 's/^/    /'
  exit 1
fi
s="$work/summary.json"
ticks=$(jq .ticks "$s"); misses=$(jq .deadline_misses "$s")
echo "  launcher exit status $launch_status; ticks $ticks; fell $(jq .fell "$s"); watchdog events $(jq .watchdog_events "$s"); starvation episodes $(jq .starvation.episodes "$s")"
echo "  swaps $swap_ok ok, $swap_failed refused; pushes $push_ok ok, $push_failed refused; control requests $(jq .control_requests "$s")"
echo "  loop latency p50 / p99 / p99.9 / max: $(jq -r '.latency | "\(.p50_us) / \(.p99_us) / \(.p999_us) / \(.max_us) µs"' "$s")"
echo "  deadline misses: graph $misses of $ticks ticks ($(pct "$misses" "$ticks") %), $(jq .starvation.unmeasured_misses "$s") of them without a measurement either (longest gap $(jq .starvation.longest_unmeasured_ticks "$s") ticks)"
if [ -n "$ring_misses" ]; then
  ok=$(awk -v g="$misses" -v t="$ticks" -v r="$ring_misses" -v c="$count" 'BEGIN { print (g / t <= r / c) ? 1 : 0 }')
  verdict "$ok"
  echo "                   raw ring $ring_misses of $count round trips ($(pct "$ring_misses" "$count") %)  -> $v (graph <= ring)"
  echo "  per-minute miss rate min / median / max: graph $(spread "$work/graph.blocks")"
  echo "                                           ring  $(spread "$work/ring.blocks") (before and after the graph)"
  echo "  per-minute miss rates [%], in order: graph $(rates "$work/graph.blocks")"
  echo "                                       ring  $(rates "$work/ring.blocks")"
else
  echo "                   (no ring run: compare with docs/PERFORMANCE.md, 1 kHz event waits)"
fi
echo "  RSS, VmRSS after ${warmup} s -> 5 s before the end [kB] (RssAnon, the heap, in brackets):"
worst=0
for pid in $(printf '%s\n' "${!role_of[@]}" | sort -n); do
  a=${rss_start[$pid]}; b=${rss_end[$pid]:-gone}
  if [ "$b" = gone ] || [ "$a" = gone ]; then
    printf '    %-16s pid %-8s %s -> %s\n' "${role_of[$pid]}" "$pid" "$a" "$b"
    worst=100
    continue
  fi
  growth=$(awk -v a="$a" -v b="$b" 'BEGIN { printf "%+.2f", 100 * (b - a) / a }')
  printf '    %-16s pid %-8s %8s -> %8s  %7s %%   (%s -> %s)\n' "${role_of[$pid]}" "$pid" "$a" "$b" "$growth" \
    "${anon_start[$pid]}" "${anon_end[$pid]}"
  worst=$(awk -v w="$worst" -v g="$growth" 'BEGIN { print (g > w) ? g : w }')
done
ok=$(awk -v w="$worst" 'BEGIN { print (w <= 5) ? 1 : 0 }')
verdict "$ok"
echo "  largest RSS growth ${worst} %  -> $v (<= 5 %)"
if [ "$logger" = 1 ]; then
  echo "  logger: $(jq -r '.logger | "\(.samples) samples, \(.lost_samples) lost, \(.file.dropped) rows dropped, CPU \(.cpu_share * 1000 | round / 10) % of a core"' "$s"); recording $(du -m "$work/soak.rrd" | cut -f1) MB (deleted)"
fi
verdict "$([ "$graph_leftovers" = 0 ] && echo 1 || echo 0)"
echo "  files the domain left behind: $graph_leftovers  -> $v (zero)"
if [ -s "$work/control.err" ]; then
  echo "  control-plane refusals:"; sort "$work/control.err" | uniq -c | sed 's/^/    /'
fi
if [ "$fail" = 0 ]; then echo "soak: every target met"; else echo "soak: a target was missed (exit status 1)"; fi
exit "$fail"

#!/usr/bin/env bash
# Real-time pacing benchmark: `rotorhild --mode realtime --controller internal:B` and the bare
# loop (`--bare-loop`, the same waits with no work), each with `--pacing spin` and
# `--pacing sleep`, interleaved (spin, sleep, bare spin, bare sleep, then the next round),
# SECONDS each. Prints, per run, the missed deadlines (count and % of steps), the wake lateness
# p50/p99/p99.9/max and the step-compute p99, all read from the run's --summary-json (the
# same HdrHistograms as --histograms), with the 1-minute load average before each run.
#
#   tools/bench-pacing.sh [--seconds 60] [--rounds 1] [--cpu 1] [--spin-us 5] [--no-bare]
#                         [--give-cpu [--spare GLOB]...] [--rt-unthrottled] [-- ROTORHILD-ARGS...]
#
# Options:
#   --seconds N       length of each run (default 60)
#   --rounds N        repeat the four runs N times (default 1)
#   --cpu N           the loop's CPU (rotorhild --cpu; default 1)
#   --spin-us N       the sleep pacing's spin (rotorhild --spin-us; default 5)
#   --no-bare         only the daemon runs
#   --give-cpu        root only: for the benchmark's length, move every other user task (all
#                     threads) and every movable IRQ off the loop's CPU, and restore them after
#                     (what isolcpus=/irqaffinity= do at boot, on a running machine)
#   --spare GLOB      with --give-cpu: leave tasks whose name (comm) matches GLOB where they are
#                     (repeatable; e.g. a supervisor you must not touch)
#   --rt-unthrottled  root only: kernel.sched_rt_runtime_us=-1 for the benchmark's length
#                     (restored after), so the spinning loop runs SCHED_FIFO
#   -- ARGS           passed to every rotorhild run (e.g. --fifo-priority 0)
#
# Environment: ROTORHILD (default: build and use target/release/rotorhild, honouring
# CARGO_TARGET_DIR).
set -euo pipefail

prog=bench-pacing
say() { printf '%s: %s\n' "$prog" "$*" >&2; }
die() { say "error: $*"; exit 2; }
usage() { sed -n '2,/^set -euo/{/^set -euo/d;s/^# \{0,1\}//;p}' "$0" >&2; }

seconds=60 rounds=1 cpu=1 spin_us=5 bare=1 give_cpu=0 unthrottle=0
spare=()
extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --seconds) seconds=${2:?}; shift 2 ;;
    --rounds) rounds=${2:?}; shift 2 ;;
    --cpu) cpu=${2:?}; shift 2 ;;
    --spin-us) spin_us=${2:?}; shift 2 ;;
    --no-bare) bare=0; shift ;;
    --give-cpu) give_cpu=1; shift ;;
    --spare) spare+=("${2:?}"); shift 2 ;;
    --rt-unthrottled) unthrottle=1; shift ;;
    -h|--help) usage; exit 0 ;;
    --) shift; extra=("$@"); break ;;
    *) usage; die "unknown option $1" ;;
  esac
done
for v in seconds rounds cpu spin_us; do
  [[ ${!v} =~ ^[0-9]+$ ]] || die "--${v//_/-} ${!v}: expected a whole number"
done
(( seconds > 0 && rounds > 0 )) || die "--seconds and --rounds must be at least 1"
command -v jq >/dev/null || die "jq is needed to read the summaries"
if (( give_cpu || unthrottle )) && [[ $(id -u) != 0 ]]; then
  die "--give-cpu and --rt-unthrottled change system settings and need root"
fi

root=$(cd "$(dirname "$0")/.." && pwd)
if [[ -z ${ROTORHILD:-} ]]; then
  (cd "$root" && cargo build --release --locked -q -p rotorhild) || die "cargo build failed"
  ROTORHILD=${CARGO_TARGET_DIR:-$root/target}/release/rotorhild
fi
[[ -x $ROTORHILD ]] || die "$ROTORHILD is not an executable"

work=$(mktemp -d "${TMPDIR:-/tmp}/bench-pacing.XXXXXX")
restore=()
cleanup() {
  local i
  for ((i = ${#restore[@]} - 1; i >= 0; i--)); do eval "${restore[i]}" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

read_or() { cat "$1" 2>/dev/null || echo "$2"; }
online=$(read_or /sys/devices/system/cpu/online "?")

if (( unthrottle )); then
  old=$(cat /proc/sys/kernel/sched_rt_runtime_us)
  restore+=("echo $old > /proc/sys/kernel/sched_rt_runtime_us")
  echo -1 > /proc/sys/kernel/sched_rt_runtime_us
fi

if (( give_cpu )); then
  # Every online CPU but the loop's, as a list for taskset and smp_affinity_list.
  rest_list=$(tr ',' '\n' <<<"$online" | while IFS=- read -r a b; do seq "$a" "${b:-$a}"; done |
    grep -vx "$cpu" | paste -sd, -)
  [[ -n $rest_list ]] || die "--give-cpu: no CPU left besides $cpu (online: $online)"
  moved=0
  for task in /proc/[0-9]*/task/[0-9]*; do
    tid=${task##*/}
    readlink "$task/exe" >/dev/null 2>&1 || continue   # kernel threads have no executable
    comm=$(cat "$task/comm" 2>/dev/null) || continue
    skip=0
    for g in "${spare[@]}"; do [[ $comm == $g ]] && skip=1; done
    (( skip )) && continue
    old=$(taskset -pc "$tid" 2>/dev/null | sed 's/.*: //') || continue
    taskset -pc "$rest_list" "$tid" >/dev/null 2>&1 || continue
    restore+=("taskset -pc $old $tid >/dev/null")
    moved=$((moved + 1))
  done
  irqs=0
  for irq in /proc/irq/[0-9]*; do
    [[ -w $irq/smp_affinity_list ]] || continue
    old=$(cat "$irq/smp_affinity_list")
    echo "$rest_list" > "$irq/smp_affinity_list" 2>/dev/null || continue
    restore+=("echo $old > $irq/smp_affinity_list")
    irqs=$((irqs + 1))
  done
  say "--give-cpu: $moved task(s) and $irqs IRQ(s) moved to CPUs $rest_list (restored at the end)"
fi

echo "machine: $(uname -srm), CPUs online $online, loop on CPU $cpu"
echo "kernel.sched_rt_runtime_us $(read_or /proc/sys/kernel/sched_rt_runtime_us ?) of $(read_or /proc/sys/kernel/sched_rt_period_us ?);" \
  "isolated CPUs '$(read_or /sys/devices/system/cpu/isolated '')';" \
  "nohz_full '$(read_or /sys/devices/system/cpu/nohz_full '')';" \
  "cpuidle $(read_or /sys/devices/system/cpu/cpuidle/current_driver none)," \
  "guest_halt_poll_ns $(read_or /sys/module/haltpoll/parameters/guest_halt_poll_ns n/a)"
echo "each run ${seconds} s, ${rounds} round(s); rotorhild ${extra[*]:-}"
echo
fmt='%-10s %-6s %-21s %6s %8s %7s %8s %8s %9s %9s %9s %9s\n'
printf "$fmt" run pacing scheduling load1 steps missed "missed%" "p50 µs" "p99 µs" "p99.9 µs" "max µs" "step99 µs"

us() { awk -v n="$1" 'BEGIN { if (n == "" || n == "null") print "-"; else printf "%.1f", n / 1000 }'; }

one() { # name pacing [rotorhild args...]
  local name=$1 pacing=$2; shift 2
  local sum=$work/$name-$pacing.json err=$work/$name-$pacing.err load
  load=$(cut -d' ' -f1 /proc/loadavg)
  if ! "$ROTORHILD" "$@" --pacing "$pacing" --cpu "$cpu" --spin-us "$spin_us" \
      --duration "${seconds}s" --summary-json "$sum" "${extra[@]}" >"$work/out" 2>"$err"; then
    say "$name --pacing $pacing failed:"; cat "$err" >&2; return 1
  fi
  local sched wake steps missed
  sched=$(grep -m1 '^rotorhild: pacing: ' "$err" | grep -o 'SCHED_[A-Z]*\( nice -20\| [0-9]*\)\?' | head -1)
  steps=$(jq -r .steps "$sum"); missed=$(jq -r .missed_deadlines "$sum")
  wake=$(jq -c '.latency.wake_lateness_ns // .wake_lateness_ns' "$sum")
  printf "$fmt" "$name" "$(jq -r .pacing "$sum")" "${sched// /_}" "$load" "$steps" "$missed" \
    "$(awk -v m="$missed" -v s="$steps" 'BEGIN { printf "%.3f", s ? 100 * m / s : 0 }')" \
    "$(us "$(jq -r .p50 <<<"$wake")")" "$(us "$(jq -r .p99 <<<"$wake")")" \
    "$(us "$(jq -r .p999 <<<"$wake")")" "$(us "$(jq -r .max <<<"$wake")")" \
    "$(us "$(jq -r '.latency.step_compute_ns.p99 // empty' "$sum")")"
  grep '^rotorhild: warning' "$err" | sort -u >>"$work/warnings" || true
}

for ((r = 1; r <= rounds; r++)); do
  for p in spin sleep; do
    one daemon "$p" --mode realtime --controller internal:B --quiet \
      --control-socket "$work/control.sock"
  done
  if (( bare )); then
    for p in spin sleep; do one bare-loop "$p" --bare-loop; done
  fi
done
echo
echo "load average at the end: $(cat /proc/loadavg)"
if [[ -s $work/warnings ]]; then
  echo "warnings (once each):"
  sort -u "$work/warnings" | sed 's/^/  /'
fi

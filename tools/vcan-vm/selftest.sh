#!/usr/bin/env bash
# Checks tools/vcan-vm end to end: vcan0 exists in the VM, an exit code comes back, and a raw
# CAN frame sent on vcan0 is received on a second socket (canping.c). Needs gcc.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
run=$here/run-in-vm.sh
tmp=$(mktemp -d /tmp/vcan-vm-selftest.XXXXXX)
trap 'rm -rf "$tmp"' EXIT
gcc -O2 -Wall -Werror -o "$tmp/canping" "$here/canping.c"

pass=0 fail=0
check() { # name expected-exit command...
    local name=$1 want=$2 got=0 t0 t1
    shift 2
    t0=$(date +%s.%N)
    "$@" >"$tmp/out" 2>&1 || got=$?
    t1=$(date +%s.%N)
    if [[ $got -eq $want ]]; then
        pass=$((pass + 1)); printf 'ok   %s (%ss)\n' "$name" "$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }')"
    else
        fail=$((fail + 1)); printf 'FAIL %s: exit %d, wanted %d\n' "$name" "$got" "$want"; sed 's/^/    /' "$tmp/out"
    fi
}
check "vcan0 is up in the VM" 0 "$run" -- /bin/sh -c 'ip -details link show vcan0 | grep -q "vcan " && [ "$ROTORHIL_VCAN" = vcan0 ]'
check "exit code 3 comes back" 3 "$run" -- /bin/sh -c 'exit 3'
check "raw CAN frame round trip on vcan0" 0 "$run" -- "$tmp/canping"
echo "selftest: $pass passed, $fail failed"
[[ $fail -eq 0 ]]

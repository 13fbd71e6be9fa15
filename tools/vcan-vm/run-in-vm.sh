#!/usr/bin/env bash
# Runs one command inside a throwaway QEMU VM whose kernel has a real SocketCAN stack and a
# `vcan0` interface, and exits with the command's exit code.
#
#   tools/vcan-vm/run-in-vm.sh [--timeout SECONDS] [--rw DIR]... -- COMMAND [ARGS...]
#
# The VM boots a stock Debian kernel (unpacked by setup.sh) with a tiny busybox initramfs
# built here into a temp dir. Its /init loads virtio/9p/overlay/CAN modules, mounts the host's
# root filesystem read-only over virtio-9p under a RAM overlay (so the whole tree is visible
# at the same paths and writable, with writes thrown away at power-off), creates vcan0,
# chroots into it and runs COMMAND in the current directory with the caller's environment plus
# ROTORHIL_VCAN=vcan0. COMMAND's stdout/stderr stream back over two serial ports; its exit
# code comes back through a second, writable 9p share. See README.md.
#
# Options:
#   --timeout SECONDS  kill the VM after this long (default $VCAN_VM_TIMEOUT or 600)
#   --rw DIR           share host DIR read-write (writes reach the host); repeatable
#   -h, --help         this text
#
# Environment:
#   VCAN_VM_ACCEL      tcg (default) or kvm
#   VCAN_VM_MEM        guest memory in MiB (default 1024)
#   VCAN_VM_SMP        guest CPUs (default 2)
#   VCAN_VM_TIMEOUT    default for --timeout
#   VCAN_VM_VERBOSE=1  show the kernel/init console log and timings even on success
#   VCAN_VM_CACHE      where setup.sh unpacked the kernel (default /var/cache/vcan-vm)
#   VCAN_VM_KERNEL, VCAN_VM_MODULES  use this vmlinuz and /lib/modules/<version> dir instead
#   VCAN_VM_EXTRA_MODULES  more module names to load (space separated), e.g. "can_j1939"
#
# Exit status: COMMAND's, or 124 if the VM timed out before COMMAND finished, 125 if the VM
# could not be built or booted or did not report an exit code, 2 on a usage error.
set -euo pipefail

prog=vcan-vm
say() { printf '%s: %s\n' "$prog" "$*" >&2; }
die() { say "error: $*"; exit 125; }
usage() { sed -n '2,/^set -euo/{/^set -euo/d;s/^# \{0,1\}//;p}' "$0" >&2; }

timeout_s=${VCAN_VM_TIMEOUT:-600}
rw_dirs=()
while [[ $# -gt 0 ]]; do
    case $1 in
        --timeout) [[ $# -ge 2 ]] || { usage; exit 2; }; timeout_s=$2; shift 2 ;;
        --timeout=*) timeout_s=${1#*=}; shift ;;
        --rw) [[ $# -ge 2 ]] || { usage; exit 2; }; rw_dirs+=("$2"); shift 2 ;;
        --rw=*) rw_dirs+=("${1#*=}"); shift ;;
        -h|--help) usage; exit 0 ;;
        --) shift; break ;;
        *) say "unexpected argument '$1' (the command goes after --)"; usage; exit 2 ;;
    esac
done
[[ $# -ge 1 ]] || { say "no command given"; usage; exit 2; }
[[ $timeout_s =~ ^[0-9]+$ && $timeout_s -gt 0 ]] || { say "--timeout needs a positive integer, got '$timeout_s'"; exit 2; }

accel=${VCAN_VM_ACCEL:-tcg}
mem=${VCAN_VM_MEM:-1024}
smp=${VCAN_VM_SMP:-2}
verbose=${VCAN_VM_VERBOSE:-0}
cache=${VCAN_VM_CACHE:-/var/cache/vcan-vm}
t_start=$(date +%s.%N)

# --- Tools ------------------------------------------------------------------------------------
need_setup="run tools/vcan-vm/setup.sh (as root) first"
qemu=$(command -v qemu-system-x86_64 || true)
[[ -n $qemu ]] || die "qemu-system-x86_64 not found: $need_setup"
busybox=""
for b in /bin/busybox /usr/bin/busybox; do
    if [[ -x $b ]] && ! ldd "$b" >/dev/null 2>&1; then busybox=$b; break; fi
done
[[ -n $busybox ]] || die "no statically linked busybox (package busybox-static): $need_setup"
for b in cpio gzip modinfo timeout mkfifo; do
    command -v "$b" >/dev/null 2>&1 || die "$b not found: $need_setup"
done
host_bash=$BASH
[[ -x $host_bash ]] || host_bash=/bin/bash

# --- Kernel and modules -----------------------------------------------------------------------
kernel=${VCAN_VM_KERNEL:-}
moddir=${VCAN_VM_MODULES:-}
if [[ -z $kernel || -z $moddir ]]; then
    found=0
    # 1. what setup.sh unpacked; 2. a Debian kernel installed on the host the ordinary way.
    for root in "$cache" ""; do
        for k in $(ls -1 "$root"/boot/vmlinuz-* 2>/dev/null | sort -rV); do
            v=${k##*/vmlinuz-}
            if [[ -d $root/lib/modules/$v && -n $(find "$root/lib/modules/$v" -name 'vcan.ko*' -print -quit 2>/dev/null) ]]; then
                kernel=${kernel:-$k}; moddir=${moddir:-$root/lib/modules/$v}; found=1; break 2
            fi
        done
    done
    [[ $found -eq 1 ]] || die "no kernel with a vcan module found in $cache or /boot: $need_setup"
fi
[[ -r $kernel ]] || die "kernel image $kernel not readable"
[[ -d $moddir ]] || die "module directory $moddir not found"

case $accel in
    tcg) accel_args=(-accel tcg -cpu max) ;;
    kvm) [[ -w /dev/kvm ]] || die "VCAN_VM_ACCEL=kvm but /dev/kvm is not usable"
         accel_args=(-accel kvm -cpu host) ;;
    *) die "VCAN_VM_ACCEL must be tcg or kvm, got '$accel'" ;;
esac

# --- Temp dir and cleanup ---------------------------------------------------------------------
tmp=$(mktemp -d "${TMPDIR:-/tmp}/vcan-vm.XXXXXX")
tpid=""
cat_pids=()
cleanup() {
    local p
    if [[ -n $tpid ]] && kill -0 "$tpid" 2>/dev/null; then
        kill -TERM "$tpid" 2>/dev/null || true
        wait "$tpid" 2>/dev/null || true
    fi
    for p in "${cat_pids[@]}"; do kill "$p" 2>/dev/null || true; done
    rm -rf "$tmp"
}
trap cleanup EXIT
on_signal() {
    say "interrupted ($1): stopping the VM"
    trap - INT TERM
    cleanup
    trap - EXIT
    [[ $1 == INT ]] && exit 130
    exit 143
}
trap 'on_signal INT' INT
trap 'on_signal TERM' TERM

# --- Module list, in dependency order ---------------------------------------------------------
declare -A modpath=() builtin=() seen=()
while IFS= read -r -d '' f; do
    n=${f##*/}; n=${n%%.ko*}; modpath[${n//-/_}]=$f
done < <(find "$moddir/kernel" -name '*.ko*' -print0)
if [[ -r $moddir/modules.builtin ]]; then
    while IFS= read -r f; do n=${f##*/}; n=${n%%.ko*}; builtin[${n//-/_}]=1; done <"$moddir/modules.builtin"
fi
order=()
resolve() { # name [chain]
    local n=${1//-/_} chain=${2:-} d deps
    local -a deps_a
    [[ -n ${seen[$n]:-} ]] && return 0
    seen[$n]=1
    if [[ -z ${modpath[$n]:-} ]]; then
        [[ -n ${builtin[$n]:-} ]] && return 0
        die "kernel module $n${chain:+ (needed by $chain)} not found under $moddir"
    fi
    deps=$(modinfo -F depends "${modpath[$n]}") || die "modinfo ${modpath[$n]} failed"
    IFS=, read -r -a deps_a <<<"$deps"
    for d in "${deps_a[@]}"; do [[ -n $d ]] && resolve "$d" "$n"; done
    order+=("$n")
}
# virtio transport + 9p for the shares, overlay for the writable root, the CAN stack + vcan.
# (vxcan, bcm, gw and isotp are tiny and make more SocketCAN tests possible.)
wanted=(virtio_pci 9pnet_virtio 9p overlay can can_raw can_bcm can_gw can_isotp vcan vxcan)
read -r -a extra <<<"${VCAN_VM_EXTRA_MODULES:-}"
for m in "${wanted[@]}" "${extra[@]}"; do resolve "$m"; done

# --- Initramfs --------------------------------------------------------------------------------
ird=$tmp/initramfs
mkdir -p "$ird"/{bin,dev,proc,sys,run,lower,upper,newroot,lib/modules}
cp "$busybox" "$ird/bin/busybox"
i=0
for n in "${order[@]}"; do
    f=${modpath[$n]}
    out=$(printf '%s/lib/modules/%02d-%s.ko' "$ird" "$i" "$n")
    case $f in
        *.ko) cp "$f" "$out" ;;
        *.ko.xz) xz -dc "$f" >"$out" || die "xz -d $f failed (install xz-utils)" ;;
        *.ko.zst) zstd -qdc "$f" >"$out" || die "zstd -d $f failed (install zstd)" ;;
        *.ko.gz) gzip -dc "$f" >"$out" ;;
        *) die "unknown module file type: $f" ;;
    esac
    printf '%s\n' "${out##*/}" >>"$ird/modules.list"
    i=$((i + 1))
done

# Writable shares: tag and guest path, one a line.
: >"$ird/rw.list"
rw_args=()
i=0
for d in "${rw_dirs[@]}"; do
    [[ -d $d ]] || die "--rw $d: not a directory"
    d=$(cd "$d" && pwd -P)
    [[ $d != *$'\n'* ]] || die "--rw: newline in path"
    rw_args+=(-virtfs "local,path=$d,mount_tag=rw$i,security_model=none,multidevs=remap")
    printf 'rw%d %s\n' "$i" "$d" >>"$ird/rw.list"
    i=$((i + 1))
done
printf '%s\n' "$host_bash" >"$ird/bash.path"

cat >"$ird/init" <<'INIT'
#!/bin/busybox sh
# vcan-vm /init: PID 1 of the throwaway VM. Stays in the initramfs; the command runs chrooted.
/bin/busybox mount -t devtmpfs dev /dev 2>/dev/null
exec </dev/console >/dev/console 2>&1
/bin/busybox --install -s /bin
export PATH=/bin
msg() { echo "vcan-vm init: $*"; }
off() { sync; poweroff -f; echo o >/proc/sysrq-trigger; sleep 10; }
fail() { msg "FAILED: $*"; echo "VCAN_VM_INIT_FAILED"; off; }
mount -t proc proc /proc
mount -t sysfs sys /sys
msg "kernel up at $(cut -d' ' -f1 /proc/uptime)s"
while read -r m; do
    insmod "/lib/modules/$m" || fail "insmod $m"
done </modules.list
o9p=trans=virtio,version=9p2000.L,msize=262144
mount -t 9p -o "$o9p,ro,cache=loose" hostroot /lower || fail "mounting the host root over 9p"
mount -t tmpfs -o mode=0755 upper /upper || fail "tmpfs /upper"
mkdir -p /upper/data /upper/work
if ! mount -t overlay -o lowerdir=/lower,upperdir=/upper/data,workdir=/upper/work overlay /newroot; then
    msg "overlay over 9p failed: host root read-only, tmpfs on /tmp"
    mount --bind /lower /newroot || fail "bind host root"
    mount -t tmpfs -o mode=1777 tmp /newroot/tmp || fail "tmpfs /tmp"
fi
R=/newroot
mount -t proc proc $R/proc || fail "proc"
mount -t sysfs sys $R/sys || fail "sysfs"
mount -t devtmpfs dev $R/dev || fail "devtmpfs"
mkdir -p $R/dev/pts $R/dev/shm
mount -t devpts -o gid=5,mode=620,ptmxmode=666 devpts $R/dev/pts || fail "devpts"
mount -t tmpfs -o mode=1777 shm $R/dev/shm || fail "/dev/shm"
mount -t tmpfs -o mode=0755 run $R/run || fail "tmpfs /run"
mkdir -p $R/run/vcan-vm $R/run/lock
mount -t 9p -o "$o9p" work $R/run/vcan-vm || fail "mounting the work share"
while read -r tag path; do
    [ -n "$tag" ] || continue
    mount -t 9p -o "$o9p" "$tag" "$R$path" || fail "mounting --rw $path"
done </rw.list
hostname vcan-vm
ip link set lo up || fail "lo up"
if ! ip link add dev vcan0 type vcan 2>/dev/null; then
    chroot $R ip link add dev vcan0 type vcan || fail "ip link add vcan0 type vcan"
fi
ip link set vcan0 up || fail "ip link set vcan0 up"
for t in /dev/ttyS1 /dev/ttyS2; do stty -F $t raw -echo -onlcr 2>/dev/null; done
mkfifo /run/out /run/err
cat /run/out >/dev/ttyS1 & p1=$!
cat /run/err >/dev/ttyS2 & p2=$!
msg "vcan0 up, running the command at $(cut -d' ' -f1 /proc/uptime)s"
env -i /bin/chroot $R "$(cat /bash.path)" /run/vcan-vm/job.sh </dev/null >/run/out 2>/run/err
rc=$?
echo "$rc" >$R/run/vcan-vm/rc
msg "command finished at $(cut -d' ' -f1 /proc/uptime)s"
# Drain the output pumps; a leftover background process holding stdout open gets 5 s.
i=0
while [ $i -lt 50 ] && { kill -0 $p1 2>/dev/null || kill -0 $p2 2>/dev/null; }; do
    sleep 0.1; i=$((i + 1))
done
[ $i -ge 50 ] && msg "output still open 5 s after the command exited (a leftover process?); cut off"
kill $p1 $p2 2>/dev/null
echo "VCAN_VM_EXIT=$rc"
off
INIT
chmod 755 "$ird/init"
(cd "$ird" && find . | cpio -o -H newc --quiet | gzip -1 >"$tmp/initramfs.gz") \
    || die "building the initramfs failed"

# --- The job ----------------------------------------------------------------------------------
work=$tmp/work
mkdir -p "$work"
cwd=$(pwd -P)
{
    echo "# vcan-vm job: run by $host_bash inside the VM's chroot"
    while IFS= read -r name; do
        case $name in
            PWD|OLDPWD|SHLVL|_|BASHOPTS|SHELLOPTS|BASH_*|EUID|UID|PPID|GROUPS) continue ;;
        esac
        printf 'export %s=%q\n' "$name" "${!name}"
    done < <(compgen -e)
    echo "export ROTORHIL_VCAN=vcan0 VCAN_VM=1"
    printf 'cd -- %q || { echo "%s: cannot cd to %q in the VM" >&2; exit 125; }\n' "$cwd" "$prog" "$cwd"
    echo ': >/run/vcan-vm/started'
    printf 'exec'; printf ' %q' "$@"; printf '\n'
} >"$work/job.sh"

# --- Boot -------------------------------------------------------------------------------------
mkfifo "$tmp/out.fifo" "$tmp/err.fifo"
cat "$tmp/out.fifo" & cat_pids+=($!)
cat "$tmp/err.fifo" >&2 & cat_pids+=($!)

cmdline="console=ttyS0 panic=-1 oops=panic quiet loglevel=4 mitigations=off"
[[ $verbose == 1 ]] && cmdline="console=ttyS0 panic=-1 oops=panic loglevel=7 mitigations=off"
qemu_args=(
    -nodefaults -no-user-config -display none -monitor none -no-reboot
    "${accel_args[@]}" -smp "$smp" -m "$mem"
    -kernel "$kernel" -initrd "$tmp/initramfs.gz" -append "$cmdline"
    -nic none
    -virtfs "local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap"
    -virtfs "local,path=$work,mount_tag=work,security_model=none"
    "${rw_args[@]}"
    -serial "file:$tmp/console.log"
    -serial "file:$tmp/out.fifo"
    -serial "file:$tmp/err.fifo"
)
t_boot=$(date +%s.%N)
timeout --kill-after=5 "$timeout_s" "$qemu" "${qemu_args[@]}" </dev/null >"$tmp/qemu.log" 2>&1 &
tpid=$!
qrc=0
wait "$tpid" || qrc=$?
tpid=""
t_end=$(date +%s.%N)

# Let the output pumps drain; a pump still blocked in open() means QEMU never opened its fifo.
for _ in $(seq 50); do
    alive=0
    for p in "${cat_pids[@]}"; do kill -0 "$p" 2>/dev/null && alive=1; done
    [[ $alive -eq 0 ]] && break
    sleep 0.1
done
for p in "${cat_pids[@]}"; do kill "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done
cat_pids=()

show_console() {
    say "---- VM console (${1}) ----"
    cat "$tmp/console.log" >&2 2>/dev/null || true
    if [[ -s $tmp/qemu.log ]]; then say "---- qemu output ----"; cat "$tmp/qemu.log" >&2; fi
    say "----"
}
secs() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }

rc=""
if [[ -f $work/rc ]]; then
    rc=$(tr -dc '0-9' <"$work/rc")
fi
if [[ -z $rc ]]; then
    # Fallback: the exit marker on the console (the 9p write may have been lost).
    rc=$(sed -n 's/^VCAN_VM_EXIT=\([0-9]*\).*/\1/p' "$tmp/console.log" 2>/dev/null | tail -n 1)
fi

if [[ -z $rc ]]; then
    if [[ $qrc -eq 124 || $qrc -eq 137 ]]; then
        show_console "timed out"
        say "error: timed out after ${timeout_s}s before the command finished (VM killed)"
        exit 124
    fi
    show_console "no exit code"
    if grep -q VCAN_VM_INIT_FAILED "$tmp/console.log" 2>/dev/null; then
        die "the VM's init failed before running the command (see console above)"
    fi
    die "the VM exited (qemu status $qrc) without reporting the command's exit code"
fi
if [[ ! -f $work/started ]]; then
    show_console "command did not start"
    say "error: the command did not start in the VM (exit code $rc)"
    [[ $rc -eq 0 ]] && exit 125
    exit "$rc"
fi
if grep -q 'output still open' "$tmp/console.log" 2>/dev/null; then
    say "warning: the command's output was still held open by a leftover process 5 s after it exited; the rest was cut off"
fi
if [[ $qrc -ne 0 ]]; then
    say "warning: qemu exited with status $qrc after the command finished"
fi
if [[ $verbose == 1 ]]; then
    show_console "ok"
    say "timing: prepare $(secs "$t_start" "$t_boot")s, VM boot+run+poweroff $(secs "$t_boot" "$t_end")s, exit $rc"
fi
exit "$rc"

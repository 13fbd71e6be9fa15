#!/usr/bin/env bash
# Installs what tools/vcan-vm/run-in-vm.sh needs: QEMU, a static busybox, cpio, kmod (modinfo)
# from Debian, and a stock Debian kernel (linux-image-amd64) unpacked into a cache directory.
#
# Idempotent: does nothing (and touches no network) when everything is already there.
#
# The kernel package is *unpacked* with dpkg-deb into $VCAN_VM_CACHE (default
# /var/cache/vcan-vm), not installed: no maintainer scripts run, nothing lands in the host's
# /boot or /lib/modules, no initramfs-tools/udev/grub get pulled in.
#
# Environment:
#   VCAN_VM_CACHE        where the kernel is unpacked (default /var/cache/vcan-vm)
#   VCAN_VM_KERNEL_PKG   Debian package to unpack (default: what linux-image-amd64 depends on)
#   VCAN_VM_REFRESH=1    unpack the kernel again even if one is cached
set -euo pipefail

log() { printf 'vcan-vm setup: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

if [[ $EUID -ne 0 ]]; then
    if command -v sudo >/dev/null 2>&1; then
        exec sudo --preserve-env=VCAN_VM_CACHE,VCAN_VM_KERNEL_PKG,VCAN_VM_REFRESH "$0" "$@"
    fi
    die "must run as root (apt-get install, unpacking into ${VCAN_VM_CACHE:-/var/cache/vcan-vm})"
fi

cache=${VCAN_VM_CACHE:-/var/cache/vcan-vm}
export DEBIAN_FRONTEND=noninteractive

apt_updated=0
apt_update() {
    if [[ $apt_updated -eq 0 ]]; then
        log "apt-get update"
        apt-get update -q >/dev/null || die "apt-get update failed"
        apt_updated=1
    fi
}

# --- Debian packages --------------------------------------------------------------------------
# qemu-system-x86: the emulator; busybox-static: the initramfs userland; cpio + gzip: packing
# the initramfs; kmod: modinfo to resolve module dependencies; xz-utils/zstd: compressed modules.
pkgs=(qemu-system-x86 busybox-static cpio gzip kmod xz-utils zstd)
missing=()
for p in "${pkgs[@]}"; do
    status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
    [[ $status == "install ok installed" ]] || missing+=("$p")
done
if [[ ${#missing[@]} -gt 0 ]]; then
    apt_update
    log "apt-get install ${missing[*]}"
    apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null \
        || die "apt-get install ${missing[*]} failed"
fi
for b in qemu-system-x86_64 busybox cpio gzip modinfo; do
    command -v "$b" >/dev/null 2>&1 || die "$b not found after installing packages"
done
file_is_static() { ! ldd "$1" >/dev/null 2>&1; }
file_is_static "$(command -v busybox)" || die "$(command -v busybox) is not statically linked (busybox-static replaced?)"

# --- Kernel -----------------------------------------------------------------------------------
if [[ -f $cache/.complete && ${VCAN_VM_REFRESH:-0} != 1 ]]; then
    log "kernel already unpacked: $(cat "$cache/.complete") in $cache"
    exit 0
fi

kpkg=${VCAN_VM_KERNEL_PKG:-}
resolve_kpkg() {
    apt-cache depends linux-image-amd64 2>/dev/null \
        | awk '$1 == "Depends:" && $2 ~ /^linux-image-[0-9]/ { print $2; exit }'
}
if [[ -z $kpkg ]]; then
    kpkg=$(resolve_kpkg || true)
    if [[ -z $kpkg ]]; then
        apt_update
        kpkg=$(resolve_kpkg || true)
    fi
    [[ -n $kpkg ]] || die "cannot resolve the kernel package behind linux-image-amd64 (apt-cache depends)"
fi

tmp=$(mktemp -d /tmp/vcan-vm-setup.XXXXXX)
trap 'rm -rf "$tmp"' EXIT
log "downloading $kpkg"
if ! (cd "$tmp" && apt-get download -q -o APT::Sandbox::User=root "$kpkg" >/dev/null); then
    apt_update
    (cd "$tmp" && apt-get download -q -o APT::Sandbox::User=root "$kpkg" >/dev/null) \
        || die "apt-get download $kpkg failed"
fi
deb=$(ls "$tmp"/*.deb)
log "unpacking $(basename "$deb") into $cache"
mkdir -p "$(dirname "$cache")"
new="$cache.new.$$"
rm -rf "$new"
mkdir -p "$new"
dpkg-deb -x "$deb" "$new"
# Keep only what the VM uses: the kernel image and the module tree.
kimg=$(ls "$new"/boot/vmlinuz-* 2>/dev/null | head -n 1)
[[ -n $kimg ]] || die "$kpkg has no /boot/vmlinuz-*"
kver=${kimg##*/vmlinuz-}
[[ -d $new/lib/modules/$kver ]] || die "$kpkg has no /lib/modules/$kver"
[[ -n $(find "$new/lib/modules/$kver" -name 'vcan.ko*' -print -quit) ]] || die "$kpkg ships no vcan module"
rm -rf "${new:?}/usr" "${new:?}/etc"
printf '%s %s\n' "$kpkg" "$kver" >"$new/.complete"
rm -rf "$cache.old"
[[ -e $cache ]] && mv "$cache" "$cache.old"
mv "$new" "$cache"
rm -rf "$cache.old"
log "done: kernel $kver in $cache"

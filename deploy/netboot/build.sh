#!/usr/bin/env bash
# Builds the rayfarm netboot worker image: a minimal Debian system (debootstrap, Debian's
# own packages only) with rayfarm-worker and its unit, packed as a kernel and one
# initramfs that holds the whole root file system (the machine runs from RAM, as
# warewulf's nodes do; nothing is written to its disks).
#
#   deploy/netboot/build.sh [--out DIR] [--worker BIN] [--suite SUITE] [--mirror URL]
#
# --out     where vmlinuz, initrd.img, boot.ipxe and pxelinux.cfg/ go (default
#           target/netboot); the debootstrapped tree is kept in DIR/rootfs and reused.
# --worker  the rayfarm-worker binary (default target/dist/rayfarm-worker, else
#           target/release/rayfarm-worker; build it with `cargo build --profile dist -p
#           rayfarm-worker`, 4% faster renders than --release, on a system no newer than
#           SUITE, so that its glibc is there).
# --suite   Debian release (default bookworm); --mirror its mirror (default: the first
#           deb.debian.org-style URI in /etc/apt/sources.list*, else deb.debian.org).
#
# Needs root (debootstrap, chroot), debootstrap, cpio and gzip.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
out="$repo/target/netboot"
worker="$repo/target/dist/rayfarm-worker"
[ -x "$worker" ] || worker="$repo/target/release/rayfarm-worker"
suite=bookworm
mirror=""

while [ $# -gt 0 ]; do
    case "$1" in
        --out) out=$2; shift 2 ;;
        --worker) worker=$2; shift 2 ;;
        --suite) suite=$2; shift 2 ;;
        --mirror) mirror=$2; shift 2 ;;
        -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
        *) echo "build.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done

die() { echo "build.sh: $*" >&2; exit 1; }
[ "$(id -u)" = 0 ] || die "needs root (debootstrap and chroot)"
command -v debootstrap >/dev/null || die "debootstrap is missing: apt-get install debootstrap"
command -v cpio >/dev/null || die "cpio is missing: apt-get install cpio"
[ -x "$worker" ] || die "no worker binary at $worker (cargo build --profile dist -p rayfarm-worker, or --worker BIN)"

if [ -z "$mirror" ]; then
    # Active entries only (a comment may name a snapshot the machine cannot reach).
    mirror=$(cat /etc/apt/sources.list /etc/apt/sources.list.d/*.sources /etc/apt/sources.list.d/*.list \
        2>/dev/null | grep -v '^[[:space:]]*#' | grep -o -E 'https?://[^ ]+' | grep -v -- '-security' \
        | head -n 1 || true)
    mirror=${mirror:-http://deb.debian.org/debian}
fi

rootfs="$out/rootfs"
mkdir -p "$out"

# 1. The base system and the kernel, once each: the slow, network-bound steps.
if [ ! -e "$rootfs/.rayfarm-base" ]; then
    rm -rf "$rootfs"
    echo "== debootstrap $suite from $mirror"
    debootstrap --variant=minbase \
        --include=systemd,systemd-sysv,dbus,systemd-resolved,udev,kmod,iproute2,procps,ca-certificates \
        "$suite" "$rootfs" "$mirror"
    touch "$rootfs/.rayfarm-base"
fi
if [ ! -e "$rootfs/.rayfarm-kernel" ]; then
    echo "== kernel"
    # apt in the chroot resolves the mirror with the build machine's resolver.
    rm -f "$rootfs/etc/resolv.conf"
    cp -L /etc/resolv.conf "$rootfs/etc/resolv.conf"
    # The kernel package pulls initramfs-tools, whose initrd we do not use: the whole
    # root file system is the initramfs.
    chroot "$rootfs" env DEBIAN_FRONTEND=noninteractive \
        apt-get install -y --no-install-recommends linux-image-amd64
    chroot "$rootfs" apt-get clean
    touch "$rootfs/.rayfarm-kernel"
fi

# 2. rayfarm on top, every build (cheap): binary, unit, the boot-parameter hook, network.
echo "== rayfarm-worker and its unit"
install -D -m 0755 "$worker" "$rootfs/usr/local/bin/rayfarm-worker"
install -D -m 0644 "$repo/deploy/systemd/rayfarm-worker.service" \
    "$rootfs/etc/systemd/system/rayfarm-worker.service"
cp -a "$here/rootfs-overlay/." "$rootfs/"
chmod 0755 "$rootfs/usr/local/sbin/rayfarm-netboot-config"
mkdir -p "$rootfs/etc/rayfarm"
touch "$rootfs/etc/rayfarm/worker.toml"
echo rayfarm-node > "$rootfs/etc/hostname"
# No passwords: a node is managed from the master, never logged into. The serial
# console shows the boot and the worker's log for debugging.
chroot "$rootfs" passwd -l root >/dev/null
chroot "$rootfs" systemctl enable systemd-networkd systemd-resolved \
    rayfarm-netboot-config.service rayfarm-worker.service serial-getty@ttyS0.service >/dev/null 2>&1 || \
    chroot "$rootfs" systemctl enable systemd-networkd systemd-resolved \
        rayfarm-netboot-config.service rayfarm-worker.service
ln -sf /run/systemd/resolve/stub-resolv.conf "$rootfs/etc/resolv.conf"
ln -sf /lib/systemd/systemd "$rootfs/init"

# 3. Pack: the kernel as is; the root file system, less what a node never reads
# (documentation, locales, apt's lists, the kernel's unused drivers), as a gzip'd cpio.
echo "== pack"
kver=$(find "$rootfs/lib/modules" -mindepth 1 -maxdepth 1 -printf '%f\n' | sort -V | tail -n 1)
cp "$rootfs/boot/vmlinuz-$kver" "$out/vmlinuz"
stage="$out/stage"
rm -rf "$stage"
mkdir -p "$stage"
tar -C "$rootfs" \
    --exclude=./boot --exclude=./usr/share/doc --exclude=./usr/share/man \
    --exclude=./usr/share/info --exclude=./usr/share/locale --exclude=./var/lib/apt/lists \
    --exclude=./var/cache/apt --exclude=./lib/modules --exclude=./usr/lib/modules \
    --exclude=./.rayfarm-base --exclude=./.rayfarm-kernel -cf - . | tar -C "$stage" -xf -
# Network drivers only (and what they depend on): a render node needs no sound, video
# or file-system modules.
moddir=lib/modules/$kver
[ -d "$rootfs/usr/$moddir" ] && moddir=usr/$moddir
mkdir -p "$stage/$moddir/kernel"
for d in drivers/net drivers/virtio drivers/ptp drivers/pps drivers/dca drivers/block/virtio_blk.ko lib net/core; do
    src="$rootfs/$moddir/kernel/$d"
    [ -e "$src" ] || continue
    mkdir -p "$(dirname "$stage/$moddir/kernel/$d")"
    cp -a "$src" "$stage/$moddir/kernel/$d"
done
cp -a "$rootfs/$moddir"/modules.order "$rootfs/$moddir"/modules.builtin* "$stage/$moddir/" 2>/dev/null || true
depmod -b "$stage" "$kver" 2>/dev/null || chroot "$stage" depmod "$kver"
(cd "$stage" && find . -print0 | cpio --null -o -H newc --quiet | gzip -1) > "$out/initrd.img"
rm -rf "$stage"

# 4. Boot scripts beside the image.
cp "$here/boot.ipxe" "$out/boot.ipxe"
mkdir -p "$out/pxelinux.cfg"
cp "$here/pxelinux.cfg/default" "$out/pxelinux.cfg/default"
echo "== done: $out/vmlinuz ($(du -h "$out/vmlinuz" | cut -f1)), $out/initrd.img ($(du -h "$out/initrd.img" | cut -f1)), kernel $kver"

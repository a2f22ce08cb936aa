#!/usr/bin/env bash
# Runs rayfarm-master.service, as shipped in deploy/systemd, under a real systemd: the
# netboot image's, booted under QEMU (software emulation, no KVM needed), with the
# image's worker registering with that master over the guest's loopback.
#
#   deploy/netboot/master-unit-test.sh [--image DIR] [--master BIN] [--cli BIN]
#                                      [--timeout SECS]
#
# Nothing is rebuilt: a second initramfs, packed here and appended to the image's (the
# kernel unpacks both), adds the master's binary and the CLI's (--master, --cli; default
# target/release/), deploy/systemd/rayfarm-master.service byte for byte, enabled as
# `systemctl enable` would, master.toml.example as /etc/rayfarm/master.toml, and
# master-unit-overlay/: a drop-in that starts the boot hook after the master and hands
# the worker the key the master wrote, and rayfarm-master-check, which checks the unit
# (see its header) and says PASS or FAIL on the serial console.
#
# Exit 0 on PASS. The console is in DIR/master-unit-console.log. Takes about 5 minutes
# (the watchdog check alone waits over twice WatchdogSec): not part of CI.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
image="$repo/target/netboot"
master_bin="$repo/target/release/rayfarm-master"
cli_bin="$repo/target/release/rayfarm"
timeout=1200

while [ $# -gt 0 ]; do
    case "$1" in
        --image) image=$2; shift 2 ;;
        --master) master_bin=$2; shift 2 ;;
        --cli) cli_bin=$2; shift 2 ;;
        --timeout) timeout=$2; shift 2 ;;
        -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
        *) echo "master-unit-test.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done

die() { echo "master-unit-test.sh: $*" >&2; exit 1; }
command -v qemu-system-x86_64 >/dev/null || die "qemu-system-x86_64 is missing (apt-get install qemu-system-x86)"
command -v cpio >/dev/null || die "cpio is missing (apt-get install cpio)"
if [ ! -f "$image/vmlinuz" ] || [ ! -f "$image/initrd.img" ]; then
    die "no image in $image: run deploy/netboot/build.sh"
fi
[ -x "$master_bin" ] || die "no master binary at $master_bin (cargo build --release -p rayfarm-master, or --master BIN)"
[ -x "$cli_bin" ] || die "no rayfarm binary at $cli_bin (cargo build --release -p rayfarm-master, or --cli BIN)"

console="$image/master-unit-console.log"
tmp=$(mktemp -d)
qemu=""
cleanup() {
    if [ -n "$qemu" ]; then
        kill "$qemu" 2>/dev/null || true
        wait "$qemu" 2>/dev/null || true
    fi
    rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# The second initramfs: owned by root, whatever owns the checkout.
stage="$tmp/stage"
mkdir -p "$stage/etc/systemd/system/multi-user.target.wants" "$stage/etc/rayfarm" "$stage/usr/local/bin"
cp -a "$here/master-unit-overlay/." "$stage/"
install -m 0755 "$master_bin" "$stage/usr/local/bin/rayfarm-master"
install -m 0755 "$cli_bin" "$stage/usr/local/bin/rayfarm"
install -m 0644 "$repo/deploy/systemd/rayfarm-master.service" "$stage/etc/systemd/system/rayfarm-master.service"
install -m 0644 "$repo/deploy/systemd/master.toml.example" "$stage/etc/rayfarm/master.toml"
for u in rayfarm-master.service rayfarm-master-check.service; do
    ln -s "../$u" "$stage/etc/systemd/system/multi-user.target.wants/$u"
done
chmod 0755 "$stage/usr/local/sbin/rayfarm-master-check"
(cd "$stage" && find . -mindepth 1 -print0 | cpio --null -o -H newc -R 0:0 --quiet | gzip -1) > "$tmp/master.cpio.gz"
cat "$image/initrd.img" "$tmp/master.cpio.gz" > "$tmp/initrd.img"
echo "== initramfs: the image's $(du -h "$image/initrd.img" | cut -f1) + master, CLI and unit $(du -h "$tmp/master.cpio.gz" | cut -f1)"

# The worker finds the master on the guest's own loopback, at the example's port.
append="console=ttyS0,115200 rayfarm.master=127.0.0.1:7878"
echo "== booting (software emulation: minutes)"
start=$(date +%s)
qemu-system-x86_64 -machine q35 -cpu max -m 2048 -smp 2 -nographic -no-reboot \
    -netdev user,id=n0 -device virtio-net-pci,romfile=,netdev=n0 \
    -kernel "$image/vmlinuz" -initrd "$tmp/initrd.img" -append "$append" \
    >"$console" 2>&1 </dev/null &
qemu=$!

# The console without colour or carriage returns, in a file: grep -q on a pipe would
# end the pipe early, and pipefail would call that a failure.
seen="$tmp/console"
active=""
while true; do
    sed 's/\x1b\[[0-9;]*m//g; s/\r//g' "$console" > "$seen"
    if [ -z "$active" ] && grep -a -q "Started rayfarm-master.service" "$seen"; then
        active=$(( $(date +%s) - start ))
        echo "== rayfarm-master.service active $active s after QEMU started"
    fi
    if grep -a -q -E "rayfarm-master-check: (PASS|FAIL)" "$seen"; then
        grep -a -o "rayfarm-master-check: .*" "$seen" | sed 's/^rayfarm-master-check: /   /'
        echo "== done $(( $(date +%s) - start )) s after QEMU started"
        grep -a -q "rayfarm-master-check: PASS" "$seen"
        exit $?
    fi
    kill -0 "$qemu" 2>/dev/null || die "QEMU exited; console in $console"
    if [ $(( $(date +%s) - start )) -ge "$timeout" ]; then
        echo "--- last console lines:" >&2
        tail -n 30 "$seen" >&2
        die "no result after $timeout s"
    fi
    sleep 2
done

#!/usr/bin/env bash
# Boots the netboot image under QEMU (software emulation, no KVM needed) and waits for
# its worker to register with a master running here, on the host.
#
#   deploy/netboot/boot-test.sh [--image DIR] [--master BIN] [--ipxe|--pxelinux] [--timeout SECS]
#
# The guest reaches the host through QEMU's user-mode network: the host's loopback is
# 10.0.2.2 there. By default QEMU loads vmlinuz and initrd.img itself and passes
# rayfarm.master= on the kernel command line; with --ipxe the guest boots from the
# network instead: QEMU's built-in iPXE ROM gets boot.ipxe by TFTP from the image
# folder, the way a real machine would from the office's TFTP server; with --pxelinux
# it chains Debian's PXELINUX (package pxelinux) and reads pxelinux.cfg/default.
#
# Exit 0 when the master logs the registration; the serial console is in
# DIR/boot-test-console.log and the master's log in DIR/boot-test-master.log.
# Slow (minutes): not part of CI.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
image="$repo/target/netboot"
master_bin="$repo/target/release/rayfarm-master"
mode=direct
timeout=900

while [ $# -gt 0 ]; do
    case "$1" in
        --image) image=$2; shift 2 ;;
        --master) master_bin=$2; shift 2 ;;
        --ipxe) mode=ipxe; shift ;;
        --pxelinux) mode=pxelinux; shift ;;
        --timeout) timeout=$2; shift 2 ;;
        -h|--help) sed -n '2,21p' "$0"; exit 0 ;;
        *) echo "boot-test.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done

die() { echo "boot-test.sh: $*" >&2; exit 1; }
if ! command -v qemu-system-x86_64 >/dev/null; then
    command -v apt-get >/dev/null || die "qemu-system-x86_64 is missing"
    echo "== installing Debian's qemu-system-x86"
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends qemu-system-x86 ipxe-qemu
fi
if [ ! -f "$image/vmlinuz" ] || [ ! -f "$image/initrd.img" ]; then
    die "no image in $image: run deploy/netboot/build.sh"
fi
[ -x "$master_bin" ] || die "no master binary at $master_bin (cargo build -p rayfarm-master, or --master BIN)"

console="$image/boot-test-console.log"
mlog="$image/boot-test-master.log"
data=$(mktemp -d)
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    rm -rf "$data"
}
trap cleanup EXIT

# The master, on a free loopback port (QEMU's user network forwards 10.0.2.2 to it).
"$master_bin" --listen 127.0.0.1:0 --data-dir "$data" >"$mlog" 2>&1 &
pids+=($!)
port=""
for _ in $(seq 100); do
    port=$(sed -n 's/.*listening on 127\.0\.0\.1:\([0-9]*\).*/\1/p' "$mlog" | head -n 1)
    [ -n "$port" ] && break
    sleep 0.1
done
[ -n "$port" ] || die "the master did not start: $(cat "$mlog")"
echo "== master on 127.0.0.1:$port (10.0.2.2:$port in the guest)"

# The worker key, if this master writes one (the security issue's worker.key).
key=""
[ -f "$data/worker.key" ] && key=$(tr -d '\n' < "$data/worker.key")

append="console=ttyS0,115200 rayfarm.master=10.0.2.2:$port${key:+ rayfarm.key=$key}"
accel=(-machine q35 -cpu max -m 1536 -smp 2 -nographic -no-reboot)
if [ "$mode" = direct ]; then
    net=(-netdev "user,id=n0" -device "virtio-net-pci,netdev=n0,romfile=")
    boot=(-kernel "$image/vmlinuz" -initrd "$image/initrd.img" -append "$append")
else
    # A TFTP root as the office's server would hold it, pointed at this master.
    tftp="$data/tftp"
    mkdir -p "$tftp/pxelinux.cfg"
    ln -s "$image/vmlinuz" "$tftp/vmlinuz"
    ln -s "$image/initrd.img" "$tftp/initrd.img"
    if [ "$mode" = ipxe ]; then
        sed -e "s|^set rayfarm-master .*|set rayfarm-master 10.0.2.2:$port|" \
            -e "s|^set rayfarm-key.*|set rayfarm-key $key|" \
            -e 's/console=tty0 //g' "$here/boot.ipxe" > "$tftp/boot.ipxe"
        bootfile=boot.ipxe
    else
        for f in /usr/lib/PXELINUX/pxelinux.0 /usr/lib/syslinux/modules/bios/ldlinux.c32; do
            [ -f "$f" ] || die "no $f: apt-get install pxelinux syslinux-common"
            cp "$f" "$tftp/"
        done
        sed -e "s|rayfarm.master=[^ ]*|rayfarm.master=10.0.2.2:$port|" \
            -e "s|rayfarm.key=[^ ]*|${key:+rayfarm.key=$key}|" \
            -e 's/console=tty0 //g' "$here/pxelinux.cfg/default" > "$tftp/pxelinux.cfg/default"
        bootfile=pxelinux.0
    fi
    net=(-netdev "user,id=n0,tftp=$tftp,bootfile=$bootfile" -device "e1000,netdev=n0" -boot n)
    boot=()
fi

echo "== booting (software emulation: minutes)"
start=$(date +%s)
qemu-system-x86_64 "${accel[@]}" "${net[@]}" "${boot[@]}" >"$console" 2>&1 </dev/null &
pids+=($!)
qemu=$!

while true; do
    if line=$(grep -m1 "worker joined" "$mlog"); then
        echo "== registered after $(( $(date +%s) - start )) s: $line"
        # Type=notify: systemd reports the unit started only once the worker said READY=1.
        for _ in $(seq 30); do
            if grep -a -q "Started.*rayfarm-worker" "$console"; then
                echo "== systemd saw READY=1: $(grep -a -m1 "Started.*rayfarm-worker" "$console" | sed 's/\x1b\[[0-9;]*m//g')"
                exit 0
            fi
            sleep 2
        done
        die "registered, but systemd never reported rayfarm-worker.service started (READY=1)"
    fi
    kill -0 "$qemu" 2>/dev/null || die "QEMU exited; console in $console"
    if [ $(( $(date +%s) - start )) -ge "$timeout" ]; then
        echo "--- last console lines:" >&2
        tail -n 30 "$console" >&2
        die "no registration after $timeout s"
    fi
    sleep 2
done

#!/usr/bin/env bash
# Boots the netboot image under QEMU (software emulation, no KVM needed) and waits for
# its worker to register with a master running here, on the host.
#
#   deploy/netboot/boot-test.sh [--dhcp [--no-force]] [--ipxe|--pxelinux] [--image DIR]
#                               [--master BIN] [--timeout SECS]
#
# By default the guest reaches the host through QEMU's user-mode network (the host's
# loopback is 10.0.2.2 there) and the master's address, key and TLS pin are on the
# kernel command line. QEMU loads vmlinuz and initrd.img itself; with --ipxe the guest boots
# from the network instead: QEMU's built-in iPXE ROM gets boot.ipxe by TFTP from the
# image folder, the way a real machine would from the office's TFTP server; with
# --pxelinux it chains Debian's PXELINUX (package pxelinux) and reads pxelinux.cfg/default.
#
# --dhcp: as on a site whose DHCP server hands out the master and the key (needs root
# and Debian's dnsmasq-base): a network namespace holds a bridge 192.168.77.1/24 and a
# tap for QEMU, the master listens on the bridge, and dnsmasq serves DHCP there with
# options 224 (master), 225 (key) and 226 (TLS pin), and TFTP for --ipxe and --pxelinux. Nothing names
# the master on the kernel command line, the PXELINUX entry or boot.ipxe: it must come
# by DHCP. dnsmasq sends the options unasked (dhcp-option-force), so iPXE sees them too;
# with --no-force only to clients that ask (dhcp-option), as a server configured without
# that would: iPXE and PXELINUX do not ask, the node's own DHCP client does. The
# namespace, and everything in it, is removed on exit.
#
# Exit 0 when the master logs the registration, the boot hook says where it found the
# master and the key, and systemd reports the unit started; the serial console is in
# DIR/boot-test-console.log, the master's log in DIR/boot-test-master.log, and with
# --dhcp dnsmasq's in DIR/boot-test-dnsmasq.log. Slow (minutes): not part of CI.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
image="$repo/target/netboot"
master_bin="$repo/target/release/rayfarm-master"
mode=direct
dhcp=0
force=1
timeout=900

while [ $# -gt 0 ]; do
    case "$1" in
        --image) image=$2; shift 2 ;;
        --master) master_bin=$2; shift 2 ;;
        --ipxe) mode=ipxe; shift ;;
        --pxelinux) mode=pxelinux; shift ;;
        --dhcp) dhcp=1; shift ;;
        --no-force) force=0; shift ;;
        --timeout) timeout=$2; shift 2 ;;
        -h|--help) sed -n '2,28p' "$0"; exit 0 ;;
        *) echo "boot-test.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done

die() { echo "boot-test.sh: $*" >&2; exit 1; }
if ! command -v qemu-system-x86_64 >/dev/null; then
    command -v apt-get >/dev/null || die "qemu-system-x86_64 is missing"
    echo "== installing Debian's qemu-system-x86"
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends qemu-system-x86 ipxe-qemu
fi
[ "$force" = 1 ] || [ "$dhcp" = 1 ] || die "--no-force is for --dhcp"
if [ "$dhcp" = 1 ]; then
    [ "$(id -u)" = 0 ] || die "--dhcp needs root (a network namespace, a tap, dnsmasq)"
    command -v ip >/dev/null || die "--dhcp needs ip (apt-get install iproute2)"
    command -v dnsmasq >/dev/null || die "--dhcp needs dnsmasq (apt-get install dnsmasq-base)"
fi
if [ ! -f "$image/vmlinuz" ] || [ ! -f "$image/initrd.img" ]; then
    die "no image in $image: run deploy/netboot/build.sh"
fi
[ -x "$master_bin" ] || die "no master binary at $master_bin (cargo build -p rayfarm-master, or --master BIN)"

console="$image/boot-test-console.log"
mlog="$image/boot-test-master.log"
dlog="$image/boot-test-dnsmasq.log"
data=$(mktemp -d)
ns=""
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    # QEMU must let go of the tap before the namespace goes.
    for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
    if [ -n "$ns" ]; then
        ip -n "$ns" link del tap0 2>/dev/null || true
        ip -n "$ns" link del br0 2>/dev/null || true
        ip netns del "$ns" 2>/dev/null || true
    fi
    rm -rf "$data"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# With --dhcp every process runs in the namespace; without, on the host.
in_ns=()
if [ "$dhcp" = 1 ]; then
    ns="rayfarm-boot-test-$$"
    ip netns add "$ns" || die "ip netns add $ns failed"
    in_ns=(ip netns exec "$ns")
    ip -n "$ns" link set lo up
    ip -n "$ns" link add br0 type bridge
    ip -n "$ns" addr add 192.168.77.1/24 dev br0
    ip -n "$ns" link set br0 up
    ip -n "$ns" tuntap add dev tap0 mode tap
    ip -n "$ns" link set tap0 master br0
    ip -n "$ns" link set tap0 up
    host=192.168.77.1
    listen=$host:0
else
    host=10.0.2.2
    listen=127.0.0.1:0
fi

# The master, on a free port (QEMU's user network forwards 10.0.2.2 to the loopback).
"${in_ns[@]}" "$master_bin" --listen "$listen" --data-dir "$data" >"$mlog" 2>&1 &
pids+=($!)
port=""
for _ in $(seq 100); do
    port=$(sed -n 's/.*listening on [0-9.]*:\([0-9]*\).*/\1/p' "$mlog" | head -n 1)
    [ -n "$port" ] && break
    sleep 0.1
done
[ -n "$port" ] || die "the master did not start: $(cat "$mlog")"
echo "== master on ${listen%:0}:$port ($host:$port in the guest)"

# The worker key, if this master writes one (the security issue's worker.key), and the
# pin of its TLS certificate, which the key file holds on its second line.
key=""
pin=""
if [ -f "$data/worker.key" ]; then
    key=$(head -n 1 "$data/worker.key")
    pin=$(sed -n 's/^tls-pin //p' "$data/worker.key")
fi

# Where the boot hook must say it found the master, the key and the pin.
if [ "$dhcp" = 0 ] || { [ "$mode" = ipxe ] && [ "$force" = 1 ]; }; then
    # boot.ipxe puts what it read from DHCP on the kernel command line.
    want_from="master $host:$port (kernel command line), key (kernel command line)"
    [ -z "$pin" ] || want_from="$want_from, TLS pin (kernel command line)"
else
    want_from="master $host:$port (DHCP option 224), key (DHCP option 225)"
    [ -z "$pin" ] || want_from="$want_from, TLS pin (DHCP option 226)"
fi
[ -n "$key" ] || want_from="master $host:$port"

boot_args="rayfarm.master=$host:$port${key:+ rayfarm.key=$key}${pin:+ rayfarm.tls-pin=$pin}"
if [ "$dhcp" = 1 ]; then
    append="console=ttyS0,115200"
else
    append="console=ttyS0,115200 $boot_args"
fi
accel=(-machine q35 -cpu max -m 1536 -smp 2 -nographic -no-reboot)
if [ "$mode" = direct ]; then
    nic=virtio-net-pci,romfile=
    boot=(-kernel "$image/vmlinuz" -initrd "$image/initrd.img" -append "$append")
else
    # A TFTP root as the office's server would hold it, pointed at this master.
    tftp="$data/tftp"
    mkdir -p "$tftp/pxelinux.cfg"
    ln -s "$image/vmlinuz" "$tftp/vmlinuz"
    ln -s "$image/initrd.img" "$tftp/initrd.img"
    if [ "$mode" = ipxe ]; then
        if [ "$dhcp" = 1 ]; then
            # As shipped: it names no master; DHCP must.
            sed -e 's/console=tty0 //g' "$here/boot.ipxe" > "$tftp/boot.ipxe"
        else
            sed -e "s|^set rayfarm-master.*|set rayfarm-master $host:$port|" \
                -e "s|^set rayfarm-key.*|set rayfarm-key $key|" \
                -e "s|^set rayfarm-pin.*|set rayfarm-pin $pin|" \
                -e 's/console=tty0 //g' "$here/boot.ipxe" > "$tftp/boot.ipxe"
        fi
        bootfile=boot.ipxe
    else
        for f in /usr/lib/PXELINUX/pxelinux.0 /usr/lib/syslinux/modules/bios/ldlinux.c32; do
            [ -f "$f" ] || die "no $f: apt-get install pxelinux syslinux-common"
            cp "$f" "$tftp/"
        done
        if [ "$dhcp" = 1 ]; then
            # As shipped: it names no master; DHCP must.
            sed -e 's/console=tty0 //g' "$here/pxelinux.cfg/default" > "$tftp/pxelinux.cfg/default"
        else
            sed -e "s|^\( *APPEND .*\)|\1 $boot_args|" \
                -e 's/console=tty0 //g' "$here/pxelinux.cfg/default" > "$tftp/pxelinux.cfg/default"
        fi
        bootfile=pxelinux.0
    fi
    nic=e1000
    boot=(-boot n)
fi

if [ "$dhcp" = 1 ]; then
    # The site's DHCP server, as deploy/README.md configures it. dhcp-option-force:
    # iPXE and PXELINUX do not ask for 224 and 225, so a plain dhcp-option is not sent
    # to them. Quoted: a literal string, never parsed as an address, number or hex.
    conf="$data/dnsmasq.conf"
    opt="dhcp-option-force"
    [ "$force" = 1 ] || opt="dhcp-option"
    {
        echo "port=0"
        echo "interface=br0"
        echo "bind-interfaces"
        echo "user=root"
        echo "dhcp-range=192.168.77.100,192.168.77.199,255.255.255.0,10m"
        echo "dhcp-leasefile=$data/dnsmasq.leases"
        echo "dhcp-authoritative"
        echo "log-dhcp"
        echo "log-facility=$dlog"
        echo "$opt=224,\"$host:$port\""
        [ -z "$key" ] || echo "$opt=225,\"$key\""
        [ -z "$pin" ] || echo "$opt=226,\"$pin\""
        if [ "$mode" != direct ]; then
            echo "enable-tftp"
            echo "tftp-root=$tftp"
            echo "dhcp-boot=$bootfile"
        fi
    } > "$conf"
    : > "$dlog"
    "${in_ns[@]}" dnsmasq --keep-in-foreground --conf-file="$conf" >>"$dlog" 2>&1 &
    pids+=($!)
    sleep 1
    kill -0 "${pids[-1]}" 2>/dev/null || die "dnsmasq did not start: $(cat "$dlog")"
    echo "== dnsmasq on br0: $opt 224 ($host:$port), 225 (the key) and 226 (the pin)${tftp:+, TFTP $bootfile}"
    net=(-netdev "tap,id=n0,ifname=tap0,script=no,downscript=no" -device "$nic,netdev=n0")
elif [ "$mode" = direct ]; then
    net=(-netdev "user,id=n0" -device "$nic,netdev=n0")
else
    net=(-netdev "user,id=n0,tftp=$tftp,bootfile=$bootfile" -device "$nic,netdev=n0")
fi

echo "== booting (software emulation: minutes)"
start=$(date +%s)
"${in_ns[@]}" qemu-system-x86_64 "${accel[@]}" "${net[@]}" "${boot[@]}" >"$console" 2>&1 </dev/null &
pids+=($!)
qemu=$!

while true; do
    if line=$(grep -m1 "worker joined" "$mlog"); then
        echo "== registered after $(( $(date +%s) - start )) s: $line"
        hook=$(grep -a -m1 "rayfarm-netboot-config: master" "$console" | sed 's/\x1b\[[0-9;]*m//g' || true)
        case "$hook" in
            *"rayfarm-netboot-config: $want_from"*) echo "== boot hook: ${hook#*rayfarm-netboot-config: }" ;;
            *) die "the boot hook said '${hook:-nothing}', expected '$want_from'" ;;
        esac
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
    # A wrong or missing key: the master says so at once.
    if line=$(grep -m1 "refused" "$mlog"); then
        die "the master refused the worker: $line"
    fi
    kill -0 "$qemu" 2>/dev/null || die "QEMU exited; console in $console"
    if [ $(( $(date +%s) - start )) -ge "$timeout" ]; then
        echo "--- last console lines:" >&2
        tail -n 30 "$console" >&2
        die "no registration after $timeout s"
    fi
    sleep 2
done

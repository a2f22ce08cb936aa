#!/bin/sh
# Tests rayfarm-netboot-config, the boot hook that finds the master, the worker key and
# the master's TLS pin: from the kernel command line, from a systemd-networkd DHCP lease
# (options 224, 225 and 226, kept as OPTION_<code>=<hex>, with or without a trailing
# NUL), the key and pin written as one key file, the command line winning
# over the lease, where it says it found each, a clear failure with neither, and the
# node's name (rayfarm.name=, the lease's host name, or node-<MAC>). Run by deploy/lint.sh; needs only a POSIX shell.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
hook=$here/rootfs-overlay/usr/local/sbin/rayfarm-netboot-config
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fails=0

# hex of a string, as networkd writes it (lower case, no separators)
hex() { printf '%s' "$1" | od -An -v -tx1 | tr -d ' \n'; }

run_case() { # name, cmdline, lease file contents ('' for none)
    rm -rf "$tmp/run" "$tmp/leases"
    mkdir -p "$tmp/leases"
    printf '%s\n' "$2" > "$tmp/cmdline"
    [ -z "$3" ] || printf '%s\n' "$3" > "$tmp/leases/2"
    RAYFARM_NETBOOT_RUN=$tmp/run RAYFARM_NETBOOT_CMDLINE=$tmp/cmdline \
        RAYFARM_NETBOOT_LEASES=$tmp/leases RAYFARM_NETBOOT_LEASE_WAIT=1 \
        RAYFARM_NETBOOT_SYSNET=$tmp/sysnet sh "$hook" > "$tmp/out" 2>&1
}

# A fake /sys/class/net: lo, and eth0 (ifindex 2, the lease file's name) with its MAC.
mkdir -p "$tmp/sysnet/lo" "$tmp/sysnet/eth0"
printf '1\n' > "$tmp/sysnet/lo/ifindex"
printf '00:00:00:00:00:00\n' > "$tmp/sysnet/lo/address"
printf '2\n' > "$tmp/sysnet/eth0/ifindex"
printf '52:54:00:12:34:56\n' > "$tmp/sysnet/eth0/address"

expect_name() { # case, name, where it came from
    got=$(sed -n 's/^RAYFARM_NAME=//p' "$tmp/run/worker.env")
    said=$(sed -n 's/^rayfarm-netboot-config: name //p' "$tmp/out")
    if [ "$got" = "$2" ] && [ "$said" = "$2 ($3)" ]; then
        echo "ok: $1"
    else
        echo "FAIL: $1: name '$got' said '$said', expected '$2' '$2 ($3)'"
        fails=$((fails + 1))
    fi
}

expect() { # name, master, key, what the hook must say (where it found each)
    got_master=$(sed -n 's/^RAYFARM_MASTER=//p' "$tmp/run/worker.env")
    got_key=$(cat "$tmp/run/worker.key")
    said=$(sed -n 's/^rayfarm-netboot-config: \(master .*\)/\1/p' "$tmp/out")
    if [ "$got_master" = "$2" ] && [ "$got_key" = "$3" ] && [ "$said" = "$4" ]; then
        echo "ok: $1"
    else
        echo "FAIL: $1: master '$got_master' key '$got_key' said '$said', expected '$2' '$3' '$4'"
        fails=$((fails + 1))
    fi
}

key=0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef
run_case "kernel command line" "quiet rayfarm.master=10.0.0.1:7878 rayfarm.key=$key ro" ""
expect "kernel command line" 10.0.0.1:7878 "$key" \
    "master 10.0.0.1:7878 (kernel command line), key (kernel command line)"

lease="ADDRESS=10.0.2.15
OPTION_224=$(hex 10.0.0.9:7878)
OPTION_225=$(hex "$key")"
run_case "DHCP lease" "quiet ro" "$lease"
expect "DHCP options 224 and 225" 10.0.0.9:7878 "$key" \
    "master 10.0.0.9:7878 (DHCP option 224), key (DHCP option 225)"

lease="ADDRESS=10.0.2.15
OPTION_224=$(hex 10.0.0.9:7878)00
OPTION_225=$(hex "$key")00"
run_case "NUL-terminated" "quiet ro" "$lease"
expect "DHCP options sent as C strings, ending in NUL" 10.0.0.9:7878 "$key" \
    "master 10.0.0.9:7878 (DHCP option 224), key (DHCP option 225)"

run_case "both" "rayfarm.master=10.0.0.1:7878" "$lease"
expect "the command line wins, the lease fills the key" 10.0.0.1:7878 "$key" \
    "master 10.0.0.1:7878 (kernel command line), key (DHCP option 225)"

run_case "named on the command line" "rayfarm.master=10.0.0.1:7878 rayfarm.name=render-07" "$lease"
expect_name "rayfarm.name= names the node" render-07 "kernel command line"
run_case "named by DHCP" "quiet" "$lease
HOSTNAME=desk/42"
expect_name "the lease's host name, made safe" desk-42 "DHCP host name"
run_case "named by its MAC" "quiet" "$lease"
expect_name "no name given: node-MAC of the leased interface" node-525400123456 "MAC of eth0"
run_case "no lease" "rayfarm.master=10.0.0.1:7878 rayfarm.key=$key" ""
expect_name "no lease yet: the first interface's MAC" node-525400123456 "MAC of eth0"

pin=89abcdef0123456789abcdef0123456789abcdef0123456789abcdef01234567
key_file="$key
tls-pin $pin"
run_case "pin on the command line" "rayfarm.master=10.0.0.1:7878 rayfarm.key=$key rayfarm.tls-pin=$pin" ""
expect "the pin joins the key in the key file" 10.0.0.1:7878 "$key_file" \
    "master 10.0.0.1:7878 (kernel command line), key (kernel command line), TLS pin (kernel command line)"
run_case "pin by DHCP" "quiet" "$lease
OPTION_226=$(hex "$pin")"
expect "DHCP option 226 gives the pin" 10.0.0.9:7878 "$key_file" \
    "master 10.0.0.9:7878 (DHCP option 224), key (DHCP option 225), TLS pin (DHCP option 226)"
run_case "no pin" "rayfarm.master=10.0.0.1:7878 rayfarm.key=$key" ""
if grep -q "no TLS pin (rayfarm.tls-pin= or DHCP option 226)" "$tmp/out"; then
    echo "ok: no pin is said, with where one comes from"
else
    echo "FAIL: no pin: not said: $(cat "$tmp/out")"
    fails=$((fails + 1))
fi

printf 'quiet ro\n' > "$tmp/cmdline"
if RAYFARM_NETBOOT_RUN=$tmp/run2 RAYFARM_NETBOOT_CMDLINE=$tmp/cmdline \
    RAYFARM_NETBOOT_LEASES=$tmp/none RAYFARM_NETBOOT_LEASE_WAIT=1 sh "$hook" > "$tmp/out" 2>&1; then
    echo "FAIL: no master, yet the hook succeeded"
    fails=$((fails + 1))
elif grep -q "no master" "$tmp/out"; then
    echo "ok: no master is refused, saying how to give one"
else
    echo "FAIL: no master: unclear message: $(cat "$tmp/out")"
    fails=$((fails + 1))
fi
[ "$fails" -eq 0 ]

#!/bin/sh
# Tests rayfarm-netboot-config, the boot hook that finds the master and the worker key:
# from the kernel command line, from a systemd-networkd DHCP lease (options 224 and 225,
# kept as OPTION_<code>=<hex>, with or without a trailing NUL), the command line winning
# over the lease, where it says it found each, and a clear
# failure with neither. Run by deploy/lint.sh; needs only a POSIX shell.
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
        RAYFARM_NETBOOT_LEASES=$tmp/leases RAYFARM_NETBOOT_LEASE_WAIT=1 sh "$hook" > "$tmp/out" 2>&1
}

expect() { # name, master, key, what the hook must say (where it found each)
    got_master=$(sed -n 's/^RAYFARM_MASTER=//p' "$tmp/run/worker.env")
    got_key=$(cat "$tmp/run/worker.key")
    said=$(sed -n 's/^rayfarm-netboot-config: //p' "$tmp/out")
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

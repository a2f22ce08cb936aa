#!/usr/bin/env bash
# Lints what deploy/ ships, with whichever linters this machine has (each one missing
# is said and skipped): the systemd units (systemd-analyze verify), the shell scripts
# (shellcheck), the Kubernetes manifests (yamllint, and check.py's structural checks).
# CI runs it (.ci/run).
set -euo pipefail
cd "$(dirname "$0")"
status=0

if command -v systemd-analyze >/dev/null; then
    # verify insists that ExecStart's binary exists; the units name the installed path
    # (/usr/local/bin), so they are checked as copies pointing at stand-in executables.
    tmp=$(mktemp -d)
    trap 'rm -rf "$tmp"' EXIT
    for unit in systemd/*.service; do
        name=$(basename "$unit")
        bin=${name%.service}
        printf '#!/bin/sh\n' > "$tmp/$bin"
        chmod +x "$tmp/$bin"
        sed "s|/usr/local/bin/$bin|$tmp/$bin|g" "$unit" > "$tmp/$name"
    done
    echo "== systemd-analyze verify $(cd systemd && echo *.service)"
    # verify prints problems and still exits 0 for some of them: any output fails.
    out=$(systemd-analyze verify "$tmp"/*.service 2>&1) || status=1
    if [ -n "$out" ]; then
        echo "$out"
        status=1
    fi
else
    echo "== systemd-analyze not found: units not verified"
fi

scripts=(netboot/build.sh netboot/boot-test.sh netboot/rootfs-overlay/usr/local/sbin/rayfarm-netboot-config
    netboot/test-config.sh netboot/master-unit-test.sh
    netboot/master-unit-overlay/usr/local/sbin/rayfarm-master-check slurm/rayfarm-workers.sbatch lint.sh)
if command -v shellcheck >/dev/null; then
    echo "== shellcheck ${scripts[*]}"
    shellcheck "${scripts[@]}" || status=1
else
    echo "== shellcheck not found: scripts not linted"
    for s in "${scripts[@]}"; do bash -n "$s" || status=1; done
fi

echo "== netboot/test-config.sh (the boot hook: kernel command line, DHCP lease)"
sh netboot/test-config.sh || status=1

if command -v yamllint >/dev/null; then
    echo "== yamllint kubernetes/"
    yamllint -d "{extends: default, rules: {line-length: {max: 100}, document-start: disable}}" \
        kubernetes/ || status=1
else
    echo "== yamllint not found: manifests not linted"
fi
if python3 -c 'import yaml' 2>/dev/null; then
    echo "== kubernetes/check.py"
    python3 kubernetes/check.py || status=1
else
    echo "== python3 with PyYAML not found: manifests not checked"
fi
exit $status

#!/usr/bin/env bash
# Install navbridge from this checkout as a systemd service on this machine (docs/service.md).
#
#   sudo ./systemd/install.sh                        install or upgrade; enable and (re)start
#   sudo ./systemd/install.sh --uninstall            stop, disable, remove the venv, unit, rule
#   sudo ./systemd/install.sh --uninstall --purge    ... and /etc/navbridge and its state too
#
# Settings from the environment:
#   PREFIX   where the venv goes (default /opt/navbridge)
#   PYTHON   the Python 3.11+ that builds the venv (default python3)
#   DESTDIR  put every file under this directory instead of / and touch no service (staging,
#            tests); the venv then works from there only.
set -euo pipefail

SRC=$(cd "$(dirname "$0")/.." && pwd)
PREFIX=${PREFIX:-/opt/navbridge}
PYTHON=${PYTHON:-python3}
DESTDIR=${DESTDIR:-}
ROOT=${DESTDIR%/}
VENV=$ROOT$PREFIX
UNIT=$ROOT/etc/systemd/system/navbridge.service
RULES=$ROOT/etc/udev/rules.d/99-navbridge.rules
CONF_DIR=$ROOT/etc/navbridge
CONF=$CONF_DIR/navbridge.toml
DOC=$VENV/share/doc/navbridge

say() { echo "navbridge install: $*"; }
die() {
    echo "navbridge install: $*" >&2
    exit 1
}

# Services are only touched on the real root of a machine that runs systemd.
with_systemd() { [ -z "$ROOT" ] && [ -d /run/systemd/system ]; }

# The usage is the comment at the top of this file, up to its first line of code.
usage() {
    awk 'NR > 1 { if (!/^#/) exit; sub(/^# ?/, ""); print }' "$0"
    exit "${1:-0}"
}

uninstall=0
purge=0
for arg in "$@"; do
    case "$arg" in
        --uninstall) uninstall=1 ;;
        --purge) purge=1 ;;
        -h | --help) usage ;;
        *) echo "navbridge install: unknown option $arg" >&2 && usage 64 >&2 ;;
    esac
done
[ "$purge" = 1 ] && [ "$uninstall" = 0 ] && die "--purge goes with --uninstall"
case "$PREFIX" in
    /?*) ;;
    *) die "PREFIX must be an absolute path, not '$PREFIX'" ;;
esac
if [ -z "$ROOT" ] && [ "$(id -u)" != 0 ]; then
    die "run as root: sudo $0 $*"
fi

do_uninstall() {
    if with_systemd; then
        systemctl disable --now navbridge.service 2>/dev/null || true
    fi
    rm -f "$UNIT" "$RULES"
    # Only a directory that is our venv is removed, never whatever PREFIX happens to name.
    if [ -f "$VENV/pyvenv.cfg" ] && [ -e "$VENV/bin/navbridge" ]; then
        rm -rf "$VENV"
    elif [ -e "$VENV" ]; then
        say "left $VENV alone: it is not navbridge's venv"
    fi
    if [ "$purge" = 1 ]; then
        rm -rf "$CONF_DIR" "$ROOT/var/lib/navbridge" "$ROOT/var/lib/private/navbridge"
    fi
    if with_systemd; then
        systemctl daemon-reload
        command -v udevadm >/dev/null 2>&1 && udevadm control --reload || true
    fi
    if [ "$purge" = 1 ]; then
        say "removed; configuration and state removed too"
    else
        say "removed; the configuration in $CONF_DIR is kept (--uninstall --purge removes it)"
    fi
}

need_python() {
    "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null ||
        die "navbridge needs Python 3.11 or newer as '$PYTHON' (set PYTHON=...)"
    # Debian and Raspberry Pi OS ship venv's pip separately, in python3-venv.
    if ! "$PYTHON" -c 'import ensurepip, venv' 2>/dev/null; then
        if [ -z "$ROOT" ] && command -v apt-get >/dev/null 2>&1; then
            say "installing python3-venv"
            apt-get update -qq
            DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv >/dev/null
        else
            die "'$PYTHON' cannot make a venv: install python3-venv"
        fi
    fi
}

do_install() {
    need_python
    if [ ! -x "$VENV/bin/python" ]; then
        say "creating the venv in $VENV"
        "$PYTHON" -m venv "$VENV"
    fi
    say "installing navbridge from $SRC into $VENV"
    # --upgrade: a checkout of the same version number is still reinstalled (an upgrade).
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade "$SRC"
    "$VENV/bin/navbridge" --version

    install -d -m 755 "$DOC"
    install -m 644 "$SRC/README.md" "$SRC/docs/service.md" "$DOC/"
    install -d -m 755 "$(dirname "$UNIT")"
    sed "s#/opt/navbridge#$PREFIX#g" "$SRC/systemd/navbridge.service" >"$UNIT.new"
    chmod 644 "$UNIT.new"
    mv "$UNIT.new" "$UNIT"
    # The rule and the configuration are the user's once installed: an upgrade keeps them.
    if [ ! -e "$RULES" ]; then
        install -D -m 644 "$SRC/systemd/99-navbridge.rules" "$RULES"
    else
        say "kept $RULES"
    fi
    if [ ! -e "$CONF" ]; then
        install -D -m 644 "$SRC/config/navbridge.toml" "$CONF"
        say "wrote an example configuration to $CONF: set [serial] port and [mavlink] endpoints"
    else
        say "kept $CONF"
    fi
    if ! "$VENV/bin/navbridge" check-config "$CONF"; then
        die "fix $CONF, then: sudo systemctl restart navbridge"
    fi

    if with_systemd; then
        systemctl daemon-reload
        if command -v udevadm >/dev/null 2>&1; then
            udevadm control --reload
            udevadm trigger --subsystem-match=tty --action=add || true
        fi
        systemctl enable navbridge.service
        # restart, not start: after an upgrade the new code must run.
        systemctl restart navbridge.service
        systemctl --no-pager --lines=5 status navbridge.service || true
        say "running; logs: journalctl -u navbridge -f"
    elif [ -z "$ROOT" ]; then
        say "systemd is not running here: nothing was enabled or started"
    else
        say "installed under $ROOT; no service touched"
    fi
}

if [ "$uninstall" = 1 ]; then
    do_uninstall
else
    do_install
fi

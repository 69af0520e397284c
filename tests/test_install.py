"""systemd/install.sh, run for real into a DESTDIR in tmp_path: a real venv, a real pip install of
this checkout (dependencies from the package index or pip's cache), the unit, the rule and the
configuration, then an upgrade and the removal. With DESTDIR set the script touches no service
and nothing outside tmp_path; what it would do with systemctl cannot run here (no systemd).

The script runs pip three times, into one venv: only the first fetches the dependencies; the
other two find them installed and fetch only the build backend. Where the index sends no cache
headers (this machine's), pip's cache stays empty, so a shared cache dir would save nothing.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / "systemd" / "install.sh"


def install(dest: Path, *args: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["bash", str(SCRIPT), *args],
        env={**os.environ, "DESTDIR": str(dest), **env},
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


def test_install_upgrade_uninstall(tmp_path):
    dest = tmp_path / "root"
    # The first install, as a user runs it on a fresh machine: a new venv and every dependency
    # resolved from the package index; it proves this checkout installs and runs.
    result = install(dest, PREFIX="/opt/nb")
    assert result.returncode == 0, result.stdout + result.stderr
    venv = dest / "opt" / "nb"
    navbridge = venv / "bin" / "navbridge"
    version = subprocess.run([navbridge, "--version"], capture_output=True, text=True, check=True)
    assert version.stdout.startswith("navbridge ")

    unit = dest / "etc/systemd/system/navbridge.service"
    text = unit.read_text()
    assert "ExecStart=/opt/nb/bin/navbridge run --config /etc/navbridge/navbridge.toml" in text
    assert "/opt/navbridge" not in text  # PREFIX everywhere, the docs path too
    assert (venv / "share/doc/navbridge/service.md").exists()
    # The console's page, every file of it (package data).
    static = REPO / "navbridge/web/static"
    (installed,) = venv.glob("lib/python3*/site-packages/navbridge/web/static")
    assert sorted(p.name for p in installed.iterdir()) == sorted(p.name for p in static.iterdir())
    config = dest / "etc/navbridge/navbridge.toml"
    assert config.read_text() == (REPO / "config/navbridge.toml").read_text()
    rules = dest / "etc/udev/rules.d/99-navbridge.rules"
    assert rules.read_text() == (REPO / "systemd/99-navbridge.rules").read_text()

    if shutil.which("systemd-analyze"):
        # The installed unit with the installed binary, as in test_systemd_files.
        copy = tmp_path / "navbridge.service"
        copy.write_text(text.replace("/opt/nb/", f"{venv}/"))
        verify = subprocess.run(
            ["systemd-analyze", "verify", "--man=no", str(copy)], capture_output=True, text=True
        )
        assert (verify.returncode, verify.stderr) == (0, "")

    # The second, an upgrade over it: pip reinstalls the checkout, and what the user changed
    # (the configuration and the rule) is kept.
    config.write_text('[serial]\nport = "/dev/navbridge"\n')
    rules.write_text('SUBSYSTEM=="tty", ATTRS{idVendor}=="0403", SYMLINK+="navbridge"\n')
    unit.write_text("edited\n")
    result = install(dest, PREFIX="/opt/nb")
    assert result.returncode == 0, result.stdout + result.stderr
    assert config.read_text() == '[serial]\nport = "/dev/navbridge"\n'
    assert "SYMLINK" in rules.read_text()
    assert unit.read_text() == text  # the unit is ours: replaced
    assert "/dev/navbridge at 115200 baud" in result.stdout  # the kept file was checked

    # The third: a kept configuration the new version rejects stops the install before any
    # (re)start.
    config.write_text("[serial]\nspeed = 1\n")
    result = install(dest, PREFIX="/opt/nb")
    assert result.returncode == 1
    assert "serial.speed: unknown key" in result.stderr

    result = install(dest, "--uninstall", PREFIX="/opt/nb")
    assert result.returncode == 0, result.stdout + result.stderr
    assert not venv.exists() and not unit.exists() and not rules.exists()
    assert config.exists()  # kept without --purge
    result = install(dest, "--uninstall", "--purge", PREFIX="/opt/nb")
    assert result.returncode == 0, result.stdout + result.stderr
    assert not config.parent.exists()


def test_uninstall_leaves_a_prefix_that_is_not_its_venv(tmp_path):
    dest = tmp_path / "root"
    precious = dest / "opt" / "data"
    precious.mkdir(parents=True)
    (precious / "keep.txt").write_text("mine")
    result = install(dest, "--uninstall", PREFIX="/opt/data")
    assert result.returncode == 0
    assert (precious / "keep.txt").read_text() == "mine"
    assert "not navbridge's venv" in result.stdout


@pytest.mark.parametrize(
    ("args", "env", "message"),
    [
        (["--bogus"], {}, "unknown option --bogus"),
        (["--purge"], {}, "--purge goes with --uninstall"),
        ([], {"PREFIX": "opt/nb"}, "PREFIX must be an absolute path"),
        ([], {"PYTHON": "/nonexistent/python"}, "needs Python 3.11 or newer"),
    ],
)
def test_bad_invocations_say_why_in_one_line(tmp_path, args, env, message):
    result = install(tmp_path / "root", *args, **env)
    assert result.returncode != 0
    assert message in result.stderr
    assert not (tmp_path / "root" / "etc").exists()


def test_help_is_the_usage_and_ends_with_it(tmp_path):
    result = install(tmp_path / "root", "--help")
    assert result.returncode == 0
    lines = result.stdout.splitlines()
    assert lines[0].startswith("Install navbridge from this checkout")
    assert "sudo ./systemd/install.sh --uninstall --purge" in result.stdout
    assert lines[-1].strip() == "tests); the venv then works from there only."
    assert "set -euo pipefail" not in result.stdout
    assert not (tmp_path / "root").exists()


def test_refuses_to_run_as_a_user_on_the_real_root():
    setpriv = shutil.which("setpriv")
    if setpriv is None or os.geteuid() != 0:
        pytest.skip("needs root and setpriv to become an ordinary user")
    env = {k: v for k, v in os.environ.items() if k != "DESTDIR"}
    # The script's text is handed to bash, not its path: the user may not be able to read a
    # clone in a private home (/root is 0700). From / it finds its source dir as / and stops at
    # the user check, which comes before anything is read from there.
    script = SCRIPT.read_text()
    result = subprocess.run(
        [
            setpriv,
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
            "bash",
            "-c",
            script,
            "install.sh",
        ],
        env=env,
        cwd="/",
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 1
    assert "run as root: sudo" in result.stderr

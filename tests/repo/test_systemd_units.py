"""The shipped systemd units: required keys present, and `systemd-analyze verify` clean when available."""

from __future__ import annotations

import re
import shutil
import subprocess
from collections import defaultdict
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
SYSTEMD = ROOT / "systemd"


def parse_unit(path: Path) -> dict[str, dict[str, list[str]]]:
    """A unit file as {section: {key: [values...]}} (keys may repeat, as systemd allows)."""
    out: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    section = None
    pending = ""
    for raw in path.read_text().splitlines():
        line = pending + raw.strip()
        pending = ""
        if not line or line[0] in "#;":
            continue
        if line.endswith("\\"):
            pending = line[:-1] + " "
            continue
        m = re.fullmatch(r"\[([A-Za-z]+)\]", line)
        if m:
            section = m.group(1)
            continue
        assert section is not None, f"{path.name}: key outside a section: {line}"
        key, sep, value = line.partition("=")
        assert sep, f"{path.name}: not a key=value line: {line}"
        out[section][key.strip()].append(value.strip())
    return out


@pytest.fixture(scope="module")
def daemon():
    return parse_unit(SYSTEMD / "cpmctl.service")


@pytest.fixture(scope="module")
def emulator():
    return parse_unit(SYSTEMD / "cpmctl-emulator.service")


def one(unit, section, key):
    values = unit[section][key]
    assert len(values) == 1, f"{section}.{key}: expected exactly one value, got {values}"
    return values[0]


def env(unit) -> dict[str, str]:
    return dict(v.split("=", 1) for v in unit["Service"]["Environment"])


def test_daemon_is_type_notify_with_a_watchdog(daemon):
    assert one(daemon, "Service", "Type") == "notify"
    assert one(daemon, "Service", "NotifyAccess") == "main"
    assert one(daemon, "Service", "WatchdogSec") == "1s"
    assert one(daemon, "Service", "Restart") == "on-failure"
    assert one(daemon, "Service", "RestartSec")
    assert one(daemon, "Service", "RestartPreventExitStatus") == "2"  # config errors: no restart loop


def test_daemon_command_line_follows_the_interface_contract(daemon):
    cmd = one(daemon, "Service", "ExecStart").split()
    assert cmd[:3] == ["/usr/bin/env", "cpmctl", "daemon"]
    assert cmd[cmd.index("--config") + 1] == "/etc/cpmctl/controller.yaml"
    assert cmd[cmd.index("--socket") + 1] == "/run/cpmctl/control.sock"
    assert env(daemon)["PATH"].split(":")[0] == "/opt/cpmctl/venv/bin"


def test_daemon_directories_user_and_numba_cache(daemon):
    s = daemon["Service"]
    assert s["RuntimeDirectory"] == ["cpmctl"]  # /run/cpmctl/control.sock
    assert s["StateDirectory"] == ["cpmctl"]  # flight recorder
    assert s["CacheDirectory"] == ["cpmctl"]
    assert env(daemon)["NUMBA_CACHE_DIR"].startswith("/var/cache/cpmctl")
    assert one(daemon, "Service", "User") == "cpmctl" and one(daemon, "Service", "Group") == "cpmctl"
    assert "dialout" in one(daemon, "Service", "SupplementaryGroups").split()


def test_daemon_real_time_limits_and_stop_behaviour(daemon):
    assert int(one(daemon, "Service", "LimitRTPRIO")) >= 80  # the config's default loop priority
    shipped_nice = yaml.safe_load(open(ROOT / "config" / "controller.yaml"))["loop"]["realtime"]["nice"]
    assert int(one(daemon, "Service", "LimitNICE")) <= shipped_nice  # the shipped loop nice level is permitted
    assert "Nice" not in daemon["Service"]  # the nice level is the loop thread's, not the whole process's
    assert one(daemon, "Service", "LimitMEMLOCK") == "infinity"
    assert "CPUSchedulingPolicy" not in daemon["Service"]  # real time is the loop thread's opt-in
    assert one(daemon, "Service", "KillSignal") == "SIGTERM"
    assert one(daemon, "Service", "KillMode") == "mixed"
    assert one(daemon, "Service", "TimeoutStopSec")


def test_daemon_sandboxing(daemon):
    s = daemon["Service"]
    for key, value in {
        "NoNewPrivileges": "yes",
        "ProtectSystem": "strict",
        "ProtectHome": "yes",
        "PrivateTmp": "yes",
        "ProtectKernelTunables": "yes",
        "ProtectKernelModules": "yes",
        "ProtectControlGroups": "yes",
        "RestrictNamespaces": "yes",
        "IPAddressDeny": "any",
        "DevicePolicy": "closed",
        "MemoryDenyWriteExecute": "no",  # numba JIT needs W+X pages
        "RestrictRealtime": "no",  # the opt-in SCHED_FIFO loop
    }.items():
        assert s[key] == [value], key
    assert set(one(daemon, "Service", "RestrictAddressFamilies").split()) == {"AF_UNIX", "AF_CAN", "AF_NETLINK"}
    allowed = {v.split()[0] for v in s["DeviceAllow"]}
    assert {"char-ttyUSB", "char-ttyACM"} <= allowed
    assert one(daemon, "Service", "CapabilityBoundingSet") == ""
    assert one(daemon, "Install", "WantedBy") == "multi-user.target"


def test_emulator_unit_serves_a_pty_for_the_daemon(emulator):
    cmd = one(emulator, "Service", "ExecStart").split()
    assert cmd[:3] == ["/usr/bin/env", "cpmctl", "emulator"]
    for flag, value in {
        "--transport": "serial",
        "--clock": "realtime",
        "--config": "/etc/cpmctl/emulator.yaml",
    }.items():
        assert cmd[cmd.index(flag) + 1] == value
    link = cmd[cmd.index("--link") + 1]
    assert link.startswith("/run/" + one(emulator, "Service", "RuntimeDirectory") + "/")
    assert one(emulator, "Service", "User") == "cpmctl"
    assert one(emulator, "Unit", "Before") == "cpmctl.service"
    dropin = parse_unit(SYSTEMD / "cpmctl.service.d" / "sil-emulator.conf")
    assert dropin["Unit"]["Requires"] == ["cpmctl-emulator.service"]
    assert "char-pts rw" in dropin["Service"]["DeviceAllow"]


def test_sysusers_creates_the_dedicated_user():
    lines = [
        ln.split()
        for ln in (SYSTEMD / "cpmctl.sysusers.conf").read_text().splitlines()
        if ln.strip() and not ln.startswith("#")
    ]
    assert ["u", "cpmctl"] == lines[0][:2]
    assert ["m", "cpmctl", "dialout"] in lines


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed")
def test_systemd_analyze_verify_is_clean(tmp_path):
    units = []
    for name in ("cpmctl.service", "cpmctl-emulator.service"):
        (tmp_path / name).write_text((SYSTEMD / name).read_text())
        units.append(str(tmp_path / name))
    try:
        proc = subprocess.run(["systemd-analyze", "verify", *units], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as err:
        pytest.skip(f"systemd-analyze verify could not run here: {err}")
    # verify reports unknown keys and bad values as messages naming the file (its exit status stays 0)
    ours = [ln for ln in (proc.stdout + proc.stderr).splitlines() if str(tmp_path) in ln]
    assert ours == [], "\n".join(ours)


# --- the CAN template unit ----------------------------------------------------------------------
# The keys in which cpmctl@.service may differ from cpmctl.service; everything else stays in step.
TEMPLATE_DIFFERS = {("Unit", "Description"), ("Unit", "After"), ("Unit", "BindsTo"), ("Service", "ExecStart"),
                    ("Service", "RuntimeDirectory")}


@pytest.fixture(scope="module")
def can_template():
    return parse_unit(SYSTEMD / "cpmctl@.service")


def test_can_template_is_bound_to_its_device(can_template):
    assert one(can_template, "Unit", "BindsTo") == "sys-subsystem-net-devices-%i.device"
    assert "sys-subsystem-net-devices-%i.device" in one(can_template, "Unit", "After").split()
    cmd = one(can_template, "Service", "ExecStart").split()
    assert cmd[cmd.index("--transport") + 1] == "can" and cmd[cmd.index("--can-channel") + 1] == "%i"
    assert cmd[cmd.index("--can-interface") + 1] == "socketcan"
    assert cmd[cmd.index("--socket") + 1] == "/run/cpmctl/%i/control.sock"
    assert one(can_template, "Service", "RuntimeDirectory") == "cpmctl/%i"
    assert "AF_CAN" in one(can_template, "Service", "RestrictAddressFamilies").split()


def test_can_template_matches_the_plain_unit_elsewhere(daemon, can_template):
    keys = {(s, k) for s in set(daemon) | set(can_template) for k in set(daemon[s]) | set(can_template[s])}
    for section, key in sorted(keys - TEMPLATE_DIFFERS):
        assert daemon[section][key] == can_template[section][key], f"[{section}] {key}"


def test_networkd_example_brings_the_bus_up_at_the_config_bitrate():
    import yaml

    net = parse_unit(SYSTEMD / "80-cpmctl-can.network")
    assert one(net, "Match", "Name") == "can0"
    rate = one(net, "CAN", "BitRate")
    bits = int(float(rate[:-1]) * {"K": 1e3, "M": 1e6}[rate[-1]]) if rate[-1] in "KM" else int(rate)
    cfg = yaml.safe_load((SYSTEMD.parent / "config" / "controller.yaml").read_text())
    assert bits == cfg["transport"]["can_bitrate"]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed")
def test_systemd_analyze_verify_the_can_instance(tmp_path):
    (tmp_path / "cpmctl@.service").write_text((SYSTEMD / "cpmctl@.service").read_text())
    try:
        proc = subprocess.run(["systemd-analyze", "verify", str(tmp_path / "cpmctl@can0.service")],
                              capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as err:
        pytest.skip(f"systemd-analyze verify could not run here: {err}")
    ours = [ln for ln in (proc.stdout + proc.stderr).splitlines() if str(tmp_path) in ln]
    assert ours == [], "\n".join(ours)

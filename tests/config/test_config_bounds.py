"""Config bounds from the physics (issue 11 item 6): each refusal names the file, the key and
the bound. The physical facts are recomputed here independently of cpmctl/config/physics.py:
the actuator's lever dl/dq by finite differences of the model's own l(q) (14), the top speed
from the steady state of the motor equation (13), the wire range from encoding a VOLTAGE_CMD."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from cpmctl.cli import main
from cpmctl.config import load_robot
from cpmctl.config.controller import load_controller
from cpmctl.errors import ConfigError
from firmware_protocol import VoltageCommand, decode, encode


@pytest.fixture()
def base(repo):
    with open(repo / "config" / "controller.yaml") as fh:
        data = yaml.safe_load(fh)
    data["model"] = str(repo / "config" / "cpm.yaml")
    return data


def refused(tmp_path, data, key, text):
    p = tmp_path / "controller.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as e:
        load_controller(str(p))
    assert e.value.file == str(p) and e.value.key_path == key, str(e.value)
    assert text in e.value.rule, str(e.value)
    return e.value


def accepted(tmp_path, data):
    p = tmp_path / "controller.yaml"
    p.write_text(yaml.safe_dump(data))
    return load_controller(str(p))


def slowest_joint_speed(model, joint, V=24.0, n=2001):
    """Top speed of an actuated joint at V where its lever |dl/dq| is largest [rad/s]."""
    lo, hi = model.joint_limits[joint]
    q = np.tile(np.mean(model.joint_limits, axis=1), (n, 1))
    q[:, joint] = np.linspace(lo, hi, n)
    d = np.array([model.actuator_extension(x)[joint - 1] for x in q])
    lever = np.abs(np.gradient(d, q[:, joint]))
    mot = getattr(model.params.motors, ("waist", "shoulder", "elbow", "wrist")[joint])
    return float(mot.K * V / mot.B / lever.max())


def test_the_voltage_limit_is_at_most_what_the_wire_can_carry(repo, tmp_path):
    wire = abs(decode(encode(VoltageCommand(0, (1e6, -1e6, 0.0, 0.0)))).u[1])  # the codec saturates
    assert wire == pytest.approx(32.768, abs=0.005)
    text = (repo / "config" / "cpm.yaml").read_text()
    bad = tmp_path / "cpm.yaml"
    bad.write_text(text.replace("voltage_limit: 24.0", "voltage_limit: 1.0e+6"))
    with pytest.raises(ConfigError) as e:
        load_robot(str(bad))
    assert e.value.key_path == "voltage_limit" and "must be in (0, 32.764] V" in e.value.rule
    bad.write_text(text.replace("voltage_limit: 24.0", "voltage_limit: 32.7"))
    assert load_robot(str(bad)).voltage_limit == 32.7


def test_jog_joint_speeds_are_within_the_top_speed_at_the_voltage_limit(tmp_path, base, model):
    top = slowest_joint_speed(model, 1)  # shoulder: ~0.68 rad/s where its lever is longest
    assert 0.5 < top < 0.9
    base["jog"]["max_joint_velocity"] = [0.3, top * 1.02, 0.3, 0.5]
    refused(tmp_path, base, "jog.max_joint_velocity[1]", f"must be <= {top:.3g} rad/s")
    base["jog"]["max_joint_velocity"] = [0.3, top * 0.98, 0.3, 0.5]
    accepted(tmp_path, base)
    base["jog"]["max_joint_velocity"] = [1e9, 0.3, 0.3, 0.5]
    refused(tmp_path, base, "jog.max_joint_velocity[0]", "must be <= 4.8 rad/s")


def test_path_speed_is_within_what_the_wrist_can_do(tmp_path, base):
    base["safety"]["max_path_speed"] = 1e6
    refused(tmp_path, base, "safety.max_path_speed", "with every joint at its top speed")


def test_cartesian_jog_speed_is_within_what_the_wrist_can_do(tmp_path, base):
    base["jog"]["max_cartesian_velocity"] = 1e6
    refused(tmp_path, base, "jog.max_cartesian_velocity", "with every joint at its top speed")


def test_extension_rate_bound_sits_above_the_top_speed_and_below_a_glitch(tmp_path, base, model):
    m = model.params.motors.shoulder
    top = m.K * 24.0 / m.B  # steady state of (13): B d' = K V
    base["estimator"]["max_extension_rate"] = 1e9
    refused(tmp_path, base, "estimator.max_extension_rate", f"times the top speed {top:.3g} m/s")
    base["estimator"]["max_extension_rate"] = 1.5 * top  # real full-speed motion would read implausible
    refused(tmp_path, base, "estimator.max_extension_rate", f"must be in [{2 * top:.3g}")


def test_waist_rate_bound_sits_above_the_waist_top_speed(tmp_path, base, model):
    m = model.params.motors.waist
    top = m.K * 24.0 / m.B / m.gear_ratio  # 4.8 rad/s at the joint
    base["estimator"]["max_waist_rate"] = 3.0  # the old default, below the waist's own top speed
    refused(tmp_path, base, "estimator.max_waist_rate", f"the top speed {top:.3g} rad/s")
    base["estimator"]["max_waist_rate"] = 1e9
    refused(tmp_path, base, "estimator.max_waist_rate", "must be in [9.6, 96]")


def test_the_stale_timeout_is_below_the_firmware_watchdog(tmp_path, base):
    base["safety"]["stale_timeout"] = base["transport"]["watchdog_timeout"]
    refused(tmp_path, base, "safety.stale_timeout", "must be below transport.watchdog_timeout (0.05 s)")
    base["safety"]["stale_timeout"] = 1e12
    refused(tmp_path, base, "safety.stale_timeout", "must be below transport.watchdog_timeout")
    base["safety"]["stale_timeout"] = 0.0015  # shorter than the answer to a command takes
    refused(tmp_path, base, "safety.stale_timeout", "at least two loop periods")


def test_the_controlled_stop_is_bounded_by_the_hold_servo(tmp_path, base):
    base["safety"]["controlled_stop_time"] = 1e9
    refused(tmp_path, base, "safety.controlled_stop_time", "must be <= 0.5 s, 10 time constants")


def test_the_singularity_floor_is_above_the_laws_own(tmp_path, base):
    base["safety"]["singularity_margin_floor"] = 0.0
    refused(tmp_path, base, "safety.singularity_margin_floor",
            "must be above controllers.singularity.margin_floor (0.001)")


def test_the_path_deviation_bound_is_below_the_path_radius(tmp_path, base):
    base["safety"]["deviation_limit"] = 1e300
    refused(tmp_path, base, "safety.deviation_limit", "must be below the smallest path radius (0.1 m)")


def test_config_check_reports_a_physics_bound_in_one_line(tmp_path, base, capsys):
    base["safety"]["max_path_speed"] = 1e6
    p = tmp_path / "controller.yaml"
    p.write_text(yaml.safe_dump(base))
    assert main(["config", "check", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "safety.max_path_speed: must be <=" in err and "Traceback" not in err

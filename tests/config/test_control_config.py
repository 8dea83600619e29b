"""controller.yaml: the shipped file, and bad gains / frames / radii giving clear typed errors."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from cpmctl.config.control import load_control
from cpmctl.config.controller import load_controller
from cpmctl.control.gains import check_hurwitz, closed_loop_poles, pack_tfl_gains
from cpmctl.errors import ConfigError, GainError, PathError


@pytest.fixture(scope="module")
def shipped(repo):
    return str(repo / "config" / "controller.yaml")


@pytest.fixture()
def write(tmp_path, shipped, repo):
    """Write a modified copy of the shipped file; returns its path."""
    base = yaml.safe_load(open(shipped, encoding="utf-8"))
    base["model"] = str(repo / "config" / "cpm.yaml")

    def _write(edit):
        data = copy.deepcopy(base)
        edit(data)
        p = tmp_path / "controller.yaml"
        p.write_text(yaml.safe_dump(data), encoding="utf-8")
        return str(p)

    return _write


def test_shipped_config_has_the_papers_paths_and_documented_poles(shipped):
    cfg = load_control(shipped)
    fig3 = cfg.path("paper-fig3")
    assert fig3.centre == (0.5, 0.0, 0.0) and fig3.radius == 0.1 and fig3.psi == 0.0
    assert fig3.frame == ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0))
    fig4 = cfg.path("paper-fig4")
    assert fig4.centre == (0.0, 0.5, 0.1) and fig4.frame == ((1, 0, 0), (0, 1, 0), (0, 0, 1))
    poles = np.sort(closed_loop_poles(cfg.controllers.transversal.K).real)
    assert np.allclose(poles, [-30, -30, -30, -15, -15, -15])  # as the file's comment says
    assert cfg.elbow_sign == -1
    assert cfg.controllers.tangential.speed_ref == 0.1
    with pytest.raises(PathError, match="unknown path 'nope'.*paper-fig3, paper-fig4"):
        cfg.path("nope")
    with pytest.raises(GainError, match="mode must be one of robust, state_feedback"):
        cfg.tfl_gains("fast")


def set_in(data, keys, value):
    d = data
    for k in keys[:-1]:
        d = d[k]
    d[keys[-1]] = value


UNSTABLE_K = [[450.0, -45.0, 0, 0, 0, 0], [0, 0, -450.0, -45.0, 0, 0], [0, 0, 0, 0, -450.0, -45.0]]


@pytest.mark.parametrize(
    "keys, value, where, match",
    [
        (("controllers", "transversal", "K"), UNSTABLE_K, "controllers.transversal.K",
         r"not Hurwitz: eigenvalue 8\.423\d* has real part >= 0"),  # s^2 + 45 s - 450
        (("controllers", "transversal", "K"), [[-1.0, -1.0, 0.0]] * 3, r"controllers.transversal.K\[0\]",
         "must have shape 6"),
        (("controllers", "transversal", "robust", "K0"),
         [[900.0, 0, 0, 0, 0, 0], [0] * 6, [0] * 6], "controllers.transversal.robust.K0", "K \\+ K0.*not Hurwitz"),
        (("controllers", "transversal", "robust", "mu"), 0.0, "controllers.transversal.robust.mu", "must be > 0"),
        (("paths", "paper-fig3", "frame", "Y_c3"), [0.0, 1.0, 0.0], "paths.paper-fig3.frame",
         r"is left-handed \(det = -1\)"),
        (("paths", "paper-fig3", "frame", "Y_c2"), [0.0, 0.6, 0.8], "paths.paper-fig3.frame",
         "Y_c1 and Y_c2|Y_c2 and Y_c3 are not orthogonal"),
        (("paths", "paper-fig4", "radius"), 0.0, "paths.paper-fig4.radius", "must be > 0"),
        (("paths", "paper-fig4", "radius"), -0.1, "paths.paper-fig4.radius", "must be > 0"),
        (("controllers", "pid", "Kd"), [1.0, 2.0, 3.0], "controllers.pid.Kd", "must have shape 4"),
        (("controllers", "tangential", "Kp"), -1.0, "controllers.tangential.Kp", "must be > 0"),
        (("controllers", "tangential", "gain"), 1.0, "controllers.tangential.gain", "unknown key"),
    ],
)
def test_bad_config_is_refused_naming_file_key_and_rule(write, keys, value, where, match):
    path = write(lambda d: set_in(d, keys, value))
    with pytest.raises(ConfigError, match=match) as info:
        load_controller(path)
    assert str(info.value).startswith(path + ": ")
    assert __import__("re").fullmatch(where, info.value.key_path)


def test_k2_cannot_be_configured(write):
    path = write(lambda d: set_in(d, ("controllers", "transversal", "robust", "K2"), [[0.0] * 6] * 3))
    with pytest.raises(ConfigError, match="unknown key 'K2'"):
        load_controller(path)


def test_missing_model_file_is_a_config_error(write):
    path = write(lambda d: set_in(d, ("model",), "no-such-model.yaml"))
    with pytest.raises(ConfigError, match="no-such-model.yaml: no such file"):
        load_control(path)


def test_programmatic_gains_are_checked_too():
    K = np.array(UNSTABLE_K)
    with pytest.raises(GainError, match="K: A_perp \\+ B_perp K is not Hurwitz"):
        check_hurwitz(K)
    ok = dict(K0=np.zeros((3, 6)), K1=np.zeros((3, 6)), mu=1e-3, robust=True, kp=1.0, ki=0.0,
              integral_limit=1.0, speed_ref=0.1, voltage_limit=24.0, margin_floor=1e-3,
              centre_tolerance=1e-3, authority_floor=1e-3)
    with pytest.raises(GainError, match="not Hurwitz"):
        pack_tfl_gains(K=K, **ok)
    with pytest.raises(GainError, match="K: must have shape 3x6, got 3x3"):
        pack_tfl_gains(K=np.eye(3), **ok)
    # a marginally stable K (no damping on one channel: poles on the imaginary axis) is refused
    K = -np.kron(np.eye(3), [[100.0, 20.0]])
    K[1, 3] = 0.0
    with pytest.raises(GainError, match="eigenvalue 0[+-]10j"):
        check_hurwitz(K)

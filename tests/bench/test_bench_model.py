"""`cpmctl bench --only model`: the model API's call cost beside pinocchio's, as documented keys.
No timing is asserted (a benchmark, not a test)."""

from __future__ import annotations

import json
import sys

import numpy as np

from cpmctl.bench import model as bench_model
from cpmctl.cli import main


def test_bench_only_model_prints_both_halves_and_their_ratio(capsys):
    assert main(["bench", "--json", "--quick", "--only", "model"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("model_api_us_median", "model_api_out_us_median", "model_kernel_us_median",
                "model_pinocchio_us_median"):
        assert isinstance(result[key], float) and result[key] > 0, key
    assert result["model_api_vs_pinocchio"] == round(result["model_api_us_median"]
                                                     / result["model_pinocchio_us_median"], 2)
    assert result["model_pinocchio_note"] is None and "unavailable" not in result


def test_without_pinocchio_its_half_is_skipped_with_a_note(monkeypatch):
    monkeypatch.setitem(sys.modules, "pinocchio", None)  # import pinocchio -> ImportError
    out = bench_model.run(calls=200, batch=100)
    assert out["model_pinocchio_us_median"] is None and out["model_api_vs_pinocchio"] is None
    assert "pinocchio is not installed" in out["model_pinocchio_note"]
    assert out["model_api_us_median"] > 0


def test_the_pinocchio_arm_is_the_same_arm(model):
    """Independent check that the comparison is fair: pinocchio's M and C q' + G of the four DH
    links equal the model's rigid-body part (the model adds the actuators' averaged inertia
    and the motors, so compare against the bare links: cpm.yaml packed without them)."""
    import pinocchio as pin

    from cpmctl.model.rigid_body import coriolis_vector, gravity_vector, mass_matrix
    from cpmctl.model.robot_model import pack

    _, pm, pd = bench_model.pinocchio_arm(model.params)
    P = pack(model.params, actuators_in_links=False)
    q, qd = np.array(bench_model.Q), np.array(bench_model.QD)
    np.testing.assert_allclose(pin.crba(pm, pd, q), mass_matrix(q, P), atol=1e-12)
    np.testing.assert_allclose(pin.rnea(pm, pd, q, qd, np.zeros(4)), coriolis_vector(q, qd, P) + gravity_vector(q, P),
                               atol=1e-10)

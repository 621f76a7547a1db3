"""The README's model-file example is a working model (issue 12: what a newcomer copies)."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

pytest.importorskip("sympy")

import dynalab  # noqa: E402

README = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "README.md")


def test_readme_rlc_file_runs_and_charges_the_capacitor(tmp_path):
    text = open(README, encoding="utf-8").read()
    block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    path = tmp_path / "rlc.toml"
    path.write_text(block, encoding="utf-8")
    model = dynalab.models.get_model(str(path))
    res = dynalab.simulate(model, (0, 10), options=dynalab.odeset(RelTol=1e-8, AbsTol=1e-12))
    R, L, C, v = 10.0, 0.5, 0.01, 1.0
    # Closed form of the underdamped series RLC step response: q(t) = C v (1 - e^{-a t}
    # (cos w t + a/w sin w t)), a = R / 2L, w = sqrt(1/LC - a^2).
    a = R / (2 * L)
    w = np.sqrt(1 / (L * C) - a**2)
    q = C * v * (1 - np.exp(-a * res.t) * (np.cos(w * res.t) + a / w * np.sin(w * res.t)))
    np.testing.assert_allclose(res["q"], q, atol=1e-9)
    assert model.output_names[0] == "vC"
    np.testing.assert_allclose(model.outputs(res)[:, 0], q / C, atol=1e-7)

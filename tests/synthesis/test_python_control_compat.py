"""python-control's own ``control/tests/robust_test.py`` (from the installed package) run
against :func:`ulmlpv.synthesis.hinfsyn` in place of ``control.hinfsyn``.

Every test of that file (12; those calling ``hinfsyn``, directly or through ``mixsyn``, with
ours) runs unmodified, nothing skipped. ``TestHinf::testHinfsyn`` compares the controller's
*matrices* with SB10AD's central controller ``K = -1/(s + 3)`` (from Octave): the gamma
iteration builds the same central controller. On the LMI route that plant's optimum of 0
has many optimal controllers; what does not depend on the algorithm is checked on both
routes in ``test_hinfsyn_plant_algorithm_independent``.
"""

import importlib

import numpy as np
import pytest

from ulmlpv.synthesis import SynthesisOptions, hinfsyn


@pytest.fixture
def robust_test(monkeypatch):
    pytest.importorskip("slycot")  # the module's tests are decorated @slycotonly
    import control.robust

    mod = importlib.import_module("control.tests.robust_test")
    monkeypatch.setattr(control.robust, "hinfsyn", hinfsyn)  # what mixsyn calls
    monkeypatch.setattr(mod, "hinfsyn", hinfsyn)
    return mod


def _cases():
    """Every test method of every test class of the module."""
    mod = pytest.importorskip("control.tests.robust_test")
    out = []
    for cname in sorted(c for c in dir(mod) if c.startswith("Test") and isinstance(getattr(mod, c), type)):
        cls = getattr(mod, cname)
        for m in sorted(a for a in dir(cls) if a.startswith("test")):
            out.append(pytest.param(cname, m, id=f"{cname}::{m}"))
    return out


@pytest.mark.filterwarnings("ignore::FutureWarning")
@pytest.mark.parametrize("cname,method", _cases())
def test_python_control_robust_test(robust_test, cname, method):
    getattr(getattr(robust_test, cname)(), method)()


@pytest.mark.parametrize("method", ["auto", "lmi"])
def test_hinfsyn_plant_algorithm_independent(method):
    """The algorithm-independent content of TestHinf::testHinfsyn, on both routes."""
    import control

    p = control.ss(-1, [[1, 1]], [[1], [1]], [[0, 1], [1, 0]])
    k, cl, gam, info = hinfsyn(p, 1, 1, method=method)
    assert info["verified"] and gam <= 1.05 * SynthesisOptions().gamma_atol
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    assert np.max(np.abs(cl(1j * np.array([0.0, 1.0, 10.0])))) <= gam
    # the 4th value reads as python-control's rcond 4-vector
    assert np.asarray(info).shape == (4,) and np.all(np.asarray(info) > 0)
    assert len(info) == 4 and info[0] == np.asarray(info)[0] and list(info) == list(np.asarray(info))


def test_rcond_indexes_like_python_control():
    """Code written for ``control.hinfsyn``'s rcond: a sequence of 4 reciprocal conditions."""
    import control

    p = control.ss(-1, [[1, 1]], [[1], [1]], [[0, 1], [1, 0]])
    *_, rcond = hinfsyn(p, 1, 1)
    assert len(rcond) == 4 and rcond[0] > 0 and rcond[-1] > 0 and len(rcond[1:3]) == 2
    a, b, c, d = rcond
    assert (a, b, c, d) == tuple(np.asarray(rcond))
    assert rcond["verified"] and rcond.verified and "step" in rcond and rcond.get("absent") is None
    assert set(rcond.to_dict()) == set(rcond.keys())

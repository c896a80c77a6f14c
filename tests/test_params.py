import dataclasses

import numpy as np
import pytest

from rrr3_gym import InvalidParameterError, RRR3Params


def test_defaults_are_the_papers_robot(paper_params):
    p = paper_params
    np.testing.assert_allclose(p.base, [[0, 0], [1, 0], [0.5, np.sqrt(3) / 2]])
    assert (p.l1, p.l2, p.l3) == (0.4, 0.6, 0.4)
    np.testing.assert_allclose(p.masses, [3, 3, 3, 1, 1, 1, 8])
    np.testing.assert_allclose(p.inertias, [0.04, 0.04, 0.04, 0.12, 0.12, 0.12, 0.0817])
    np.testing.assert_allclose(p.platform_angles, [np.pi / 6, 5 * np.pi / 6, -np.pi / 2])
    np.testing.assert_array_equal(p.gravity, [0, 0])
    np.testing.assert_array_equal(p.branch, [1, 1, 1])
    # Proximal inertia is the slender-rod value about the centre of mass (docs/model.md).
    assert p.inertias[0] == pytest.approx(p.masses[0] * p.l1**2 / 12)


def test_frozen_and_read_only(paper_params):
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_params.l1 = 1.0
    with pytest.raises(ValueError, match="read-only"):
        paper_params.masses[6] = 10.0


def test_replace_makes_variants(paper_params):
    heavy = paper_params.replace(masses=[3, 3, 3, 1, 1, 1, 12])
    assert heavy.masses[6] == 12 and paper_params.masses[6] == 8
    assert heavy != paper_params and RRR3Params() == paper_params
    assert hash(RRR3Params()) == hash(paper_params)
    assert dataclasses.replace(paper_params, l3=0.3).l3 == 0.3
    assert RRR3Params(**paper_params.to_dict()) == paper_params
    with pytest.raises(InvalidParameterError, match=r"unknown RRR3Params field\(s\) \['mass'\]"):
        paper_params.replace(mass=1.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"l1": -0.4}, "l1 must be a positive finite length"),
        ({"l2": 0.0}, "l2 must be a positive finite length"),
        ({"l3": float("nan")}, "l3 must be a positive finite length"),
        ({"l1": "long"}, "l1 must be a positive number"),
        ({"masses": [3, 3, 3, 1, 1, 1]}, r"masses must have shape \(7,\)"),
        ({"masses": [3, 3, 3, 1, 1, 1, -8]}, "masses must be positive"),
        ({"inertias": [0.04] * 6 + [0.0]}, "inertias must be positive"),
        ({"gravity": [0, np.inf]}, "gravity must be finite"),
        ({"branch": [1, 0, 1]}, "branch must hold"),
        ({"base": [[0, 0], [0, 0], [1, 1]]}, "motor centres must be distinct"),
        ({"platform_angles": [0, 1]}, r"platform_angles must have shape \(3,\)"),
    ],
)
def test_non_physical_parameters_are_rejected(kwargs, message):
    with pytest.raises(InvalidParameterError, match=message):
        RRR3Params(**kwargs)
    assert issubclass(InvalidParameterError, ValueError)

"""The recorded golden rollouts (tests/golden.py) replay to 1e-9: refactors change no rollout."""

import numpy as np
import pytest

from bfr_gym import case_study
from tests.golden import PATH, RUNS, case, rollout

#: Agreement required of every recorded float [same units as recorded].
TOLERANCE = 1e-9


@pytest.fixture(scope="module")
def golden():
    with np.load(PATH) as data:
        return dict(data)


def _assert_equal(name, recorded, replayed):
    keys = {key.split("/", 1)[1] for key in recorded if key.startswith(f"{name}/")}
    assert keys == set(replayed)
    for key in sorted(keys):
        expected, actual = recorded[f"{name}/{key}"], replayed[key]
        assert actual.shape == expected.shape, f"{name}/{key}: {actual.shape} != {expected.shape}"
        np.testing.assert_allclose(actual, expected, atol=TOLERANCE, rtol=0, err_msg=f"{name}/{key}", equal_nan=True)


@pytest.mark.parametrize("index", range(len(RUNS)), ids=[run[0] for run in RUNS])
def test_env_rollouts_replay(golden, index):
    _assert_equal(RUNS[index][0], golden, rollout(index))


@pytest.mark.parametrize("scenario", case_study.SCENARIOS)
def test_case_study_replays(golden, scenario):
    _assert_equal(f"case_{scenario}", golden, case(scenario))

"""The design directory: a design solved once is read back bit for bit, and a damaged entry is
solved again (the launcher fills it; the vehicles only read)."""

import numpy as np

from refswarm.agents.control.design import lqr_gain
from refswarm.agents.control.design_cache import DESIGNS_ENV
from refswarm.agents.control.observers.riccati import riccati_like

AR = np.array([[0.0, 1.0], [-4.0, -4.0]])
BR = np.array([[0.0], [4.0]])


def test_a_cached_design_is_the_solved_one_bit_for_bit(tmp_path, monkeypatch):
    P0, K0 = lqr_gain(AR, BR, np.eye(2), 0.1 * np.eye(1))  # solved here, no directory
    monkeypatch.setenv(DESIGNS_ENV, str(tmp_path))
    P1, K1 = lqr_gain(AR, BR, np.eye(2), 0.1 * np.eye(1))  # solved and stored
    [entry] = list(tmp_path.glob("care-*.npz"))
    P2, K2 = lqr_gain(AR, BR, np.eye(2), 0.1 * np.eye(1))  # read back
    for a, b in ((P0, P1), (P1, P2), (K0, K1), (K1, K2)):
        assert np.array_equal(a, b)
    P3, _ = lqr_gain(AR, BR, 2.0 * np.eye(2), 0.1 * np.eye(1))  # other inputs: other entry
    assert len(list(tmp_path.glob("care-*.npz"))) == 2 and not np.array_equal(P3, P2)
    entry.write_bytes(b"not a zip file")  # damaged: solved again, same bits
    P4, K4 = lqr_gain(AR, BR, np.eye(2), 0.1 * np.eye(1))
    assert np.array_equal(P4, P0) and np.array_equal(K4, K0)


def test_riccati_like_roots_are_cached_too(tmp_path, monkeypatch):
    ref = riccati_like(-4.0 * np.eye(2), np.eye(2), 3.0 * np.eye(2))
    monkeypatch.setenv(DESIGNS_ENV, str(tmp_path))
    riccati_like(-4.0 * np.eye(2), np.eye(2), 3.0 * np.eye(2))
    again = riccati_like(-4.0 * np.eye(2), np.eye(2), 3.0 * np.eye(2))
    assert len(list(tmp_path.glob("riccati-like-*.npz"))) == 1
    assert np.array_equal(again.p_min, ref.p_min) and np.array_equal(again.p_max, ref.p_max)

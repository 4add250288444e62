"""mapcore/traversability.py's labelling, which robots, central and the evaluator share."""
import numpy as np
import pytest


@pytest.mark.parametrize("seed", range(6))
def test_components8_partitions_as_scipy_does(seed):
    """OpenCV's labelling (what robots use, to leave scipy out of their processes) groups exactly the
    cells scipy.ndimage.label groups with 8-connectivity; only the label numbers may differ."""
    from scipy import ndimage

    from mapcore.traversability import components8

    mask = np.random.default_rng(seed).random((60 + seed, 45)) < 0.45 + 0.03 * seed
    ours = components8(mask)
    ref, n = ndimage.label(mask, structure=np.ones((3, 3), bool))
    assert ours.dtype == np.int32 and ((ours == 0) == ~mask).all()
    pairs = set(zip(ours[mask].tolist(), ref[mask].tolist()))
    assert len(pairs) == n == len({a for a, _ in pairs})  # a bijection between the two labellings


def test_components8_of_an_empty_mask():
    from mapcore.traversability import components8

    assert components8(np.zeros((0, 5), bool)).shape == (0, 5)
    assert not components8(np.zeros((4, 5), bool)).any()

"""scripts/curvature_of_means.py: a flat box's images read flat, their mean over start poses does not
(the blurred rim reads as curvature: why a decoder of mean images cannot show Fig. 9's claim)."""

import sys

import numpy as np

from conftest import REPO


def test_a_flat_box_reads_flat_and_its_pose_blurred_mean_reads_curved():
    sys.path.insert(0, str(REPO / "scripts"))
    from curvature_of_means import true_and_mean_image

    rng = np.random.default_rng(0)
    depth = np.full((12, 64, 64), 1.0)  # the table 1 m away
    for d in depth:  # a 20 x 20 px box top 5 cm above it, shifted by up to 3 px (the start-pose noise)
        r, c = 22 + rng.integers(-3, 4, size=2)
        d[r:r + 20, c:c + 20] = 0.95
    true, mean = true_and_mean_image(depth, 24.0, 12)
    assert true < 1e-6  # every image: one plane
    assert mean > 100 * max(true, 1e-6) and mean > 1e-3  # the mean image's rim is a ramp

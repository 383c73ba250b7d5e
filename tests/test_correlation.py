"""IC-GN subset correlation on synthetic speckle images with known motion."""

import cv2
import numpy as np
import scipy.ndimage as ndi

from facemodes.measure import correlation


def speckle(shape=(160, 160), seed=0):
    noise = np.random.default_rng(seed).standard_normal(shape).astype(np.float32)
    field = cv2.GaussianBlur(noise, (0, 0), 1.8)
    return 128 + 90 * np.tanh(1.5 * field / field.std())


def warped(image, mapping):
    """g(y) = f(mapping(y)): the image seen through a known inverse mapping."""
    ys, xs = np.mgrid[0 : image.shape[0], 0 : image.shape[1]].astype(float)
    mx, my = mapping(xs, ys)
    return ndi.map_coordinates(image, [my, mx], order=5, mode="mirror")


def forward(mapping, x0, y0):
    """Where the reference point (x0, y0) lands: solve mapping(y) = x0 by fixed-point iteration."""
    y = np.array([x0, y0], float)
    for _ in range(100):
        m = np.array(mapping(y[0], y[1]))
        y = y + (np.array([x0, y0]) - m)
    return y


def test_affine_motion_is_found_to_a_hundredth_of_a_pixel():
    f = speckle()
    A = np.array([[1.01, 0.004], [-0.006, 0.995]])
    t = np.array([2.37, -1.61])
    inverse = np.linalg.inv(A)
    mapping = lambda x, y: (inverse[0, 0] * (x - t[0]) + inverse[0, 1] * (y - t[1]),
                            inverse[1, 0] * (x - t[0]) + inverse[1, 1] * (y - t[1]))
    g = warped(f, mapping)
    centres = np.array([[60.0, 60.0], [80.0, 95.0], [100.0, 70.0]])
    m = correlation.icgn(f, g, centres, centres + np.rint(t), radius=12)
    truth = centres @ A.T + t
    assert m.converged.all() and m.zncc.min() > 0.99
    assert np.abs(m.position - truth).max() < 0.01


def test_second_order_removes_the_bias_of_a_curved_mapping():
    f = speckle(seed=1)
    # A quadratic motion, as a curved surface seen from two viewpoints gives.
    q = lambda x, y: (1.3 + 4e-4 * (x - 80) ** 2 + 2e-4 * (x - 80) * (y - 80),
                      -0.7 + 3e-4 * (y - 80) ** 2)
    mapping = lambda x, y: (x - q(x, y)[0], y - q(x, y)[1])
    g = warped(f, mapping)
    centres = np.array([[80.0, 80.0], [70.0, 90.0]])
    truth = np.array([forward(mapping, *c) for c in centres])
    affine = correlation.icgn(f, g, centres, centres + [1, -1], radius=15)
    second = correlation.icgn(f, g, centres, affine, radius=15, shape="quadratic")
    error_affine = np.abs(affine.position - truth).max()
    error_second = np.abs(second.position - truth).max()
    assert error_affine > 0.02  # the affine subset is biased by the curvature
    assert error_second < 0.25 * error_affine and error_second < 0.01, (error_affine, error_second)

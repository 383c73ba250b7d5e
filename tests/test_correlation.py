"""IC-GN subset correlation on synthetic speckle images with known motion."""

import cv2
import numpy as np
import pytest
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


def test_no_subsets_give_an_empty_match():
    """Nothing seeded (garbage images): an empty result, as the caller's masks expect, not numpy's reshape error."""
    image = np.random.default_rng(0).uniform(0, 255, (40, 40))
    for shape in ("affine", "quadratic"):
        m = correlation.icgn(image, image, np.zeros((0, 2)), np.zeros((0, 2)), radius=5, shape=shape)
        assert m.position.shape == (0, 2) and m.zncc.shape == (0,) and not m.converged.any()


def test_the_uncertainty_predicts_the_scatter_noise_gives():
    """Match.uncertainty against the truth: many subsets of a speckle shifted by a known amount, independent noise
    in both images; the predicted standard uncertainty and the actual scatter of the positions agree (to 30 %),
    and both grow as the noise does."""
    f = speckle((240, 240), seed=2)
    t = np.array([1.3, -0.4])
    g = warped(f, lambda x, y: (x - t[0], y - t[1]))
    ys, xs = np.mgrid[30:211:12, 30:211:12]
    centres = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
    rng = np.random.default_rng(3)
    spreads = []
    for sigma in (2.0, 8.0):
        a, b = (im + sigma * rng.standard_normal(im.shape) for im in (f, g))
        m = correlation.icgn(a, b, centres, centres + np.rint(t), radius=8, shape="quadratic")
        assert m.converged.all()
        scatter = np.sqrt(np.mean((m.position - centres - t) ** 2, axis=0))  # x, y
        predicted = np.sqrt(np.mean(m.uncertainty**2, axis=0))
        assert np.all(np.abs(predicted / scatter - 1) < 0.3), (predicted, scatter)
        spreads.append(predicted.mean())
    assert spreads[1] > 3 * spreads[0]


def test_weights_keep_a_subset_to_the_surface_it_shows():
    """A subset partly over a still background with its own texture, partly over a speckle moved by (1.3, -0.4) px:
    with every pixel counted the match is pulled toward standing still; with the background's pixels weighted
    out it finds the motion to two hundredths of a pixel, and a weight of one everywhere is the unweighted match."""
    moving, still = speckle(seed=4), speckle(seed=5)
    t = np.array([1.3, -0.4])
    shifted = warped(moving, lambda x, y: (x - t[0], y - t[1]))
    columns = np.arange(160)[None, :]
    f = np.where(columns < 84, moving, still)
    g = np.where(columns < 84, shifted, still)
    centres = np.array([[78.0, 50.0], [78.0, 90.0], [77.0, 120.0]])
    radius = 8
    x = centres[:, :1] + np.tile(np.arange(-radius, radius + 1), 2 * radius + 1)  # each subset pixel's column
    # The moving part, kept 3 px from its edge (where the two textures' edge and what the motion uncovers lie, as
    # validity.SKIN_MARGIN_PX keeps a subset off the face's outline): 11 of the subset's 17 columns.
    weights = (x < 81).astype(float)
    start = centres + np.rint(t)
    match = lambda w: correlation.icgn(f, g, centres, correlation.icgn(f, g, centres, start, radius=radius, weights=w),
                                       radius=radius, shape="quadratic", weights=w)
    plain, kept, ones = match(None), match(weights), match(np.ones_like(weights))
    assert np.abs(plain.position - centres - t).max() > 0.1
    assert kept.converged.all() and np.abs(kept.position - centres - t).max() < 0.02, kept.position - centres
    assert np.allclose(ones.position, plain.position, atol=1e-9) and np.allclose(ones.znssd, plain.znssd)


def test_the_live_readers_compiled_kernels_sample_as_scipy_does_at_the_edges_too():
    from facemodes.measure import compiled

    if not compiled.available():
        pytest.skip("numba is not installed (the live extra): the live reader samples with scipy")
    rng = np.random.default_rng(3)
    image = rng.uniform(0, 255, (60, 80))
    coefficients = correlation.spline(image)
    # Points inside, on the edges and past them (mirror, as correlation samples; constant 0, as rectify does).
    x, y = rng.uniform(-4, 84, 20_000), rng.uniform(-4, 64, 20_000)
    scipy_mirror = ndi.map_coordinates(coefficients, [y, x], order=3, mode="mirror", prefilter=False,
                                       output=np.float64)
    assert np.abs(compiled.sample(coefficients, x, y) - scipy_mirror).max() < 1e-9
    c64 = ndi.spline_filter(image, order=3, mode="mirror")
    scipy_constant = ndi.map_coordinates(c64, [y, x], order=3, mode="constant", cval=0.0, prefilter=False)
    assert np.array_equal(compiled.remap(c64, x, y), scipy_constant.astype(np.float32))


def test_a_jobs_thread_share_limits_the_compiled_kernels_and_leaves_their_results_as_they_were():
    from facemodes.measure import compiled

    if not compiled.available():
        pytest.skip("numba is not installed (the live extra)")
    import numba

    rng = np.random.default_rng(4)
    coefficients = correlation.spline(rng.uniform(0, 255, (60, 80)))
    x, y = rng.uniform(0, 80, 5_000), rng.uniform(0, 60, 5_000)
    everyone = compiled.sample(coefficients, x, y)
    before = numba.get_num_threads()
    try:
        compiled.limit_threads(1)
        assert numba.get_num_threads() == 1
        assert np.array_equal(compiled.sample(coefficients, x, y), everyone)
        compiled.limit_threads(10_000)  # more than there are: all there are
        assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
    finally:
        numba.set_num_threads(before)


@pytest.mark.parametrize("shape", ["affine", "quadratic"])
@pytest.mark.parametrize("truncated", [False, True])
def test_the_compiled_iterations_match_as_numpys_do(shape, truncated):
    """The live reader's fused IC-GN loop (measure.compiled.iterate) against numpy's steps: the same matches, to
    rounding, on subsets whole or truncated (weights); and the same state where the iterations run out."""
    from facemodes.measure import compiled

    if not compiled.available():
        pytest.skip("numba is not installed (the live extra): the live reader iterates with numpy")
    f = speckle(seed=4)
    q = lambda x, y: (1.7 + 3e-4 * (x - 80) ** 2, -0.9 + 2e-4 * (x - 80) * (y - 80))
    g = warped(f, lambda x, y: (x - q(x, y)[0], y - q(x, y)[1]))
    centres = np.array([[50.0, 50.0], [80.0, 80.0], [60.0, 100.0], [100.0, 55.0], [120.0, 120.0]])
    radius = 10
    weights = None
    if truncated:
        ex, ey = correlation.subset_pixels(radius)
        weights = np.ones((len(centres), len(ex)))
        weights[1] = ex < 4  # the subset's right part off the skin
    start = centres + [2, -1]
    if shape == "quadratic":
        start = correlation.icgn(f, g, centres, start, radius=radius, weights=weights, max_iterations=3)
    for iterations, all_converge in ((40, True), (2, False)):
        match = lambda **kw: correlation.icgn(f, g, centres, start, radius=radius, shape=shape, weights=weights,
                                              max_iterations=iterations, **kw)
        plain, fused = match(), match(sample=compiled.sample, iterate=compiled.iterate)
        assert plain.converged.all() == all_converge and np.array_equal(fused.converged, plain.converged)
        assert np.array_equal(fused.iterations, plain.iterations)
        assert np.abs(fused.position - plain.position).max() < 1e-9
        assert np.abs(fused.parameters - plain.parameters).max() < 1e-9
        assert np.abs(fused.znssd - plain.znssd).max() < 1e-12
        assert np.abs(fused.uncertainty - plain.uncertainty).max() < 1e-9


@pytest.mark.parametrize("truncated", [False, True])
def test_the_compiled_hessians_are_numpys_and_need_no_steepest_descent_images(truncated):
    """reference_terms with the compiled Hessians (as tracking computes them) against numpy's steps: the same
    zero-mean subsets, gradients and inverse Hessians to rounding, and no steepest-descent images kept."""
    from facemodes.measure import compiled

    if not compiled.available():
        pytest.skip("numba is not installed (the fast extra)")
    f = speckle(seed=5)
    coefficients = correlation.spline(f)
    centres = np.array([[50.0, 50.0], [80.0, 80.0], [60.0, 100.0], [100.0, 55.0]])
    radius = 10
    weights = None
    if truncated:
        ex, ey = correlation.subset_pixels(radius)
        weights = np.ones((len(centres), len(ex)))
        weights[1] = ex < 4
        weights[3] = (ex + ey) < 2
    for shape in ("affine", "quadratic"):
        plain = correlation.reference_terms(coefficients, centres, radius, shape, weights=weights)
        fused = correlation.reference_terms(coefficients, centres, radius, shape, weights=weights,
                                            hessians=compiled.hessians)
        assert fused.Jt is None and plain.Jt is not None
        assert np.array_equal(fused.f0, plain.f0) and np.array_equal(fused.gx, plain.gx)
        assert np.abs(fused.H_inv - plain.H_inv).max() < 1e-9 * np.abs(plain.H_inv).max()


def test_sparse_subsets_find_the_quadratic_motion_with_half_the_pixels():
    """sparse (the live reader's subsets): the checkerboard pixels of the same subsets, half of them, find a curved
    mapping's true motion to 0.025 px, against 0.015 px for the whole subsets; numpy's steps and the compiled
    kernel agree to rounding."""
    from facemodes.measure import compiled

    f = speckle(seed=6)
    q = lambda x, y: (1.6 + 3e-4 * (x - 80) ** 2 + 2e-4 * (x - 80) * (y - 80), -0.8 + 2e-4 * (y - 80) ** 2)
    mapping = lambda x, y: (x - q(x, y)[0], y - q(x, y)[1])
    g = warped(f, mapping)
    centres = np.array([[60.0, 60.0], [80.0, 80.0], [100.0, 95.0], [70.0, 105.0]])
    truth = np.array([forward(mapping, *c) for c in centres])
    assert len(correlation.subset_pixels(8, sparse=True)[0]) == 145 and len(correlation.subset_pixels(8)[0]) == 289
    errors = {}
    for sparse in (False, True):
        affine = correlation.icgn(f, g, centres, centres + [2, -1], radius=8, sparse=sparse)
        m = correlation.icgn(f, g, centres, affine, radius=8, shape="quadratic", sparse=sparse)
        assert m.converged.all() and m.zncc.min() > 0.99
        errors[sparse] = np.abs(m.position - truth).max()
        if sparse and compiled.available():
            fused = correlation.icgn(f, g, centres, affine, radius=8, shape="quadratic", sparse=sparse,
                                     sample=compiled.sample, iterate=compiled.iterate)
            assert np.abs(fused.position - m.position).max() < 1e-9
    assert errors[True] < 0.025 and errors[False] < 0.015, errors

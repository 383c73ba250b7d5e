"""The phantom's expression fields: smooth, bounded, still at the border, varying from take to take."""

import numpy as np
import pytest

from facemodes.capture import expressions, face
from facemodes.io.mesh import border_vertices


@pytest.fixture(scope="module")
def mesh():
    return face.face_mesh(2000, face.actor_shape(2))


@pytest.mark.parametrize("name", expressions.EXPRESSIONS)
def test_fields_are_bounded_and_still_at_the_clamped_border(mesh, name):
    v, f = mesh
    d = expressions.displacement(v, name, face.actor_shape(2), actor_seed=2)
    magnitude = np.linalg.norm(d, axis=1)
    assert 2.0 < magnitude.max() <= 12.0
    assert np.abs(d[border_vertices(f)]).max() < 1e-9


def test_takes_vary_around_the_actors_expression_and_are_deterministic(mesh):
    v, _ = mesh
    shape = face.actor_shape(2)
    nominal = expressions.displacement(v, "smile", shape, actor_seed=2)
    takes = [expressions.displacement(v, "smile", shape, actor_seed=2, take=t) for t in range(5)]
    assert np.array_equal(takes[0], expressions.displacement(v, "smile", shape, actor_seed=2, take=0))
    spread = [np.linalg.norm(t - nominal) / np.linalg.norm(nominal) for t in takes]
    assert all(0.01 < s < 0.4 for s in spread), spread
    other_actor = expressions.displacement(v, "smile", shape, actor_seed=3)
    assert np.linalg.norm(other_actor - nominal) / np.linalg.norm(nominal) > 0.02


def test_expressions_differ_from_each_other(mesh):
    v, _ = mesh
    fields = [expressions.displacement(v, e).ravel() for e in expressions.EXPRESSIONS]
    for i in range(len(fields)):
        for j in range(i):
            cos = fields[i] @ fields[j] / np.linalg.norm(fields[i]) / np.linalg.norm(fields[j])
            assert abs(cos) < 0.8


def test_unknown_expression_is_named():
    with pytest.raises(ValueError, match="frown"):
        expressions.displacement(np.zeros((3, 3)), "frown")

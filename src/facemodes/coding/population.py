"""Coding a population: every actor's takes in one basis (the template's, facemodes.surface.population), so that a
coordinate means the same for everyone. What only a population can say:

- how much of an expression is the person: per expression, the spread of the actors' own means (between actors)
  against the spread of each actor's takes about its own mean (within), summed over the coordinates; the person's
  share is between / (between + within);
- a new person's expressions read from what the others taught: leave one actor out, each of its takes recognised
  from the other actors' takes (classify_pooled).

Take names are ACTOR/EXPRESSION/TAKE (facemodes.io.displacements.take_actor, take_expression)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..io.displacements import take_actor, take_expression


@dataclass
class Spread:
    expressions: list[str]
    actors: np.ndarray  # (e,) how many actors made each expression
    takes: np.ndarray  # (e,) takes of it in all
    between: np.ndarray  # (e,) variance of the actors' means about the population's mean, summed over coordinates
    within: np.ndarray  # (e,) mean over actors of their takes' variance about their own mean, summed likewise

    @property
    def person_share(self) -> np.ndarray:
        """The share of an expression's spread that is who makes it, not which take: between / (between + within)."""
        total = self.between + self.within
        return np.divide(self.between, total, out=np.full(len(total), np.nan), where=total > 0)


def actors_and_expressions(takes) -> tuple[list[str], list[str]]:
    """Per take, its actor and its expression; refused when a take does not name its actor (ACTOR/EXPRESSION/TAKE)."""
    actors = [take_actor(t) for t in takes]
    if None in actors:
        bad = takes[actors.index(None)]
        raise ValueError(f"take {bad!r} names no actor: a population's takes are ACTOR/EXPRESSION/TAKE "
                         f"(facemodes carry names them so)")
    return actors, [take_expression(t) for t in takes]


def spread(coordinates, takes) -> Spread:
    """Between- and within-actor spread of every expression's coordinates (see the module's docstring)."""
    coordinates = np.asarray(coordinates, float)
    actors, expressions = actors_and_expressions(takes)
    actors, expressions = np.array(actors), np.array(expressions)
    names = list(dict.fromkeys(expressions))
    n_actors, n_takes, between, within = [], [], [], []
    for name in names:
        rows = expressions == name
        who = list(dict.fromkeys(actors[rows]))
        means = np.array([coordinates[rows & (actors == a)].mean(axis=0) for a in who])
        inner = [coordinates[rows & (actors == a)] for a in who]
        n_actors.append(len(who))
        n_takes.append(int(rows.sum()))
        between.append(float(((means - means.mean(axis=0)) ** 2).sum(axis=1).mean()) if len(who) > 1 else 0.0)
        spreads = [((c - c.mean(axis=0)) ** 2).sum(axis=1).sum() / (len(c) - 1) for c in inner if len(c) > 1]
        within.append(float(np.mean(spreads)) if spreads else 0.0)
    return Spread(names, np.array(n_actors), np.array(n_takes), np.array(between), np.array(within))


# Across people the first coordinates carry the expression and the later ones mostly the person and the take:
# recognition reads the first RECOGNITION_COORDINATES, with the expressions' pooled covariance shrunk by
# RECOGNITION_SHRINKAGE toward its mean variance (bench/population.py prints the leave-one-actor-out accuracy).
RECOGNITION_COORDINATES = 12
RECOGNITION_SHRINKAGE = 0.1


def classify_pooled(coordinates, expressions, queries, shrinkage: float = RECOGNITION_SHRINKAGE) -> np.ndarray:
    """The expression of each query (rows of `queries`) by the smallest Mahalanobis distance to the expressions'
    means of `coordinates` (labelled `expressions`), in their pooled within-expression covariance (full: across
    people the coordinates of one expression move together), shrunk toward its mean variance."""
    coordinates, queries = np.asarray(coordinates, float), np.asarray(queries, float)
    labels = np.asarray(expressions)
    names = list(dict.fromkeys(expressions))
    means = np.array([coordinates[labels == e].mean(axis=0) for e in names])
    residual = coordinates - means[[names.index(e) for e in labels]]
    cov = residual.T @ residual / max(len(residual) - len(names), 1)
    cov = (1 - shrinkage) * cov + shrinkage * np.trace(cov) / len(cov) * np.eye(len(cov))
    inverse = np.linalg.pinv(cov)
    d2 = np.stack([np.einsum("ij,jk,ik->i", queries - m, inverse, queries - m) for m in means], axis=1)
    return np.array(names)[np.argmin(d2, axis=1)]


def leave_one_actor_out(coordinates, takes, n_coordinates: int = RECOGNITION_COORDINATES
                        ) -> tuple[float, np.ndarray, list[str], dict[str, float]]:
    """Each actor's takes recognised from the other actors' (classify_pooled on the first `n_coordinates`):
    (accuracy, confusion (true x predicted), expression order, accuracy per held-out actor). An expression no
    other actor made cannot be recognised, and counts as wrong."""
    coordinates = np.asarray(coordinates, float)[:, :n_coordinates]
    actors, expressions = actors_and_expressions(takes)
    actors, expressions = np.array(actors), np.array(expressions)
    names = list(dict.fromkeys(expressions))
    confusion = np.zeros((len(names), len(names)), int)
    per_actor = {}
    for a in dict.fromkeys(actors):
        held = actors == a
        predicted = classify_pooled(coordinates[~held], list(expressions[~held]), coordinates[held])
        for true, guess in zip(expressions[held], predicted):
            confusion[names.index(true), names.index(guess)] += 1
        per_actor[str(a)] = float(np.mean(predicted == expressions[held]))
    return float(np.trace(confusion) / confusion.sum()), confusion, names, per_actor


def population_recognition_file(coordinates_path, table, spread_table):
    """`facemodes recognize-population` and the workflow's population_recognition rule: leave-one-actor-out
    recognition of a population's coordinates file, its confusion matrix as CSV (`table`), and every expression's
    between- and within-actor spread (`spread_table`, CSV). Refused with fewer than two actors. Returns
    (accuracy, confusion, expression order, accuracy per actor, Spread)."""
    from ..io.coordinates import read_coordinates
    from ..io.csv import POPULATION_RECOGNITION_COMMENT, SPREAD_COLUMNS, write_table

    p, takes = read_coordinates(coordinates_path)
    actors, _ = actors_and_expressions(takes)
    if len(set(actors)) < 2:
        raise ValueError(f"{coordinates_path}: leave-one-actor-out recognition needs two actors or more; its takes "
                         f"are all {actors[0]}'s")
    accuracy, confusion, order, per_actor = leave_one_actor_out(p.coordinates, takes)
    s = spread(p.coordinates, takes)
    write_table(table, ["true", *order], [[t, *row] for t, row in zip(order, confusion.tolist())],
                comment=f"{POPULATION_RECOGNITION_COMMENT} {accuracy:.4f}; per held-out actor " + ", ".join(
                    f"{a} {v:.3f}" for a, v in per_actor.items()))
    write_table(spread_table, SPREAD_COLUMNS,
                [[e, int(a), int(n), repr(b), repr(w), repr(float(ps))] for e, a, n, b, w, ps in
                 zip(s.expressions, s.actors, s.takes, s.between, s.within, s.person_share)],
                comment="spread of each expression's coordinates, summed over the coordinates: between actors "
                        "(their means) and within (their takes); person_share = between / (between + within)")
    return accuracy, confusion, order, per_actor, s

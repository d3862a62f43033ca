"""Metrics: collisions are checked after every plant step on the pairs that
could touch; no contact between two law periods escapes that screen."""

from __future__ import annotations

import numpy as np

from picc.sim import plant
from picc.sim.cars import CATALOGUE
from picc.sim.metrics import Metrics


def test_near_pairs_contain_every_pair_that_touches_within_the_period() -> None:
    rng = np.random.default_rng(3)
    touched = 0
    for _ in range(200):
        n = 8
        cars = [CATALOGUE[c] for c in rng.choice(["prius", "x5", "czero"], n)]
        P = plant.PlantParams.of(cars)
        front = np.array([c.front_m for c in cars])
        rear = np.array([c.rear_overhang_m for c in cars])
        width = np.array([c.width_m for c in cars])
        a_max = np.maximum(P.accel_max, P.brake_max)
        # a straight road (s = x, d = y), cars bunched in two lanes, closing fast
        x = np.sort(rng.uniform(0.0, 40.0, n))
        y = rng.choice([0.0, 3.5], n) + rng.uniform(-1.0, 1.0, n)
        X = plant.initial_state(x, y, rng.uniform(5.0, 35.0, n), rng.uniform(-0.1, 0.1, n))
        X[plant.A] = rng.uniform(-8.0, 3.0, n)
        a_t, d_t, _ = plant.saturate(rng.uniform(-12, 5, n), rng.uniform(-0.6, 0.6, n), P)
        m = Metrics(n, 2.0)
        pi, pj = m.near_pairs(X[plant.X_], X[plant.Y_], X[plant.V], front, rear, width, a_max,
                              0.05)
        screened = {(min(a, b), max(a, b)) for a, b in zip(pi.tolist(), pj.tolist())}
        ai, aj = np.triu_indices(n, 1)
        _, hits = plant.Integrator(P).advance(X, np.vstack([d_t, a_t]), 0.01, 5, (ai, aj),
                                              (front, rear, width))
        before = plant.Integrator(P).advance(X, np.vstack([d_t, a_t]), 0.01, 0, (ai, aj),
                                             (front, rear, width))[1]
        assert before.shape == (0, len(ai))
        for p in np.flatnonzero(hits.any(axis=0)):
            touched += 1
            assert (int(ai[p]), int(aj[p])) in screened
    assert touched > 20                          # the random fleets did collide


def test_contacts_count_each_new_contact_once_at_its_plant_step() -> None:
    m = Metrics(3, 2.0)
    pi, pj = np.array([0, 1]), np.array([1, 2])
    hits = np.array([[False, False], [True, False], [True, True], [False, True]])
    m.contacts(0.01, 0.01, pi, pj, hits)
    assert [(round(t, 6), a, b) for t, a, b in m.collisions] == [(0.02, 0, 1), (0.03, 1, 2)]
    m.contacts(0.05, 0.01, pi, pj, np.array([[True, True]]))     # (1, 2) still touching
    assert [(a, b) for _, a, b in m.collisions] == [(0, 1), (1, 2), (0, 1)]


def test_near_pairs_lists_every_near_pair_however_many_there_are() -> None:
    """More near pairs than the kernel's first guess of 4 n + 16 (a pile-up:
    every pair near): none is lost, each once, as the brute-force test says."""
    rng = np.random.default_rng(9)
    for n, spread in ((40, 8.0), (40, 200.0), (3, 1.0), (1, 0.0)):
        cars = [CATALOGUE["prius"]] * n
        P = plant.PlantParams.of(cars)
        front = np.array([c.front_m for c in cars])
        rear = np.array([c.rear_overhang_m for c in cars])
        width = np.array([c.width_m for c in cars])
        a_max = np.maximum(P.accel_max, P.brake_max)
        s = rng.uniform(0.0, spread, n)
        d = rng.uniform(-0.5, 0.5, n)
        v = rng.uniform(0.0, 3.0, n)
        pi, pj = Metrics(n, 2.0).near_pairs(s, d, v, front, rear, width, a_max, 0.05)
        got = [(min(a, b), max(a, b)) for a, b in zip(pi.tolist(), pj.tolist())]
        want = set()
        for i in range(n):
            for j in range(n):
                if s[j] < s[i] or (s[j] == s[i] and j <= i):
                    continue
                a2 = a_max[i] + a_max[j]
                lon = abs(v[j] - v[i]) * 0.05 + 0.5 * a2 * 0.05 ** 2
                lat = (v[i] + v[j] + a2 * 0.05) * 0.05
                if (s[j] - rear[j]) - (s[i] + front[i]) < 1.0 + lon and \
                        abs(d[j] - d[i]) < 0.5 * (width[i] + width[j]) + 0.5 + lat:
                    want.add((min(i, j), max(i, j)))
        assert len(got) == len(set(got)) and set(got) == want
        if n == 40 and spread == 8.0:
            assert len(got) > 4 * n + 16             # the kernel had to be asked again

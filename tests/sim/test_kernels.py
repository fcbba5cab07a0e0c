"""The compiled sensing kernels agree with the numpy reference geometry."""

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from sim import kernels
from sim.geometry import (
    TAU,
    Sector,
    cast_rays,
    point_segment_distance,
    points_in_sector,
    ray_fan_angles,
    segments_hit_edges,
    wrap_angle,
)

coord = st.floats(-8, 8, allow_nan=False).filter(lambda x: x == 0 or abs(x) > 1e-6)
point = st.tuples(coord, coord)
walls = st.lists(st.tuples(point, point), min_size=0, max_size=15)


def split(a, b):
    return (
        np.ascontiguousarray(a[:, 0]),
        np.ascontiguousarray(a[:, 1]),
        np.ascontiguousarray(b[:, 0]),
        np.ascontiguousarray(b[:, 1]),
    )


def as_edges(ws):
    a = np.array([w[0] for w in ws], dtype=float).reshape(-1, 2)
    b = np.array([w[1] for w in ws], dtype=float).reshape(-1, 2)
    return a, b


@given(
    origin=point,
    ws=walls,
    heading=st.floats(-4, 4),
    opening=st.floats(0.1, TAU),
    n=st.integers(1, 120),
    max_range=st.floats(0.5, 10),
)
@settings(max_examples=300)
def test_depth_scan_matches_cast_rays(origin, ws, heading, opening, n, max_range):
    a, b = as_edges(ws)
    o = np.array(origin)
    if len(a):
        assume(point_segment_distance(o[None], a, b).min() > 1e-4)
    angles = ray_fan_angles(heading, opening, n)
    step = (TAU / n if opening >= TAU else opening / (n - 1)) if n > 1 else 0.0
    out = np.empty(n)
    kernels.depth_scan(o[0], o[1], angles, step, max_range, *split(a, b), out)
    expected = cast_rays(o, angles, a, b, max_range)
    assert np.allclose(out, expected, rtol=0, atol=1e-9)


@given(origin=point, ws=walls, targets=st.lists(point, min_size=1, max_size=25), heading=st.floats(-4, 4))
@settings(max_examples=300)
def test_sense_targets_matches_sector_and_line_of_sight(origin, ws, targets, heading):
    a, b = as_edges(ws)
    o = np.array(origin)
    t = np.array(targets)
    r_p, z_p, r_i, z_i = 5.0, math.radians(90), 1.5, math.radians(60)
    n = len(t)
    in_p, in_i = np.zeros(n, bool), np.zeros(n, bool)
    rng_m, bearing = np.zeros(n), np.zeros(n)
    count = kernels.sense_targets(
        o[0],
        o[1],
        heading,
        r_p,
        z_p / 2,
        r_i,
        z_i / 2,
        np.ascontiguousarray(t[:, 0]),
        np.ascontiguousarray(t[:, 1]),
        *split(a, b),
        in_p,
        in_i,
        rng_m,
        bearing,
    )
    sector_p = points_in_sector(Sector(o[0], o[1], heading, r_p, z_p), t)
    sector_i = points_in_sector(Sector(o[0], o[1], heading, r_i, z_i), t)
    clear = ~segments_hit_edges(np.repeat(o[None], n, 0), t, a, b).any(axis=1) if len(a) else np.ones(n, bool)
    # Ignore targets within rounding distance of a sector boundary.
    d = t - o
    dist = np.hypot(d[:, 0], d[:, 1])
    off = np.abs((np.arctan2(d[:, 1], d[:, 0]) - heading + math.pi) % TAU - math.pi)
    firm = (
        (np.abs(dist - r_p) > 1e-9)
        & (np.abs(dist - r_i) > 1e-9)
        & (np.abs(off - z_p / 2) > 1e-9)
        & (np.abs(off - z_i / 2) > 1e-9)
    )
    assert np.array_equal(in_p[firm], (sector_p & clear)[firm])
    assert np.array_equal(in_i[firm], (sector_i & clear)[firm])
    assert count == int(in_p.sum())
    seen = in_p | in_i
    assert np.allclose(rng_m[seen], dist[seen])
    assert np.allclose(np.cos(bearing[seen]), np.cos(np.arctan2(d[seen, 1], d[seen, 0]) - heading))


@given(origin=point, ws=walls.filter(bool), cutoff=st.floats(0.1, 20))
def test_nearest_edge_distance(origin, ws, cutoff):
    a, b = as_edges(ws)
    o = np.array(origin)
    got = kernels.nearest_edge_distance(o[0], o[1], cutoff, *split(a, b))
    expected = min(point_segment_distance(o[None], a, b).min(), cutoff)
    assert math.isclose(got, expected, rel_tol=0, abs_tol=1e-9)


def test_the_compiled_wrap_is_geometrys_to_the_bit():
    rng = np.random.default_rng(0)
    values = np.concatenate(
        [
            rng.uniform(-20.0, 20.0, 2000),
            [0.0, -0.0, math.pi, -math.pi, TAU, -TAU, 3 * math.pi, -math.pi - 1e-16, math.pi - 1e-16, 1e-300],
        ]
    )
    for a in values:
        assert kernels.wrap_angle_jit(float(a)) == wrap_angle(float(a))
        assert math.copysign(1.0, kernels.wrap_angle_jit(float(a))) == math.copysign(
            1.0, wrap_angle(float(a))
        )

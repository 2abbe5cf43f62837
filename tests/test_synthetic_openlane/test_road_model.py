# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Analytic road model: centreline integration, height field, terrain and the inverse map."""
import numpy as np
import pytest

from projects.HSDF_Lane.synthetic_openlane import RoadModel, RoadProfile

STEP = 0.5


def _profile(length=400.0,
             curvature=0.0,
             grade=0.0,
             bank=0.0,
             crown=0.0,
             corridor=(8.0, -8.0),
             **kwargs):
    size = int(length / STEP) + 1
    full = np.full(size, 1.0)
    return RoadProfile(s_start=0.0,
                       step=STEP,
                       curvature=np.asarray(curvature) * full,
                       grade=np.asarray(grade) * full,
                       unevenness=0.0 * full,
                       bank=np.asarray(bank) * full,
                       crown=crown,
                       corridor_left=corridor[0] * full,
                       corridor_right=corridor[1] * full,
                       **kwargs)


def test_constant_curvature_is_a_circle():
    road = RoadModel(_profile(curvature=1.0 / 200.0))
    x, y, tx, ty, kappa = road.centreline(np.array([100.0]))
    # Left turn of radius 200 m from the origin heading +x: centre (0, 200), 0.5 rad after 100 m.
    np.testing.assert_allclose([x[0], y[0]], [200 * np.sin(0.5), 200 * (1 - np.cos(0.5))],
                               atol=1e-3)
    np.testing.assert_allclose([tx[0], ty[0]], [np.cos(0.5), np.sin(0.5)], atol=1e-9)
    assert kappa[0] == pytest.approx(0.005)
    left = road.road_to_world(np.array([100.0]), np.array([50.0]))[0]
    assert np.hypot(left[0], left[1] - 200.0) == pytest.approx(150.0, abs=1e-3)


def test_surface_height_formula():
    road = RoadModel(_profile(grade=0.05, bank=0.02, crown=-0.002, start_z=2.0))
    # z = 2 + 0.05 * 40 + 0.02 * 3 - 0.002 * 3 ** 2
    assert road.surface_height(np.array([40.0]), np.array([3.0]))[0] == pytest.approx(4.042)
    assert road.surface_height(np.array([40.0]), np.array([-3.0]))[0] == pytest.approx(3.922)


def test_terrain_rises_only_outside_the_corridor():
    road = RoadModel(_profile(corridor=(6.0, -6.0), side_slope_left=0.2, side_rise_limit=6.0))
    heights = road.surface_height(np.full(4, 50.0), np.array([0.0, 5.9, 7.0, 11.0]))
    # 1 m outside: ramp 1**2 / (2 * 2) = 0.25 -> 6 tanh(0.05 / 6); 5 m outside: ramp 5 - 1 = 4.
    np.testing.assert_allclose(heights, [0.0, 0.0, 6 * np.tanh(0.05 / 6), 6 * np.tanh(0.8 / 6)],
                               atol=1e-12)
    assert road.in_corridor(np.array([50.0, 50.0, 50.0]), np.array([5.9, 6.1, -6.1])).tolist() == \
        [True, False, False]


def test_vertical_curve_integrates_to_a_parabola():
    size = int(400 / STEP) + 1
    s = STEP * np.arange(size)
    profile = _profile()
    profile.grade = np.interp(s, [0.0, 100.0, 140.0, 400.0], [0.0, 0.0, 0.08, 0.08])
    road = RoadModel(profile)
    heights = road.surface_height(np.array([90.0, 120.0, 140.0, 200.0]), np.zeros(4))
    # 0.08 * (s - 100)**2 / (2 * 40) on the curve, then 1.6 m + 8 % grade.
    np.testing.assert_allclose(heights, [0.0, 0.4, 1.6, 6.4], atol=1e-9)


def test_world_to_road_inverts_road_to_world_on_an_s_bend():
    size = int(600 / STEP) + 1
    s = STEP * np.arange(size)
    profile = _profile(length=600.0)
    profile.curvature = np.interp(s, [0, 100, 130, 250, 280, 400, 430, 600],
                                  [0, 0, 1 / 150, 1 / 150, -1 / 120, -1 / 120, 0, 0])
    road = RoadModel(profile)
    rng = np.random.default_rng(0)
    stations, offsets = rng.uniform(20, 560, 500), rng.uniform(-15, 15, 500)
    points = road.road_to_world(stations, offsets)
    found_s, found_d = road.locate(points[:, 0], points[:, 1], 0.0, 600.0)
    np.testing.assert_allclose(found_s, stations, atol=1e-6)
    np.testing.assert_allclose(found_d, offsets, atol=1e-6)


def test_profile_validation():
    profile = _profile()
    profile.grade = profile.grade[:-1]
    with pytest.raises(ValueError, match='RoadProfile tables'):
        RoadModel(profile)

# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""OpenLane annotations of rendered synthetic frames: round trip, uv, visibility, paint."""
from dataclasses import replace

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.camera_frames import (openlane_ground2cam,
                                                             openlane_lane_to_ground,
                                                             project_to_image)
from projects.HSDF_Lane.synthetic_openlane import (RoadModel, SyntheticSceneConfig,
                                                   render_frame, sample_segment)
from projects.HSDF_Lane.synthetic_openlane.lane_layout import CATEGORY_PAINT

OPENLANE_CATEGORIES = set(range(1, 13)) | {20, 21}


def controlled_scene(grade_knots=None, weather='day', seed=0, image_size=(960, 640)):
    """A sampled segment made straight, with a chosen grade profile and no camber, unevenness,
    body motion, lateral wander, merges or cast shadows."""
    config = SyntheticSceneConfig(merge_split_probability=0.0)
    scene = sample_segment(seed, 'training', 0, config, image_size, weather=weather)
    road = scene.road
    s = road.s_start + road.step * np.arange(road.size)
    knots = np.asarray(grade_knots if grade_knots is not None else [(s[0], 0.0), (s[-1], 0.0)])
    zero = np.zeros_like(s)
    profile = replace(road.profile,
                      curvature=zero,
                      grade=np.interp(s, knots[:, 0], knots[:, 1]),
                      unevenness=zero,
                      bank=zero,
                      crown=0.0)
    drive = dict(scene.drive, wander_amplitude=0.0, body_pitch=0.0, body_roll=0.0)
    return replace(scene,
                   road=RoadModel(profile),
                   drive=drive,
                   weather=replace(scene.weather, sun_shadows=0.0),
                   assets={})


def _sampled_frames():
    config = SyntheticSceneConfig(tight_curve_probability=1.0, merge_split_probability=1.0)
    for index in range(3):
        scene = sample_segment(5, 'validation', index, config, (960, 640))
        yield render_frame(scene, 4)


@pytest.fixture(scope='module')
def sampled_frames():
    return list(_sampled_frames())


def test_json_round_trip_and_uv(sampled_frames):
    for frame in sampled_frames:
        annotation = frame.annotation
        extrinsic, intrinsic = annotation['extrinsic'], annotation['intrinsic']
        assert len(annotation['lane_lines']) == len(frame.lanes) >= 3
        for lane_json, lane in zip(annotation['lane_lines'], frame.lanes):
            ground = openlane_lane_to_ground(lane_json['xyz'], extrinsic)
            assert np.abs(ground - lane.ground).max() < 1e-3
            visible = np.asarray(lane_json['visibility']) > 0.5
            uv, _ = project_to_image(ground[visible], intrinsic, openlane_ground2cam(extrinsic))
            assert np.asarray(lane_json['uv']).shape == (2, visible.sum())
            np.testing.assert_allclose(np.asarray(lane_json['uv']).T, uv, atol=0.02)


def test_json_fields_follow_openlane(sampled_frames):
    for frame in sampled_frames:
        annotation = frame.annotation
        assert list(annotation) == ['extrinsic', 'intrinsic', 'pose', 'lane_lines', 'file_path']
        assert annotation['file_path'] == f'validation/{frame.scene.name}/{frame.timestamp}.jpg'
        assert frame.scene.name.startswith('segment-') and frame.scene.name.endswith(
            '_with_camera_labels') and len(frame.timestamp) == 18
        assert np.asarray(annotation['extrinsic']).shape == (4, 4)
        assert np.asarray(annotation['pose']).shape == (4, 4)
        intrinsic = np.asarray(annotation['intrinsic'])
        # fx = fy about 1.07 x width as OpenLane's 2055 px for 1920 px; principal point central.
        assert 0.97 * 1.072 * 960 <= intrinsic[0, 0] == intrinsic[1, 1] <= 1.03 * 1.072 * 960
        assert abs(intrinsic[0, 2] - 480) < 15 and abs(intrinsic[1, 2] - 320) < 10
        attributes = [lane['attribute'] for lane in annotation['lane_lines'] if lane['attribute']]
        assert sorted(attributes) == sorted(set(attributes)) and set(attributes) <= {1, 2, 3, 4}
        assert {2, 3} & set(attributes)
        for lane in annotation['lane_lines']:
            assert lane['category'] in OPENLANE_CATEGORIES
            assert set(lane['visibility']) <= {0.0, 1.0}
            if lane['category'] in (20, 21):
                assert lane['attribute'] == 0
            ground = openlane_lane_to_ground(lane['xyz'], annotation['extrinsic'])
            spacing = np.linalg.norm(np.diff(ground, axis=0), axis=1)
            assert 0.5 <= spacing.min() and spacing.max() <= 1.0


def test_track_ids_are_stable_within_a_segment():
    scene = sample_segment(2, 'training', 1, SyntheticSceneConfig(), (480, 320))
    first, last = render_frame(scene, 0), render_frame(scene, 9)
    ids_first = {lane.line.track_id: lane.line.category for lane in first.lanes}
    ids_last = {lane.line.track_id: lane.line.category for lane in last.lanes}
    shared = set(ids_first) & set(ids_last)
    assert len(shared) >= 3 and all(ids_first[i] == ids_last[i] for i in shared)
    poses = [np.asarray(frame.annotation['pose']) for frame in (first, last)]
    travelled = np.linalg.norm(poses[1][:3, 3] - poses[0][:3, 3])
    expected = scene.drive['speed'] * 9 * scene.config.frame_interval
    assert travelled == pytest.approx(expected, rel=0.05)


def _paint_contrast(frame, max_depth):
    """(marking - nearby asphalt) contrast at the centres of visibly painted stripes."""
    scene, geom, image = frame.scene, frame.geom, frame.image.astype(np.float64)
    contrasts = []
    for lane in frame.lanes:
        line = lane.line
        if line.is_curb:
            continue
        depth = np.asarray(project_to_image(lane.ground, geom.intrinsic, geom.ground2cam)[1])
        usable = (lane.visibility > 0) & (depth > 6.0) & (depth < max_depth)
        stations = lane.stations[usable]
        centre = scene.road.sample(line.offset, stations)
        toward_road = np.where(centre > scene.layout.ego_lane_centre[0], -0.6, 0.6)
        for stripe_offset, dashed in line.stripes():
            phase = np.mod(stations - line.dash_phase, line.dash_period)
            keep = (phase > 0.3) & (phase < line.dash_length - 0.3) if dashed else \
                np.ones(len(stations), bool)
            s = stations[keep]
            if len(s) == 0:
                continue
            pixels = []
            stripe = centre[keep] + stripe_offset
            for lateral in (stripe, stripe + toward_road[keep]):
                ground = geom.map_to_ground(scene.road.road_to_world(s, lateral))
                uv, _ = project_to_image(ground, geom.intrinsic, geom.ground2cam)
                u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
                pixels.append(image[np.clip(v, 0, image.shape[0] - 1),
                                    np.clip(u, 0, image.shape[1] - 1)])
            paint, road = pixels
            if CATEGORY_PAINT[line.category][3] == 'white':
                contrasts.append(paint.min(axis=1) - road.max(axis=1))
            else:
                contrasts.append(paint[:, 2] - paint[:, 0])
    return np.concatenate(contrasts)


@pytest.mark.parametrize('weather,max_depth,minimum', [('day', 40.0, 40.0), ('night', 40.0, 25.0),
                                                       ('fog', 30.0, 12.0)])
def test_visible_painted_points_are_marking_coloured(weather, max_depth, minimum):
    frame = render_frame(controlled_scene(weather=weather, seed=1), 0)
    contrast = _paint_contrast(frame, max_depth)
    assert len(contrast) >= 60
    assert np.mean(contrast > minimum) >= 0.95


def test_painted_points_on_a_sampled_curvy_road(sampled_frames):
    for frame in sampled_frames:
        if frame.scene.weather.kind != 'day':
            continue
        scene = replace(frame.scene,
                        weather=replace(frame.scene.weather, sun_shadows=0.0),
                        assets={})
        contrast = _paint_contrast(render_frame(scene, 4), 35.0)
        assert len(contrast) >= 30 and np.mean(contrast > 30.0) >= 0.9


def _brute_force_occluded(scene, geom, stations, offsets):
    """Dense ray-march with an exact foot-point search at every sample."""
    road = scene.road
    points = road.road_to_world(stations, offsets)
    camera = geom.camera_position
    t = np.linspace(0.01, 0.99, 400)[None, :, None]
    samples = camera + t * (points[:, None, :] - camera)
    s, d = road.locate(samples[..., 0].ravel(), samples[..., 1].ravel(), geom.station - 20,
                       geom.station + 200, 1.0)
    surface = road.surface_height(s, d).reshape(samples.shape[:2])
    return (samples[..., 2] < surface - 0.01).any(axis=1)


def test_points_behind_a_crest_are_invisible_and_not_drawn():
    # Flat, then up 6 %, then a crest down to -8 % (top at s = 48.6 m, 1.16 m high).
    scene = controlled_scene([(-80, 0.0), (20, 0.0), (30, 0.06), (40, 0.06), (60, -0.08),
                              (2000, -0.08)])
    frame = render_frame(scene, 0)
    geom, buffers = frame.geom, frame.buffers
    width, height = scene.image_size
    checked = hidden_checked = 0
    for lane in frame.lanes:
        if abs(lane.line.offset[0] - geom.lateral) > 6.0:
            continue
        uv, depth = project_to_image(lane.ground, geom.intrinsic, geom.ground2cam)
        in_view = ((depth > 0.1) & (uv[:, 0] >= 0) & (uv[:, 0] <= width - 1) & (uv[:, 1] >= 0) &
                   (uv[:, 1] <= height - 1) & (lane.ground[:, 1] <= scene.weather.visible_range))
        distance = lane.stations - geom.station
        assert lane.visibility[in_view & (distance > 5) & (distance < 45)].all()
        behind = in_view & (distance > 62) & (distance < 110)
        assert behind.sum() > 20 and not lane.visibility[behind].any()
        # The image shows the near side of the crest at those pixels, never the hidden paint.
        rows = np.round(uv[behind, 1]).astype(int) - buffers.top
        cols = np.round(uv[behind, 0]).astype(int)
        assert (buffers.depth[rows, cols] < 0.8 * depth[behind]).all()
        assert (buffers.station[rows, cols] < lane.stations[behind] - 5.0).all()
        hidden_checked += behind.sum()
        sample = np.flatnonzero(in_view)[::3]
        occluded = _brute_force_occluded(scene, geom, lane.stations[sample],
                                         np.full(len(sample), lane.line.offset[0]))
        assert np.mean(occluded == (lane.visibility[sample] == 0)) >= 0.97
        checked += len(sample)
    assert checked > 100 and hidden_checked > 60

# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""SyntheticSceneConfig: overrides from strings/JSON, validation, and that the ranges are used."""
import importlib.util
import json
import os.path as osp

import numpy as np
import pytest

from projects.HSDF_Lane.synthetic_openlane import SyntheticSceneConfig, sample_segment
from projects.HSDF_Lane.synthetic_openlane.scene_config import (apply_overrides,
                                                                config_from_overrides,
                                                                parse_override)
from projects.HSDF_Lane.synthetic_openlane.render_assets import segment_assets
REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
_SPEC = importlib.util.spec_from_file_location(
    'create_synthetic_openlane', osp.join(REPO_ROOT, 'tools', 'create_synthetic_openlane.py'))
cli = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(cli)
SMALL = (128, 96)


def test_parse_override_reads_python_literals():
    assert parse_override('speed_range=(10, 30)') == ('speed_range', (10, 30))
    assert parse_override('weather_probabilities.fog = 0.3') == ('weather_probabilities.fog', 0.3)
    with pytest.raises(ValueError, match='key=value'):
        parse_override('speed_range')


def test_overrides_coerce_types_and_reach_into_dicts():
    config = config_from_overrides([
        'speed_range=[10, 30]', 'weather_ranges.night.ambient=(0.02,0.06)',
        'separator_categories.1=0.5', 'frames_per_segment=2'
    ])
    assert config.speed_range == (10.0, 30.0) and isinstance(config.speed_range[0], float)
    assert config.weather_ranges['night']['ambient'] == (0.02, 0.06)
    assert config.weather_ranges['night']['visible_range'] == (60.0, 90.0)
    assert config.separator_categories[1] == 0.5 and config.separator_categories[2] == 0.06
    assert config.frames_per_segment == 2
    assert SyntheticSceneConfig().weather_ranges['night']['ambient'] == (0.05, 0.12)


@pytest.mark.parametrize('override, message', [
    ('speeed_range=(1,2)', 'no field "speeed_range" \\(did you mean speed_range'),
    ('speed_range=(30,10)', 'speed_range must be a \\(low, high\\) pair'),
    ('lane_count_range=(2,3.5)', 'lane_count_range: expected a int'),
    ('curb_probability=1.5', 'curb_probability must be in \\[0, 1\\]'),
    ('weather_ranges.night.foo=(1,2)', 'not a parameter of that weather'),
    ('separator_categories={1: -1.0}', 'separator_categories must map choices'),
    ('hill_harmonic_range=(3,3)', 'hill_harmonic_range must be .* 1 <= low < high'),
    ('repair_patch_spacing=0.0', 'repair_patch_spacing must be > 0'),
    ("sensor_noise={'day': 2.0}", "sensor_noise must give every weather kind .*missing: \\['dusk'"),
    ('tree_radius_range=(4,1)', 'tree_radius_range must be a \\(low, high\\) pair'),
])
def test_bad_overrides_name_the_field(override, message):
    with pytest.raises(ValueError, match=message):
        config_from_overrides([override])


def test_json_keys_become_category_ids():
    config = apply_overrides(SyntheticSceneConfig(), dict(centre_line_categories={'8': 1.0}))
    assert config.centre_line_categories == {8: 1.0}


def test_curve_ranges_reach_the_road():
    """Every curve of a road drawn with one tight radius has curvature exactly 1/110 m."""
    config = config_from_overrides(['tight_curve_probability=1.0', 'tight_radius_range=(110,110)'])
    for segment in range(3):
        scene = sample_segment(0, 'training', segment, config, SMALL)
        curvature = np.abs(scene.road.profile.curvature)
        assert curvature.max() == pytest.approx(1 / 110.0)
        assert np.all(curvature <= 1 / 110.0 + 1e-12)


def test_lane_and_weather_ranges_reach_the_scene():
    config = config_from_overrides([
        'lane_count_range=(4,4)', 'divided_road_probability=1.0', 'merge_split_probability=0.0',
        'edge_line_probability=0.0', 'curb_probability=0.0', "weather_probabilities={'night': 1.0}",
        'weather_ranges.night.ambient=(0.07,0.07)'
    ])
    scene = sample_segment(1, 'validation', 0, config, SMALL)
    assert len(scene.layout.lines) == 3  # 4 lanes, no edge lines, no curbs: 3 separators
    assert scene.weather.kind == 'night' and scene.weather.ambient == 0.07


def test_cli_applies_config_file_then_set(tmp_path, capsys):
    config_file = tmp_path / 'harder.json'
    overrides = dict(speed_range=[10, 30], weather_probabilities=dict(fog=1))
    config_file.write_text(json.dumps(overrides))
    cli.main(['--show-config', '--scene-config', str(config_file), '--set', 'speed_range=(12,20)',
              '--frames-per-segment', '3'])
    shown = json.loads(capsys.readouterr().out)
    assert shown['speed_range'] == [12.0, 20.0] and shown['weather_probabilities'] == dict(fog=1.0)
    assert shown['frames_per_segment'] == 3


def test_cli_generates_with_overrides(tmp_path):
    out = str(tmp_path / 'data')
    cli.main(['--out-dir', out, '--num-train', '0', '--num-val', '2', '--image-size', '96', '64',
              '--set', "weather_probabilities={'night': 1.0}"])
    with open(osp.join(out, 'lane3d_1000', 'test', '1000_night.txt')) as handle:
        night = handle.read().splitlines()
    with open(osp.join(out, 'lane3d_1000', 'test', 'validation.txt')) as handle:
        assert handle.read().splitlines() == night and len(night) == 2


def _assets(*overrides):
    """The render assets of one sunny segment with ``overrides`` (render_assets.py)."""
    config = config_from_overrides(["weather_probabilities={'day': 1.0}", *overrides])
    return segment_assets(sample_segment(2, 'training', 1, config, SMALL))


def test_texture_ranges_reach_the_render_assets():
    default = _assets()
    assert default['coarse'][..., 1].min() < 0.9  # cast shadows of trees and poles
    unshaded = _assets('tree_density_range=(0,0)', 'pole_density_range=(0,0)')
    assert np.all(unshaded['coarse'][..., 1] == 1.0)
    # twice the sensor sigma: the same draws, twice the noise (scaling by 2 is exact)
    louder = _assets('sensor_noise.day=4.0')
    np.testing.assert_array_equal(louder['noise'], 2 * default['noise'])
    assert default['noise'].std() == pytest.approx(2.0, rel=0.05)
    flat = _assets('hill_weight_range=(1,1)', 'hill_count=1', 'hill_harmonic_range=(5,6)',
                   'treeline_amplitude_range=(0,0)')
    spectrum = np.abs(np.fft.rfft(flat['hills']))
    assert np.argmax(spectrum[1:]) + 1 == 5  # one skyline component, 5 cycles per circle

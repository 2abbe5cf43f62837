# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Training-set style mixtures: the ``widened`` style stretches the documented ranges, the
``varied`` mixture draws segment i from its style i mod 2, a mixed training split leaves the
validation split byte-identical to the default set's, and the CLI's ``--train-style``."""
import glob
import os.path as osp
import sys

import pytest

from projects.HSDF_Lane.synthetic_openlane import (STYLE_MIXTURES, SyntheticSceneConfig,
                                                   generate_synthetic_openlane,
                                                   recorded_styles, style_config,
                                                   style_mixture)
from projects.HSDF_Lane.synthetic_openlane.styles import SAMPLER_GRADE_LIMIT

sys.path.insert(0, osp.dirname(osp.abspath(__file__)))
from test_styles import _tool  # noqa: E402  (the generator CLI in a subprocess)

SIZE = (96, 64)


def _files(root, folder):
    paths = sorted(glob.glob(osp.join(root, folder, '**', '*.*'), recursive=True))
    return {osp.relpath(p, root): open(p, 'rb').read() for p in paths}


def test_widened_style_spans_the_default_ranges():
    default, widened = SyntheticSceneConfig(), style_config('widened')
    for name in ('camera_height_range', 'camera_pitch_range', 'camera_roll_range',
                 'asphalt_range', 'concrete_range', 'texture_strength_range',
                 'patch_strength_range', 'shoulder_range', 'curb_width_range', 'sidewalk_range',
                 'verge_range', 'verge_brightness_range', 'side_slope_range',
                 'tree_density_range', 'pole_density_range', 'tyre_track_albedo_range'):
        low, high = getattr(widened, name)
        assert low <= getattr(default, name)[0] and getattr(default, name)[1] <= high, name
    focal = [widened.focal_to_width * j for j in widened.focal_jitter_range]
    assert focal[0] < 0.75  # much wider views than the default's 1.04-1.10 x width
    assert focal[1] == pytest.approx(1.072 * 1.03, abs=1e-3)  # up to its longest lens
    assert widened.max_grade == pytest.approx(SAMPLER_GRADE_LIMIT)
    assert widened.edge_line_probability < default.edge_line_probability
    assert widened.curb_probability < default.curb_probability
    assert widened.frames_per_segment == default.frames_per_segment
    assert widened.weather_ranges == default.weather_ranges  # lighting: measured not to matter


def test_style_mixture():
    assert STYLE_MIXTURES['varied'] == ('default', 'widened')
    assert style_mixture('varied') == [SyntheticSceneConfig(), style_config('widened')]
    assert style_mixture('shifted') == [style_config('shifted')]
    with pytest.raises(ValueError, match="unknown scene style or mixture 'mixed'"):
        style_mixture('mixed')


def test_mixed_training_split_draws_segments_in_turn(tmp_path):
    one = dict(frames_per_segment=1)
    default = SyntheticSceneConfig(**one)
    widened = style_config('widened', SyntheticSceneConfig(**one))
    roots = {name: str(tmp_path / name) for name in ('default', 'widened', 'mixed')}
    for name, config in (('default', default), ('widened', widened)):
        generate_synthetic_openlane(roots[name], 3, 2, image_size=SIZE, progress=False,
                                    scene_config=config)
    generate_synthetic_openlane(roots['mixed'], 3, 2, image_size=SIZE, progress=False,
                                scene_config=[default, widened], val_scene_config=default)
    train = {name: _files(root, 'lane3d_1000/training') for name, root in roots.items()}
    segments = sorted({path.split('/')[2] for path in train['mixed']})
    assert len(segments) == 3
    for index, segment in enumerate(segments):
        source = train['default' if index % 2 == 0 else 'widened']
        mixed = {p: v for p, v in train['mixed'].items() if p.split('/')[2] == segment}
        assert mixed and mixed == {p: source[p] for p in mixed}, segment
    assert train['mixed'] != train['default']
    for folder in ('lane3d_1000/validation', 'images/validation', 'heightmap_validation',
                   'lane3d_1000/test'):
        assert _files(roots['mixed'], folder) == _files(roots['default'], folder), folder


def test_mixture_arguments_are_checked(tmp_path):
    mixed = [SyntheticSceneConfig(frames_per_segment=1), SyntheticSceneConfig()]
    with pytest.raises(ValueError, match='same frames_per_segment, got \\[1, 5\\]'):
        generate_synthetic_openlane(str(tmp_path), 1, 0, image_size=SIZE, progress=False,
                                    scene_config=mixed)
    with pytest.raises(TypeError, match='val_scene_config must be a SyntheticSceneConfig'):
        generate_synthetic_openlane(str(tmp_path), 1, 0, image_size=SIZE, progress=False,
                                    val_scene_config=[])


def test_cli_train_style(tmp_path):
    refused = _tool('--out-dir', str(tmp_path), '--num-train', '1', '--train-style', 'mixed')
    assert refused.returncode == 2
    assert "--train-style: unknown scene style or mixture 'mixed'" in refused.stderr
    made = _tool('--out-dir', str(tmp_path / 'cli'), '--num-train', '2', '--num-val', '1',
                 '--train-style', 'varied', '--frames-per-segment', '1', '--image-size', '96',
                 '64')
    assert made.returncode == 0, made.stderr[-2000:]
    api = str(tmp_path / 'api')
    one = SyntheticSceneConfig(frames_per_segment=1)
    generate_synthetic_openlane(api, 2, 1, image_size=SIZE, progress=False,
                                scene_config=style_mixture('varied', one), val_scene_config=one)
    for folder in ('lane3d_1000', 'images', 'heightmap_training'):
        assert _files(str(tmp_path / 'cli'), folder) == _files(api, folder), folder
    assert recorded_styles(str(tmp_path / 'cli')) == dict(training='varied', validation='default')
    shifted = _tool('--out-dir', str(tmp_path / 'cli'), '--num-val', '1', '--style', 'shifted',
                    '--split-name', 'extra', '--frames-per-segment', '1', '--image-size', '96',
                    '64')
    assert shifted.returncode == 0, shifted.stderr[-2000:]
    assert recorded_styles(str(tmp_path / 'cli')) == dict(training='varied', validation='default',
                                                          extra='shifted')
    assert recorded_styles(str(tmp_path)) == {}  # no set, no record


def test_val_seed_split_redraws_the_validation_drives(tmp_path):
    root = str(tmp_path)
    one = SyntheticSceneConfig(frames_per_segment=1)
    generate_synthetic_openlane(root, 0, 2, image_size=SIZE, progress=False, scene_config=one)
    generate_synthetic_openlane(root, 0, 2, image_size=SIZE, progress=False, scene_config=one,
                                val_split='same_drives', val_seed_split='validation')
    generate_synthetic_openlane(root, 0, 2, image_size=SIZE, progress=False, scene_config=one,
                                val_split='own_drives')
    files = {split: {path.split('/', 2)[2]: data
                     for path, data in _files(root, f'images/{split}').items()}
             for split in ('validation', 'same_drives', 'own_drives')}
    assert len(files['validation']) == 2
    assert files['same_drives'] == files['validation']  # same segments, names, pixels
    assert set(files['own_drives']).isdisjoint(files['validation'])
    with pytest.raises(ValueError, match='split must be'):
        generate_synthetic_openlane(root, 0, 1, image_size=SIZE, progress=False,
                                    val_split='other', val_seed_split='Bad-Name')

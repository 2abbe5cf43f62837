# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""docs/real_data.md, command by command, on stand-ins of the real folders (CPU).

The page's ``bash`` blocks are read from the file and run in order from a scratch checkout
(``tools``, ``projects`` and ``configs/_base_`` linked from the repository) with ``$OPENLANE``
and ``$DOWNLOADS`` pointing at stand-ins:

* ``$OPENLANE``: a small synthetic OpenLane-format set (images, ``lane3d_1000``, the scenario
  lists; its height maps packed into ``$DOWNLOADS/openlane_heightmap.tar``);
* ``$DOWNLOADS``: ``Apollo_Sim_3D_Lane_Release.zip`` (48 frames in folders 00-11 and their
  ``laneline_label.json``), ``apollo_heightmap.tar`` (``map/``), the Gen-LaneNet repository's
  ``data_splits/`` and an official-layout ``hsdflane.pth`` rebuilt from the recipe of
  ``tests/data/official_model``.

The download lines (``huggingface-cli``, ``git clone``) are checked against the expected text
and not run (their stand-ins are in place). Shell lines run as written in ``bash``; every
``python tools/`` line runs its script in this process (``runpy``, the command's ``sys.argv``,
working directory and environment; the imports are paid once, not per command) as written plus
small-run options (one training iteration on one frame, loaders in
process, ``epoch_24.pth`` / ``epoch_100.pth`` read as ``epoch_1.pth``, the ``*_official`` test
on one frame), and the paper configs the page names are those configs with the small model of
the CPU demo swapped in (grid 1 m, input 192 x 288; the ``*_official`` config is the real one,
merged into one file). The ``--lanes-only`` test runs while the height maps are moved away.
Checked on the way: the info files are written and used, ``tools/test.py`` reports lane and
height metrics, ``--lanes-only`` the same lane metrics and no height metric, ``tools/test.py
--format-only`` + ``tools/eval_apollo.py`` give ``tools/test.py``'s Apollo-Sim numbers, the
authors' splits are written, and the converted checkpoint is tested with the BEV-LaneDet
protocol (no category accuracy).
"""
import glob
import json
import os
import os.path as osp
import re
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest
import torch
from mmengine.config import Config

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / 'tests' / 'test_datasets'))
from in_process_tool import run_in_process  # noqa: E402
from lane_fixture_writer import apollo_record, write_apollo_frame  # noqa: E402
from official_model_fixture import (official_training_checkpoint,  # noqa: E402
                                    rebuild_official_state_dict)

from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane  # noqa: E402

PAGE = REPO_ROOT / 'docs' / 'real_data.md'
DEMO = REPO_ROOT / 'configs' / 'hsdf_lane' / 'hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'
DOWNLOADS = {
    'huggingface-cli download boo0828/HSDF-Lane_heightmap openlane_heightmap.tar --repo-type '
    'dataset --local-dir $DOWNLOADS',
    'huggingface-cli download boo0828/HSDF-Lane_heightmap apollo_heightmap.tar --repo-type '
    'dataset --local-dir $DOWNLOADS',
    'git clone https://github.com/yuliangguo/3D_Lane_Synthetic_Dataset '
    '$DOWNLOADS/3D_Lane_Synthetic_Dataset',
    'huggingface-cli download boo0828/HSDF-Lane hsdflane.pth --local-dir $DOWNLOADS',
    'huggingface-cli download boo0828/HSDF-Lane hsdflane_apollo_standard.pth --local-dir '
    '$DOWNLOADS',
}
SMALL_RUN = {
    'train.py': ['train_cfg.max_epochs=1', 'train_dataloader.batch_size=1',
                 'train_dataloader.num_workers=0', 'train_dataloader.dataset.indices=1'],
    'test.py': ['test_dataloader.batch_size=1', 'test_dataloader.num_workers=0'],
}


def page_lines():
    """The command lines of the page's bash blocks, in order (comments dropped)."""
    blocks = re.findall(r'```bash\n(.*?)```', PAGE.read_text(), flags=re.S)
    lines = [line.split('  #')[0].strip() for block in blocks for line in block.splitlines()]
    return [line for line in lines if line and not line.startswith('#')]


def small_model_config(config: Path, out: Path) -> None:
    """``config`` with the CPU demo's model, grid and sizes (height maps block-averaged from
    the files' 0.5 m grid), written to ``out``; lanes are kept down to any score."""
    cfg, demo = Config.fromfile(str(config)), Config.fromfile(str(DEMO))
    cfg.model = demo.model
    cfg.model.post_processor.seg_threshold = -100.0  # an untrained model still yields lanes
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        for step in cfg[loader].dataset.pipeline:
            if step.type == 'LoadLaneHeightMap':
                step.file_bev_grid, step.bev_grid = step.bev_grid, demo.bev_grid
            elif step.type == 'GenerateBEVLaneTargets':
                step.bev_grid = demo.bev_grid
            elif step.type == 'LaneResize':
                step.size = demo.input_size
            elif step.type == 'GenerateImageLaneTargets':
                step.output_size = demo.image_target_size
    for evaluator in ('val_evaluator', 'test_evaluator'):
        for metric in cfg[evaluator]:
            if metric.type == 'HeightMapMetric':
                metric.bev_grid = demo.bev_grid
    cfg.dump(str(out))


def make_checkout(tmp: Path, lines) -> Path:
    checkout = tmp / 'checkout'
    (checkout / 'configs' / 'hsdf_lane').mkdir(parents=True)
    for name in ('tools', 'projects'):
        (checkout / name).symlink_to(REPO_ROOT / name)
    (checkout / 'configs' / '_base_').symlink_to(REPO_ROOT / 'configs' / '_base_')
    names = {name for line in lines for name in re.findall(r'configs/hsdf_lane/(\S+\.py)', line)}
    for name in names:
        target = checkout / 'configs' / 'hsdf_lane' / name
        if name.endswith('_official.py'):  # merged: its base is the page's other config
            Config.fromfile(str(REPO_ROOT / 'configs' / 'hsdf_lane' / name)).dump(str(target))
        else:
            small_model_config(REPO_ROOT / 'configs' / 'hsdf_lane' / name, target)
    return checkout


def make_stand_ins(tmp: Path):
    openlane, downloads = tmp / 'OpenLane', tmp / 'downloads'
    generate_synthetic_openlane(str(openlane), 2, 2, seed=3, image_size=(320, 224),
                                progress=False)
    lists = openlane / 'lane3d_1000' / 'test'
    shutil.copy(lists / 'validation.txt', lists / '1000_intersection.txt')  # every frame
    downloads.mkdir()
    with tarfile.open(downloads / 'openlane_heightmap.tar', 'w') as tar:
        for split in ('training', 'validation'):
            tar.add(openlane / f'heightmap_{split}', arcname=f'heightmap_{split}')
            shutil.rmtree(openlane / f'heightmap_{split}')
    # Apollo-Sim: 4 frames in each folder 00-11; the zip holds images and the label file only.
    staging = tmp / 'apollo_staging'
    raw_files = [f'images/{folder:02d}/{index:07d}.jpg' for folder in range(12)
                 for index in range(4)]
    records = [apollo_record(raw) for raw in raw_files]
    for raw in raw_files:
        write_apollo_frame(str(staging), raw)
    with open(staging / 'laneline_label.json', 'w') as handle:
        handle.writelines(json.dumps(record) + '\n' for record in records)
    with zipfile.ZipFile(downloads / 'Apollo_Sim_3D_Lane_Release.zip', 'w') as archive:
        for path in sorted(staging.rglob('*')):
            if path.is_file() and not path.relative_to(staging).parts[0] == 'map':
                archive.write(path, osp.join('Apollo_Sim_3D_Lane_Release',
                                             path.relative_to(staging)))
    with tarfile.open(downloads / 'apollo_heightmap.tar', 'w') as tar:
        tar.add(staging / 'map', arcname='map')
    splits = downloads / '3D_Lane_Synthetic_Dataset' / 'data_splits'
    for split in ('standard', 'rare_subset', 'illus_chg'):
        (splits / split).mkdir(parents=True)
        for subset, chosen in (('train', records[:8]), ('test', records[40:44])):
            with open(splits / split / f'{subset}.json', 'w') as handle:
                handle.writelines(json.dumps(record) + '\n' for record in chosen)
    released = official_training_checkpoint(rebuild_official_state_dict('base'))
    torch.save(released, downloads / 'hsdflane.pth')
    torch.save(released, downloads / 'hsdflane_apollo_standard.pth')  # the same network
    return openlane, downloads


def new_metrics(work_dir: Path, before: set) -> dict:
    """The metrics record of the test run that wrote a new ``<ts>/<ts>.json`` in ``work_dir``."""
    files = set(glob.glob(str(work_dir / '*' / '*.json'))) - before
    assert len(files) == 1, files
    with open(files.pop()) as handle:
        records = [json.loads(line) for line in handle if line.strip()]
    return records[-1]


@pytest.mark.slow
def test_real_data_page_runs_as_written(tmp_path, capfd):
    lines = page_lines()
    assert {line.split('=')[0] for line in lines if re.match(r'^[A-Z]+=', line)} == {
        'OPENLANE', 'DOWNLOADS'}
    lines = [line for line in lines if not re.match(r'^[A-Z]+=', line)]
    checkout = make_checkout(tmp_path, lines)
    openlane, downloads = make_stand_ins(tmp_path)
    env = dict(os.environ, OPENLANE=str(openlane), DOWNLOADS=str(downloads),
               PYTHONPATH=str(checkout), OMP_NUM_THREADS='1', CUDA_VISIBLE_DEVICES='',
               TORCH_HOME=str(tmp_path / 'torch_home'),
               PATH=f'{osp.dirname(sys.executable)}:{os.environ["PATH"]}')  # `python`: this one
    outputs, metrics = {}, {}
    for line in lines:
        if line.startswith(('huggingface-cli', 'git clone')):
            assert line in DOWNLOADS, line
            continue
        command = line
        tool = re.match(r'python tools/(?:\S+/)?(\S+\.py)', line)
        work_dir = None
        if tool and tool.group(1) in SMALL_RUN:
            command = re.sub(r'epoch_(24|100)\.pth', 'epoch_1.pth', command)
            extra = ' '.join(SMALL_RUN[tool.group(1)] +
                             (['test_dataloader.dataset.indices=1'] if '_official' in line else []))
            command += f' {extra}' if '--cfg-options' in command else f' --cfg-options {extra}'
            stem = re.search(r'configs/hsdf_lane/(\S+)\.py', line).group(1)
            work_dir = checkout / 'work_dirs' / stem
        if '--lanes-only' in line:  # no height map may be read: move them away
            for split in ('training', 'validation'):
                os.rename(openlane / f'heightmap_{split}', tmp_path / f'moved_{split}')
        before = set(glob.glob(str(work_dir / '*' / '*.json'))) if work_dir else set()
        if tool:
            output, _ = run_in_process(command, capfd, checkout, env)
        else:
            done = subprocess.run(['bash', '-c', f'set -euo pipefail; {command}'], cwd=checkout,
                                  env=env, capture_output=True, text=True, timeout=1200)
            assert done.returncode == 0, (line, done.stdout[-3000:], done.stderr[-3000:])
            output = done.stdout + done.stderr
        if '--lanes-only' in line:
            for split in ('training', 'validation'):
                os.rename(tmp_path / f'moved_{split}', openlane / f'heightmap_{split}')
        outputs[line] = output
        if tool and tool.group(1) == 'test.py' and '--format-only' not in line:
            metrics[line] = new_metrics(work_dir, before)
    by_text = lambda *words: [key for key in outputs if all(w in key for w in words)]  # noqa

    # info files: written, and what the configs started from
    data = checkout / 'data'
    for name in ('openlane/openlane_lane3d_1000_infos_validation.pkl',
                 'apollo/apollo_standard_infos_train.pkl',
                 'apollo/apollo_authors_splits_illus_chg_infos_test.pkl'):
        assert (data / name).is_file(), name
    for line in by_text('tools/train.py'):
        assert 'ann_file=auto: using the info file' in outputs[line], line
    with open(data / 'apollo' / 'authors_splits' / 'standard' / 'test.json') as handle:
        assert sum(1 for _ in handle) == 8  # floor(0.2 * 48 / 8) * 8

    # OpenLane: lane metrics on the whole set and the lists, height metrics; --lanes-only
    full = metrics[by_text('openlane-1000.py', 'tools/test.py')[0]]
    assert {'openlane/F1', 'openlane/intersection/F1', 'height_map/MAE'} <= set(full)
    lanes_only = metrics[by_text('openlane-1000.py', '--lanes-only')[0]]
    assert 'openlane/F1' in lanes_only and not any('height_map' in key for key in lanes_only)
    # (integer counts are logged as null in the JSON log: the float metrics are compared)
    lane_keys = [key for key in full if key.startswith('openlane/') and full[key] is not None]
    assert lane_keys and all(lanes_only[key] == pytest.approx(full[key], nan_ok=True)
                             for key in lane_keys)  # the height maps do not change the lanes

    # Apollo-Sim: --format-only + eval_apollo.py give the numbers of test.py
    scored = metrics[by_text('apollo-standard.py', 'tools/test.py')[0]]
    with open(checkout / 'work_dirs' / 'apollo_standard_pred' / 'metrics.json') as handle:
        cli = json.load(handle)
    assert cli['frames'] == 4 and cli['gt_count'] > 0 and cli['pred_count'] > 0
    for key in ('AP', 'F1', 'recall', 'precision', 'prob_threshold', 'x_error_close',
                'x_error_far', 'z_error_close', 'z_error_far'):
        value = float('nan') if cli[key] is None else cli[key]  # the CLI writes NaN as null
        assert value == pytest.approx(scored[f'apollo/{key}'], rel=1e-6, nan_ok=True), key

    # the released checkpoints: converted, tested with their official configs (OpenLane with the
    # BEV-LaneDet protocol, which has no category accuracy; Apollo-Sim on the authors' splits)
    official = metrics[by_text('openlane-1000_official.py', 'tools/test.py')[0]]
    assert 'openlane/F1' in official and 'openlane/category_accuracy' not in official
    apollo = metrics[by_text('apollo-standard_official.py', 'tools/test.py')[0]]
    assert 'apollo/F1' in apollo and 'apollo/AP' in apollo
    assert 'authors_splits' in outputs[by_text('apollo-standard_official.py', 'tools/test.py')[0]]
    for name in ('hsdf-lane_r50_official.pth', 'hsdf-lane_r50_apollo-standard_official.pth'):
        assert (checkout / 'checkpoints' / name).is_file()

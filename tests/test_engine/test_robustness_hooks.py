# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Numeric guard, skipped-frame report, atomic checkpoints and the resume fallback (CPU Runner).

A two-term linear regression (``loss_fit`` + ``loss_reg``) is trained with AdamW; a NaN is
injected into ``loss_reg`` at chosen iterations.
"""
import glob
import json
import os.path as osp
import time

import pytest
import torch
from mmengine.fileio import LocalBackend
from mmengine.model import BaseModel
from mmengine.runner import Runner
from mmengine.runner import checkpoint as mm_checkpoint
from mmengine.structures import BaseDataElement
from torch.utils.data import Dataset

from projects.HSDF_Lane.hsdf_lane.engine import LaneNumericGuardHook, checkpoint_files
from projects.HSDF_Lane.hsdf_lane.engine.checkpoint_files import (checkpoint_problem,
                                                                 find_resumable_checkpoint,
                                                                 remove_stale_temp_files)


class TwoTermRegression(BaseModel):
    """y = w x + b with an MSE term and a weight-decay-like term; NaN in loss_reg on request."""

    def __init__(self, nan_at_calls=()):
        super().__init__()
        self.linear = torch.nn.Linear(2, 1)
        torch.nn.init.constant_(self.linear.weight, 0.5)
        torch.nn.init.constant_(self.linear.bias, 0.0)
        self.register_buffer('calls', torch.zeros(()))
        self.nan_at_calls = set(nan_at_calls)

    def forward(self, inputs, data_samples=None, mode='tensor'):
        pred = self.linear(torch.stack(inputs))
        if mode != 'loss':
            return pred
        self.calls += 1
        targets = torch.stack([s.target for s in data_samples])
        loss_reg = 1e-3 * self.linear.weight.pow(2).sum()
        if int(self.calls) in self.nan_at_calls:
            loss_reg = loss_reg * float('nan')
        return dict(loss_fit=((pred - targets)**2).mean(), loss_reg=loss_reg)


class FramesData(Dataset):
    """8 samples of y = 2 x0 - x1 + 0.5 named ``frame_<i>.jpg``; some list skipped frames."""

    def __init__(self, skipped_at=()):
        gen = torch.Generator().manual_seed(0)
        self.x = torch.randn(8, 2, generator=gen)
        self.y = 2 * self.x[:, :1] - self.x[:, 1:] + 0.5
        self.skipped_at = set(skipped_at)

    def __len__(self):
        return len(self.x)

    def __getitem__(self, index):
        meta = dict(file_path=f'frame_{index}.jpg')
        if index in self.skipped_at:
            meta['skipped_frames'] = [f'broken_{index}.jpg']
        return dict(inputs=self.x[index],
                    data_samples=BaseDataElement(metainfo=meta, target=self.y[index]))


def build_runner(work_dir, max_epochs=2, nan_at_calls=(), guard=None, skipped_at=(), **kwargs):
    custom_hooks = [dict(type='LaneSkippedFramesHook')]
    if guard is not None:
        custom_hooks.append(dict(type='LaneNumericGuardHook', **guard))
    return Runner(
        model=TwoTermRegression(nan_at_calls),
        work_dir=str(work_dir),
        train_dataloader=dict(dataset=FramesData(skipped_at),
                              sampler=dict(type='DefaultSampler', shuffle=False),
                              batch_size=2, num_workers=0),
        optim_wrapper=dict(optimizer=dict(type='AdamW', lr=0.05, weight_decay=0.01)),
        train_cfg=dict(by_epoch=True, max_epochs=max_epochs),
        default_hooks=dict(checkpoint=dict(type='LaneCheckpointHook', interval=1),
                           logger=dict(type='LoggerHook', interval=1)),
        custom_hooks=custom_hooks,
        default_scope='mmdet3d',
        experiment_name=f'{osp.basename(str(work_dir))}_{time.time_ns()}',  # own logger
        **kwargs)


def _weight(runner):
    return runner.model.linear.weight.detach().clone()


def _adam_steps(runner):
    states = runner.optim_wrapper.optimizer.state.values()
    return {int(state['step']) for state in states}


def test_nan_loss_stops_before_the_step_naming_term_and_files(tmp_path):
    clean = build_runner(tmp_path / 'clean', max_epochs=1)
    clean.train()  # 4 iterations, no NaN
    runner = build_runner(tmp_path / 'nan', max_epochs=2, nan_at_calls=[6], guard={})
    with pytest.raises(FloatingPointError) as error:
        runner.train()
    message = str(error.value)
    assert 'iteration 6 (epoch 2)' in message and 'loss terms: loss_reg' in message
    assert 'frame_2.jpg, frame_3.jpg' in message  # batch 2 of epoch 2
    assert 'gradients: 1 parameter(s), e.g. linear.weight' in message
    weight = _weight(runner)
    assert torch.isfinite(weight).all()
    assert _adam_steps(runner) == {5}  # iterations 1-5 stepped, 6 did not
    assert not (tmp_path / 'nan' / 'epoch_2.pth').exists()
    assert (tmp_path / 'nan' / 'epoch_1.pth').is_file()


def test_skip_mode_skips_and_counts_the_steps(tmp_path):
    runner = build_runner(tmp_path / 'skip', max_epochs=2, nan_at_calls=[3, 6],
                          guard=dict(action='skip'))
    runner.train()
    guard = next(h for h in runner.hooks if isinstance(h, LaneNumericGuardHook))
    assert guard.total_skipped == 2
    assert _adam_steps(runner) == {6}  # 8 iterations, 2 skipped: weights and moments untouched
    saved = mm_checkpoint._load_checkpoint(str(tmp_path / 'skip' / 'epoch_2.pth'))
    assert torch.isfinite(saved['state_dict']['linear.weight']).all()
    records = _scalars(tmp_path / 'skip')
    assert [r['train/nonfinite_skipped_steps'] for r in records
            if 'train/nonfinite_skipped_steps' in r] == [1, 1]
    with pytest.raises(FloatingPointError, match='more than max_skips=1'):
        build_runner(tmp_path / 'bounded', max_epochs=2, nan_at_calls=[3, 6],
                     guard=dict(action='skip', max_skips=1)).train()


def test_checkpoint_of_a_non_finite_model_is_refused(tmp_path):
    runner = build_runner(tmp_path / 'refuse', max_epochs=1, guard=dict(action='skip'))
    with torch.no_grad():  # every step is skipped, but the model itself is not finite
        runner.model.linear.bias.fill_(float('inf'))
    with pytest.raises(FloatingPointError, match='refusing to save a checkpoint.*linear.bias'):
        runner.train()
    assert glob.glob(str(tmp_path / 'refuse' / '*.pth')) == []
    assert glob.glob(str(tmp_path / 'refuse' / '.*tmp*')) == []


def _scalars(work_dir):
    files = glob.glob(osp.join(str(work_dir), '*', 'vis_data', 'scalars.json'))
    records = []
    for path in sorted(files):
        with open(path) as handle:
            records += [json.loads(line) for line in handle]
    return records


def test_skipped_frames_are_reported_per_epoch(tmp_path):
    runner = build_runner(tmp_path / 'frames', max_epochs=2, skipped_at=[1, 6])
    runner.train()
    counts = [r['train/skipped_frames'] for r in _scalars(tmp_path / 'frames')
              if 'train/skipped_frames' in r]
    assert counts == [2, 2]
    log = open(glob.glob(str(tmp_path / 'frames' / '*' / '*.log'))[0]).read()
    assert 'Epoch 2: 2 frame load(s) failed and were replaced' in log
    assert 'broken_1.jpg, broken_6.jpg' in log and '4 in this run' in log


def test_a_save_that_dies_leaves_no_partial_checkpoint(tmp_path, monkeypatch):
    runner = build_runner(tmp_path / 'atomic', max_epochs=2)
    real_put = LocalBackend.put
    written = []

    def dying_put(self, obj, filepath):
        written.append(str(filepath))
        if len(written) == 2:  # the second checkpoint: half of it reaches the disk, then "kill"
            with open(filepath, 'wb') as handle:
                handle.write(obj[:len(obj) // 2])
            raise KeyboardInterrupt('killed while saving')
        return real_put(self, obj, filepath)

    monkeypatch.setattr(LocalBackend, 'put', dying_put)
    with pytest.raises(KeyboardInterrupt):
        runner.train()
    work_dir = tmp_path / 'atomic'
    assert osp.basename(written[1]).startswith('.epoch_2.pth.tmp-')
    assert sorted(osp.basename(p) for p in glob.glob(str(work_dir / '*.pth'))) == ['epoch_1.pth']
    assert checkpoint_problem(str(work_dir / 'epoch_1.pth')) is None
    assert glob.glob(str(work_dir / '.*')) == []
    leftover = work_dir / '.epoch_2.pth.tmp-12345'  # what a SIGKILL during the save leaves
    leftover.write_bytes(b'partial')
    assert remove_stale_temp_files(str(work_dir)) == [str(leftover)]


def _truncate(path, keep=0.5):
    data = open(path, 'rb').read()
    with open(path, 'wb') as handle:
        handle.write(data[:int(len(data) * keep)])


def test_resume_falls_back_from_a_truncated_latest_checkpoint(tmp_path, monkeypatch):
    work_dir = tmp_path / 'fallback'
    build_runner(work_dir, max_epochs=3).train()
    latest, previous = str(work_dir / 'epoch_3.pth'), str(work_dir / 'epoch_2.pth')
    assert find_resumable_checkpoint(str(work_dir)) == latest
    _truncate(latest)
    assert 'corrupt or truncated' in checkpoint_problem(latest)
    messages = []
    monkeypatch.setattr(checkpoint_files, 'print_log', lambda msg, **kwargs: messages.append(msg))
    assert find_resumable_checkpoint(str(work_dir)) == previous
    assert messages[0].startswith(f'cannot resume from {latest}: checkpoint file cannot be read')
    assert messages[1] == f'resuming from {previous}, the newest readable checkpoint, instead'
    resumed = build_runner(work_dir, max_epochs=3, resume=True, load_from=previous)
    resumed.train()  # reruns epoch 3 from epoch 2 and rewrites epoch_3.pth
    assert checkpoint_problem(latest) is None
    for name in ('epoch_1.pth', 'epoch_2.pth', 'epoch_3.pth'):
        _truncate(str(work_dir / name), keep=0.3)
    with pytest.raises(RuntimeError, match='no readable checkpoint.*epoch_3.pth.*epoch_1.pth'):
        find_resumable_checkpoint(str(work_dir))
    (work_dir / 'last_checkpoint').write_text('')
    for name in ('epoch_1.pth', 'epoch_2.pth', 'epoch_3.pth'):
        (work_dir / name).unlink()
    assert find_resumable_checkpoint(str(work_dir)) is None

# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/dist_train.sh with 2 gloo CPU processes trains without DDP's layout and deprecation
warnings: no ``Grad strides do not match bucket view strides`` (a gradient DDP would have to
copy into its bucket every step) and no ``broadcast_buffers`` FutureWarning."""
import socket
import sys

from test_train_test_tools import CONFIG, _options, _run, data_root  # noqa: F401  (fixture)

WARNINGS = ('Grad strides do not match bucket view strides', 'broadcast_buffers')


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def test_two_process_training_prints_no_ddp_warnings(tmp_path, data_root):  # noqa: F811
    work_dir = tmp_path / 'dist'
    # _options ends with --cfg-options KEY=VALUE...: one more key skips the validation
    proc = _run(['bash', 'tools/dist_train.sh', CONFIG, '2', '--work-dir', str(work_dir),
                 *_options(data_root, max_epochs=2), 'train_cfg.val_interval=100'],
                PORT=str(_free_port()), PYTHON=sys.executable)
    output = proc.stdout + proc.stderr
    # both ranks ran their training iterations (4 frames, batch 2 per rank: 1 per epoch)
    assert (work_dir / 'epoch_2.pth').is_file(), output[-3000:]
    assert 'Epoch(train) [2][1/1]' in output, output[-3000:]
    for warning in WARNINGS:
        assert warning not in output, f'{warning!r} printed:\n' + '\n'.join(
            line for line in output.splitlines() if warning in line)

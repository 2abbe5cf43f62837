# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Convert an official HSDF-Lane checkpoint into an mmengine checkpoint of this project.

Examples:
    python tools/model_converters/convert_official_hsdf_lane.py hsdflane.pth hsdf-lane_r50.pth
    python tools/model_converters/convert_official_hsdf_lane.py fpn_best.pth out.pth --arch fpn
    python tools/model_converters/convert_official_hsdf_lane.py hsdflane_apollo_standard.pth \
        hsdf-lane_r50_apollo-standard_official.pth

The architecture is detected from the keys unless ``--arch`` is given. The target model is built
from the ``*_official`` config of the released file's name (``hsdflane_apollo_standard.pth``,
``hsdflane_apollo_illus_chg.pth``: the Apollo-Sim configs), else of the architecture (OpenLane);
``--config`` names another one that keeps the official switches. Every layout the authors'
loader reads is accepted (``model_state`` / ``state_dict`` / bare, ``module.`` and ``model.``
prefixes, loss buffers dropped); an mmengine checkpoint is recognised before it is unpickled
and refused with what to do instead. Every official key is renamed to ours and checked against
the model's
state dict, the 18 official geometry buffers are compared with the config's geometry and
dropped, and the loss buffer and the optimizer/scheduler entries are dropped and reported. The
output holds ``state_dict`` and ``meta`` (source file, architecture, converter version) and loads
into the config with no missing and no unexpected keys (``docs/official_checkpoints.md``).

The conversion is ``projects/HSDF_Lane/hsdf_lane/models/utils/official_conversion.py``,
imported after the arguments are read (it needs torch, mmengine and the plugin), so ``--help``
answers at once.
"""
import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description='Convert an official HSDF-Lane checkpoint')
    parser.add_argument('src', help='official checkpoint (.pth written by the official training)')
    parser.add_argument('dst', help='output mmengine checkpoint')
    parser.add_argument('--arch', help='official architecture, base or fpn (default: detect '
                        'from the keys)')
    parser.add_argument('--config', help='target config (default: the *_official config of '
                        'the released file\'s name, else the architecture\'s OpenLane one); it '
                        'must keep the official switches')
    parser.add_argument('--trust-checkpoint', action='store_true',
                        help='load the source with weights_only=False if it holds more than '
                        'tensors and plain containers (executes code stored in the file: only '
                        'for files you trust)')
    return parser


def main(argv=None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    from projects.HSDF_Lane.hsdf_lane.models.utils.official_conversion import (
        ARCHS, OfficialCheckpointError, convert, print_report)
    if args.arch is not None and args.arch not in ARCHS:  # the list lives in the plugin
        parser.error(f'argument --arch: invalid choice: {args.arch!r} (choose from '
                     + ', '.join(map(repr, ARCHS)) + ')')
    try:
        result = convert(args.src, args.dst, args.arch, args.config, args.trust_checkpoint)
    except (OfficialCheckpointError, ValueError, RuntimeError, FileNotFoundError) as error:
        sys.exit(f'error: {error}')
    print_report(result, args.dst)


if __name__ == '__main__':
    main()

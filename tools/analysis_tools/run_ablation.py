# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Train every row of one of the paper's ablation tables at the CPU-demo scale and compare.

Each row is the CPU demo config (``--config``) with the model bases' loss forms and BEV queries
(``full_scale_forms``: the paper's BCE without pos_weight, offset averaged over the lane cells,
squared push/pull hinges averaged per image; learned queries only; the demo config keeps its own)
and the row's model overrides, all taken from
``configs/_base_/ablations/hsdf-lane_ablation-switches.py`` (the same variables the full-scale
ablation configs under ``configs/hsdf_lane/ablations/`` apply), trained on the synthetic set and
evaluated on its validation split (official OpenLane protocol + height-map metrics). The printed
table puts the measured numbers next to the numbers **reported by the paper** for the same rows
(full scale, real data); docs/paper_experiments.md lists the rows and their configs. The rows
and the runs are ``projects/HSDF_Lane/hsdf_lane/apis/ablation.py``.

Tables (``--table``):

* ``components``: the component ablation (rows A-D: L_eik only; L_H only; L_H + L_eik; + LSPE);
* ``lspe``: the LSPE design ablation (A none, B MLP, C concat, D the learned vector);
* ``height``: the HSDF formulation ablation, trained with height-map supervision only (direct
  regression, HSDF without L_eik, HSDF).

Usage:
    OMP_NUM_THREADS=1 python tools/analysis_tools/run_ablation.py --table height \
        --data data/synthetic_openlane --epochs 1 [--num-train-frames 400] \
        [--work-dir work_dirs/ablation] [--cfg-options KEY=VALUE ...]
"""
import argparse
import os
import os.path as osp
from typing import Callable, Dict, List, Optional

from projects.HSDF_Lane.hsdf_lane_core.tool_config import parse_cfg_options

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
DEFAULT_CONFIG = 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'
#: the tables of ``ablation.TABLES`` (named here so that ``--help`` needs no import of mmengine)
TABLE_NAMES = ('components', 'height', 'lspe')


def parse_args(argv: Optional[List[str]] = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--table', required=True, choices=TABLE_NAMES)
    parser.add_argument('--data', default='data/synthetic_openlane', help='synthetic set root')
    parser.add_argument('--config', default=DEFAULT_CONFIG, help='the small-scale base config')
    parser.add_argument('--epochs', type=int, default=None, help='default: the config\'s')
    parser.add_argument('--num-train-frames', type=int, default=None,
                        help='train on the first N training frames (default: all)')
    parser.add_argument('--num-val-frames', type=int, default=None,
                        help='evaluate on the first N validation frames (default: all)')
    parser.add_argument('--rows', nargs='+', help='row letters/prefixes to run (default: all)')
    parser.add_argument('--work-dir', default='work_dirs/ablation')
    parser.add_argument('--cfg-options', nargs='+', metavar='KEY=VALUE',
                        help='applied to every row after full_scale_forms, before the row\'s '
                        'overrides')
    args = parser.parse_args(argv)
    args.cfg_options = parse_cfg_options(args.cfg_options)  # key=value strings -> dict
    return args


def main(argv: Optional[List[str]] = None,
         runner_fn: Optional[Callable[..., Dict[str, float]]] = None) -> List[tuple]:
    """Run the table; ``runner_fn`` (config -> metrics) replaces training and evaluating a row
    (default: ``ablation.run_row``)."""
    args = parse_args(argv)
    # mmengine and the plugin load after the arguments are read, so --help answers at once
    from projects.HSDF_Lane.hsdf_lane.apis.ablation import run_ablation, run_row
    os.chdir(REPO_ROOT)
    return run_ablation(args, runner_fn or run_row)


if __name__ == '__main__':
    main()

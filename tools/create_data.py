# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Convert raw OpenLane / Apollo-Sim annotations into mmengine info files (``{metainfo,
data_list}`` pkl with parsed, validated, ground-frame lanes), so the datasets start without
parsing any JSON.

Usage:
    python tools/create_data.py openlane --root-path data/openlane --out-dir data/openlane \
        --version lane3d_1000 [--workers 8]
    python tools/create_data.py apollo --root-path data/apollo --out-dir data/apollo \
        [--splits standard rare_subset illus_chg] [--split-source authors] [--workers 8]

Writes ``openlane_<version>_infos_{training,validation}.pkl`` or
``apollo_<split>_infos_{train,test}.pkl``; the real-data configs (``ann_file='auto'``) use
them when ``--out-dir`` is the data root, other configs take one as the dataset's ``ann_file``.

Apollo ``--split-source``: ``gen-lanenet`` (default) reads the Gen-LaneNet split files
``data_splits/<split>/{train,test}.json``; ``authors`` first writes the HSDF-Lane authors'
splits of ``laneline_label.json`` to ``authors_splits/<split>/{train,test}.json`` under the
root (their rule: docs/data_preparation.md "Apollo-Sim splits") and makes the info files
``apollo_authors_splits_<split>_infos_{train,test}.pkl`` from them.
"""
import argparse


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Create HSDF-Lane info files')
    parser.add_argument('dataset', choices=('openlane', 'apollo'), help='dataset name')
    parser.add_argument('--root-path', required=True, help='dataset root')
    parser.add_argument('--out-dir', required=True, help='where to write the info files')
    parser.add_argument('--version',
                        default='lane3d_1000',
                        choices=('lane3d_1000', 'lane3d_300'),
                        help='OpenLane annotation version (openlane only)')
    parser.add_argument('--splits',
                        nargs='+',
                        default=None,
                        help='splits to convert (openlane: training validation; apollo: '
                        'standard rare_subset illus_chg); default all')
    parser.add_argument('--split-source',
                        choices=('gen-lanenet', 'authors'),
                        default='gen-lanenet',
                        help='apollo only: the Gen-LaneNet split files (data_splits/, default) '
                        'or the HSDF-Lane authors\' splits, written from laneline_label.json to '
                        'authors_splits/ first')
    parser.add_argument('--workers', type=int, default=4, help='parsing processes (0 = none)')
    parser.add_argument('--skip-invalid',
                        action='store_true',
                        help='skip (log and count) invalid frames instead of stopping')
    parser.add_argument('--drop-invisible-points',
                        action='store_true',
                        help='store only points with visibility > 0 (smaller info files)')
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    from projects.HSDF_Lane.hsdf_lane.datasets.converters import (AUTHORS_SPLITS_DIR,
                                                                  create_apollo_infos,
                                                                  create_openlane_infos,
                                                                  write_authors_apollo_splits)
    common = dict(workers=args.workers,
                  skip_invalid=args.skip_invalid,
                  drop_invisible_points=args.drop_invisible_points)
    if args.dataset == 'openlane':
        splits = args.splits or ('training', 'validation')
        create_openlane_infos(args.root_path,
                              args.out_dir,
                              version=args.version,
                              splits=splits,
                              **common)
    else:
        splits = args.splits or ('standard', 'rare_subset', 'illus_chg')
        splits_dir = 'data_splits'
        if args.split_source == 'authors':
            for path, count in write_authors_apollo_splits(args.root_path).items():
                print(f'{path}: {count} frames')
            splits_dir = AUTHORS_SPLITS_DIR
        create_apollo_infos(args.root_path, args.out_dir, splits=splits, splits_dir=splits_dir,
                            **common)


if __name__ == '__main__':
    main()

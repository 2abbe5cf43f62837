# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 7b, the record of a generated set: how each split was made, and the check before writing.

``generate_synthetic_openlane`` writes :data:`SPLIT_RECORD` into the root last: per split with
frames, everything its files depend on (frame count, seed, image size, the seeds' split, the
BEV grid, the scenario thresholds and every scene config of the mixture). A tool that writes
into a root calls :func:`check_root` first: it refuses a root that holds another set (a split
made otherwise, frames without a record, or a style the style record names otherwise) and
says what differs, so that a second run never mixes two sets in one root.
"""
import json
import os
import os.path as osp
from dataclasses import asdict, fields
from typing import Dict, List, Mapping, Optional, Sequence

from .scene_config import SyntheticSceneConfig
from .styles import STYLE_RECORD, recorded_styles

#: in a generated set's root: split name -> how it was made (:func:`split_entry`)
SPLIT_RECORD = 'synthetic_splits.json'
#: the scalar fields of an entry, in the order a difference is reported
_SCALARS = ('frames', 'image_size', 'seed', 'seed_split', 'bev_grid', 'thresholds')


class ExistingSetError(ValueError):
    """The output root holds a set other than the one asked for (the message says how)."""


def _plain(value):
    """``value`` as JSON reads it back (tuples as lists, dict keys as strings)."""
    return json.loads(json.dumps(value))


def split_entry(frames: int,
                seed: int,
                image_size: Sequence[int],
                configs: Sequence[SyntheticSceneConfig],
                seed_split: Optional[str] = None,
                bev_grid: Optional[Mapping] = None,
                thresholds=None) -> dict:
    """How a split is made, as :data:`SPLIT_RECORD` holds it.

    Args:
        frames (int): number of frames.
        seed (int): dataset seed.
        image_size (Sequence[int]): (width, height).
        configs (Sequence[SyntheticSceneConfig]): the split's scene configs (a mixture).
        seed_split (str, optional): the split whose seeds draw the segments (None: its own).
        bev_grid (dict | BEVGrid, optional): grid of the height maps (None: the paper grid).
        thresholds (ScenarioThresholds, optional): scenario thresholds (None: defaults).

    Returns:
        dict: the entry (JSON types).
    """
    grid = bev_grid.to_cfg() if hasattr(bev_grid, 'to_cfg') else bev_grid
    return _plain(
        dict(frames=int(frames),
             image_size=[int(v) for v in image_size],
             seed=int(seed),
             seed_split=seed_split,
             bev_grid=None if grid is None else dict(grid),
             thresholds=None if thresholds is None else asdict(thresholds),
             configs=[asdict(config) for config in configs]))


def recorded_splits(root: str) -> Dict[str, dict]:
    """The root's :data:`SPLIT_RECORD` (empty when there is none)."""
    path = osp.join(root, SPLIT_RECORD)
    if not osp.isfile(path):
        return {}
    with open(path) as handle:
        record = json.load(handle)
    if not isinstance(record, dict):
        raise ValueError(f'{path}: expected a JSON object of split entries')
    return record


def record_splits(root: str, entries: Mapping[str, dict]) -> None:
    """Add (or replace) split entries in the root's :data:`SPLIT_RECORD`."""
    record = recorded_splits(root)
    record.update(entries)
    with open(osp.join(root, SPLIT_RECORD), 'w') as handle:
        json.dump(record, handle, indent=1, sort_keys=True)


def generated_entries(root: str) -> List[str]:
    """The entries of ``root`` a generator writes (``images``, ``lane3d_1000``, ``heightmap_*``)."""
    if not osp.isdir(root):
        return []
    return sorted(name for name in os.listdir(root)
                  if name in ('images', 'lane3d_1000') or name.startswith('heightmap_'))


def _split_files(root: str, split: str) -> List[str]:
    """The split's folders and frame list that exist under ``root``."""
    paths = (osp.join('images', split), osp.join('lane3d_1000', split), f'heightmap_{split}',
             osp.join('lane3d_1000', 'test', f'{split}.txt'))
    return [path for path in paths if osp.exists(osp.join(root, path))]


def _show(name: str, value) -> str:
    if name == 'image_size' and isinstance(value, list) and len(value) == 2:
        return f'{value[0]} x {value[1]}'
    return json.dumps(value)


def entry_differences(found: dict, wanted: dict) -> List[str]:
    """What differs between a recorded entry and a planned one (``name wanted / found``)."""
    diffs = [f'{name} {_show(name, wanted.get(name))} asked, {_show(name, found.get(name))} '
             'there' for name in _SCALARS if found.get(name) != wanted.get(name)]
    old, new = found.get('configs', []), wanted.get('configs', [])
    if len(old) != len(new):
        diffs.append(f'a mixture of {len(new)} scene configs asked, {len(old)} there')
    else:
        names = [item.name for item in fields(SyntheticSceneConfig)]
        changed = sorted({name for a, b in zip(old, new) for name in names
                          if a.get(name) != b.get(name)})
        if changed:
            shown = ', '.join(changed[:6]) + (f' and {len(changed) - 6} more'
                                              if len(changed) > 6 else '')
            diffs.append(f'scene config fields {shown}')
    return diffs


def check_root(root: str,
               planned: Mapping[str, dict],
               styles: Optional[Mapping[str, str]] = None) -> bool:
    """Check that writing the ``planned`` splits into ``root`` adds to the set there, or is it.

    Args:
        root (str): the output root (need not exist).
        planned (Mapping[str, dict]): split name -> :func:`split_entry` of what will be written.
        styles (Mapping[str, str], optional): split name -> its style name, compared with the
            style record (``styles.py:STYLE_RECORD``) when the split is recorded there.

    Returns:
        bool: True when every planned split is already there, made the same way (nothing to
        write); False when they are new to the root.

    Raises:
        ExistingSetError: the root holds frames of a planned split made otherwise, frames
            without a record, or a planned split without its record entry.
    """
    made = generated_entries(root)
    record = recorded_splits(root)
    if made and not record:
        raise ExistingSetError(
            f'{root} holds {", ".join(made)} but no {SPLIT_RECORD}: a set this generator did '
            'not make whole (another data set, an older or an interrupted run)')
    style_record = recorded_styles(root) if styles else {}
    problems, same = [], []
    for split, wanted in planned.items():
        if split in record:
            diffs = entry_differences(record[split], wanted)
            if styles and split in styles and split in style_record \
                    and style_record[split] != styles[split]:
                diffs.insert(0, f'style "{styles[split]}" asked, "{style_record[split]}" there '
                             f'({STYLE_RECORD})')
            if diffs:
                problems.append(f'{split}: ' + '; '.join(diffs))
            else:
                same.append(split)
        elif _split_files(root, split):
            problems.append(f'{split}: {", ".join(_split_files(root, split))} there but not in '
                            f'{SPLIT_RECORD} (an interrupted run?)')
    if problems:
        raise ExistingSetError(f'{root} holds another set than the one asked for ('
                               + ' | '.join(problems) + ')')
    return bool(planned) and len(same) == len(planned)

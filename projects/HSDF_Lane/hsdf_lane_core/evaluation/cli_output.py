# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Output of the evaluation CLIs (``tools/eval_openlane.py``, ``tools/eval_apollo.py``)."""
import json
import math
import os
import os.path as osp
from typing import Any, Dict, Sequence


def json_ready(value: Any) -> Any:
    """``value`` with non-finite floats replaced by None (JSON has no NaN), recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(item) for item in value]
    return value


def format_table(metrics: Dict[str, Any], rate_keys: Sequence[str], metre_keys: Sequence[str],
                 plain_keys: Sequence[str]) -> str:
    """A two-column text table: rates in %, errors in metres, the rest as they are."""
    rows = []
    for key in (*rate_keys, *metre_keys, *plain_keys):
        value = metrics[key]
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            text = '-'
        elif key in rate_keys:
            text = f'{100 * value:.2f} %'
        elif key in metre_keys:
            text = f'{value:.4f} m'
        else:
            text = str(value)
        rows.append((key, text))
    width = max(len(key) for key, _ in rows)
    return '\n'.join(f'{key:<{width}}  {text}' for key, text in rows)


def write_metrics_json(metrics: Dict[str, Any], path: str) -> None:
    """Write ``metrics`` (NaN as null) to ``path``, creating its directory."""
    os.makedirs(osp.dirname(osp.abspath(path)), exist_ok=True)
    with open(path, 'w', encoding='utf-8') as handle:
        json.dump(json_ready(metrics), handle, indent=2)

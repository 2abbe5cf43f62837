# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Regenerate the bad-input corpus: ``python tests/data/bad_inputs/make_bad_inputs.py``.

Every file holds exactly one fault; ``manifest.json`` lists them with the component that reads
them and a fragment of the error that must name it (``tests/test_datasets/
test_bad_inputs_corpus.py`` runs them all). Height maps are on the 4 x 4 grid
``forward_range=(3, 5), lateral_range=(-1, 1), resolution=0.5``; annotations and predictions
belong to the frame ``training/segment-1_with_camera_labels/2000.jpg``.
"""
import io
import json
import os
import os.path as osp

import cv2
import numpy as np

HERE = osp.dirname(osp.abspath(__file__))
FRAME = 'training/segment-1_with_camera_labels/2000.jpg'
K = [[40.0, 0.0, 24.0], [0.0, 40.0, 16.0], [0.0, 0.0, 1.0]]
EXTRINSIC = [[1.0, 0.0, 0.0, 1.5], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.6],
             [0.0, 0.0, 0.0, 1.0]]


def _write(rel, data):
    path = osp.join(HERE, rel)
    os.makedirs(osp.dirname(path), exist_ok=True)
    mode = 'wb' if isinstance(data, bytes) else 'w'
    with open(path, mode) as handle:
        handle.write(data)


def _image(ext):
    rows = np.arange(32, dtype=np.uint8)[:, None] * 7
    img = np.stack([np.broadcast_to(rows, (32, 48)), np.full((32, 48), 90, np.uint8),
                    np.full((32, 48), 200, np.uint8)], axis=2)
    ok, data = cv2.imencode(ext, np.ascontiguousarray(img))
    assert ok
    return data.tobytes()


def _npy(array):
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _height_map(fill=-0.3):
    array = np.zeros((2, 4, 4), np.float32)
    array[0, 2:], array[1, 2:] = fill, 1.0
    return array


def _annotation(**lane_changes):
    lane = dict(xyz=[[5.0, 10.0, 20.0, 30.0], [1.7, 1.7, 1.7, 1.7], [-1.6, -1.6, -1.6, -1.6]],
                visibility=[1.0, 1.0, 1.0, 1.0], category=1, attribute=0, track_id=1,
                uv=[[0.0], [0.0]])
    lane.update(lane_changes)
    return dict(file_path=FRAME, intrinsic=K, extrinsic=EXTRINSIC, lane_lines=[lane])


#: A bad token in an annotation row (visible or not): (file, lane changes, the row holding
#: the token, the token). The token replaces the last point's value of the row.
_HIDDEN_TAIL = dict(visibility=[1.0, 1.0, 0.0, 0.0])
BAD_TOKEN_FILES = [
    ('annotations/xyz_string_invisible.json', _HIDDEN_TAIL, 'xyz', '"abc"'),
    ('annotations/xyz_null_invisible.json', _HIDDEN_TAIL, 'xyz', 'null'),
    ('annotations/xyz_nan_token_invisible.json', _HIDDEN_TAIL, 'xyz', 'NaN'),
    ('annotations/xyz_infinity_invisible.json', _HIDDEN_TAIL, 'xyz', 'Infinity'),
    ('annotations/xyz_1e999_invisible.json', _HIDDEN_TAIL, 'xyz', '1e999'),
    ('annotations/xyz_null_visible.json', {}, 'xyz', 'null'),
    ('annotations/visibility_string.json', {}, 'visibility', '"abc"'),
    ('annotations/visibility_null.json', {}, 'visibility', 'null'),
    ('annotations/visibility_nan_token.json', {}, 'visibility', 'NaN'),
    ('annotations/visibility_1e999.json', {}, 'visibility', '1e999'),
]


def _with_token(content: dict, token: str) -> str:
    return json.dumps(content).replace('"@@"', token)


def write_bad_tokens():
    """The files of :data:`BAD_TOKEN_FILES` and predictions with a bad token in a point."""
    for rel, changes, field, token in BAD_TOKEN_FILES:
        annotation = _annotation(**changes)
        lane = annotation['lane_lines'][0]
        if field == 'xyz':
            lane['xyz'][1][3] = '@@'
        else:
            lane['visibility'][3] = '@@'
        _write(rel, _with_token(annotation, token))
    pred_lane = dict(xyz=[[1.7, 5.0, 0.0], [1.7, 10.0, '@@']], category=1)
    for name, token in (('null_point', 'null'), ('string_point', '"abc"'),
                        ('1e999_point', '1e999')):
        _write(f'predictions/{name}.json',
               _with_token(dict(file_path=FRAME, lane_lines=[pred_lane]), token))


def main():
    jpeg, png = _image('.jpg'), _image('.png')
    _write('images/empty.jpg', b'')
    _write('images/truncated.jpg', jpeg[:len(jpeg) * 2 // 3])
    _write('images/not_an_image.jpg', b'this is a text file, not a JPEG\n')
    _write('images/truncated.png', png[:len(png) // 2])
    good = _npy(_height_map())
    _write('height_maps/empty.npy', b'')
    _write('height_maps/not_npy.npy', b'height,mask\n0.1,1\n')
    _write('height_maps/truncated.npy', good[:len(good) - 40])
    _write('height_maps/wrong_shape.npy', _npy(np.zeros((2, 3, 3), np.float32)))
    _write('height_maps/all_nan.npy', _npy(np.full((2, 4, 4), np.nan, np.float32)))
    array = _height_map()
    array[1, 0, 0] = 0.5
    _write('height_maps/mask_not_binary.npy', _npy(array))
    array = _height_map()
    array[0, 3, 1] = np.nan
    _write('height_maps/nan_height_in_valid_cell.npy', _npy(array))
    array = _height_map()
    array[0, 2, 2] = np.inf
    _write('height_maps/inf_height_in_valid_cell.npy', _npy(array))
    _write('height_maps/string_dtype.npy', _npy(np.full((2, 4, 4), 'x')))
    _write('height_maps/object_array.npy', _npy(np.array([[None] * 4] * 4 * 2,
                                                             dtype=object).reshape(2, 4, 4)))
    _write('annotations/malformed.json', json.dumps(_annotation())[:-30])
    _write('annotations/nan_xyz.json',
           json.dumps(_annotation(xyz=[[5.0, float('nan'), 20.0, 30.0], [1.7] * 4,
                                       [-1.6] * 4])))
    _write('annotations/unknown_category.json', json.dumps(_annotation(category=13)))
    _write('annotations/visibility_length.json', json.dumps(_annotation(visibility=[1.0, 1.0])))
    singular = _annotation()
    singular['intrinsic'] = [[0.0] * 3] * 3
    _write('annotations/singular_intrinsic.json', json.dumps(singular))
    pred_lane = dict(xyz=[[1.7, 5.0, 0.0], [1.7, 10.0, 0.0]], category=1)
    _write('predictions/malformed.json', '{"file_path": "%s", "lane_lines": [' % FRAME)
    _write('predictions/nan_point.json', json.dumps(dict(
        file_path=FRAME, lane_lines=[dict(pred_lane, xyz=[[1.7, float('nan'), 0.0]])])))
    _write('predictions/missing_category.json', json.dumps(dict(
        file_path=FRAME, lane_lines=[dict(xyz=pred_lane['xyz'])])))
    _write('predictions/not_an_object.json', json.dumps([pred_lane]))
    write_bad_tokens()
    _write('checkpoints/empty.pth', b'')
    _write('checkpoints/not_a_checkpoint.pth', b'PK\x03\x04 this is not a torch zip archive')


if __name__ == '__main__':
    main()

# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Vectorised decoding of JSON number tokens, bit-identical to ``json.loads``.

OpenLane GT files are ~280 KB of numbers, and ``json.loads`` spends most of its time turning
every one of them into a Python float, although the evaluation only needs the visible points.
This module decodes chosen tokens of a byte buffer with NumPy.

A token ``-?(0|[1-9][0-9]*)(\\.[0-9]+)?`` whose digits form an integer ``m <= 2**53`` is
``m / 10**f`` (``f`` = digits after the point, ``f <= 22``): both operands are exact doubles and
IEEE division rounds correctly, so the result is the correctly rounded value that CPython's
``float()`` (and so ``json``) returns (Clinger's fast path). Any other token (exponents, more
than 15-16 digits) is checked against the JSON number grammar and decoded by ``float()``;
anything that is not a JSON number raises :class:`NotFastPath`, and the caller falls back to
``json.loads``.
"""
import re
from typing import Tuple

import numpy as np

_JSON_NUMBER = re.compile(rb'-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?')
_WIDTH = 16
_TWO_POW_53 = 2**53
_POW10_INT = np.array([10**k for k in range(19)], dtype=np.int64)
_POW10_FLOAT = np.array([10.0**k for k in range(23)])
_IS_WHITESPACE = np.zeros(256, dtype=bool)
_IS_WHITESPACE[[0x20, 0x09, 0x0A, 0x0D]] = True
_COMMA, _MINUS, _DOT, _ZERO = 44, 45, 46, 48
_ONES = np.uint64(0x0101010101010101)
_ZEROS = np.uint64(0x3030303030303030)
_DOTS = np.uint64(0x2E2E2E2E2E2E2E2E)
_SIXES = np.uint64(0x0606060606060606)
_HIGH_NIBBLES = np.uint64(0xF0F0F0F0F0F0F0F0)
_BYTE_TOPS = np.uint64(0x8080808080808080)
_MASK_16 = np.uint64(0x00FF00FF00FF00FF)
_MASK_32 = np.uint64(0x0000FFFF0000FFFF)
_MASK_64 = np.uint64(0x00000000FFFFFFFF)
_LOW_BYTES = np.array([(1 << (8 * n)) - 1 for n in range(9)], dtype=np.uint64)


def _byte_count(marks: np.ndarray) -> np.ndarray:
    """Number of marked bytes (bit 7 set) in each uint64."""
    return ((marks >> np.uint64(7)) * _ONES >> np.uint64(56)).astype(np.int64)


class NotFastPath(Exception):
    """The buffer holds something the vectorised decoder does not handle; use ``json``."""


def strip_token_bounds(buffer: np.ndarray, starts: np.ndarray,
                       ends: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Move [start, end) token bounds inwards past JSON whitespace.

    Args:
        buffer (np.ndarray): (B,) uint8 bytes.
        starts (np.ndarray): (T,) int64 first byte of each token (may be whitespace).
        ends (np.ndarray): (T,) int64 one past the last byte.

    Returns:
        tuple[np.ndarray, np.ndarray]: stripped ``starts`` and ``ends``.

    Raises:
        NotFastPath: if a token is empty after stripping (``[1,,2]``, ``[1,]``).
    """
    starts, ends = starts.copy(), ends.copy()
    while starts.size:
        moved = _IS_WHITESPACE[buffer[np.minimum(starts, ends - 1)]] & (starts < ends)
        if not moved.any():
            break
        starts += moved
    while starts.size:
        moved = _IS_WHITESPACE[buffer[np.maximum(ends - 1, starts)]] & (starts < ends)
        if not moved.any():
            break
        ends -= moved
    if np.any(ends <= starts):
        raise NotFastPath('empty number token')
    return starts, ends


def _decode_slow(data: bytes, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    values = np.empty(starts.size)
    for idx, (start, end) in enumerate(zip(starts.tolist(), ends.tolist())):
        token = data[start:end]
        if _JSON_NUMBER.fullmatch(token) is None:
            raise NotFastPath(f'not a JSON number: {token[:40]!r}')
        values[idx] = float(token)
    return values


def _swar_digits(words: np.ndarray) -> np.ndarray:
    """Integer value of 8 ASCII digits per uint64 (first digit in the lowest byte)."""
    value = words - _ZEROS
    value = (value * np.uint64(10) + (value >> np.uint64(8))) & _MASK_16
    value = (value * np.uint64(100) + (value >> np.uint64(16))) & _MASK_32
    return (value * np.uint64(10000) + (value >> np.uint64(32))) & _MASK_64


def _only_digits(words: np.ndarray) -> np.ndarray:
    return ((words & _HIGH_NIBBLES) == _ZEROS) & (((words + _SIXES) & _HIGH_NIBBLES) == _ZEROS)


def _dot_bytes(words: np.ndarray) -> np.ndarray:
    """Bit 7 set in every byte equal to '.' (exact for words of digits and one '.')."""
    flipped = words ^ _DOTS
    return (flipped - _ONES) & ~flipped & _BYTE_TOPS


def _bytes_from(marks: np.ndarray) -> np.ndarray:
    """For one marked byte k (bit 8k + 7): 8 - k; 0 without a mark."""
    return (((marks >> np.uint64(7)) * _ONES) * _ONES >> np.uint64(56)).astype(np.int64)


def decode_number_tokens(data: bytes, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Decode whitespace-free number tokens ``data[starts[i]:ends[i]]``.

    Each token is read right-aligned into 16 bytes (two little-endian uint64 words); the
    bytes before it (and a leading '-') and the '.' become '0', every byte is checked to be a
    digit and the 16 digits are summed with SWAR multiplies (8 per word). The value is then
    ``mantissa / 10**f`` as described in the module docstring.

    Args:
        data (bytes): the buffer.
        starts (np.ndarray): (T,) int64 token starts (no leading whitespace).
        ends (np.ndarray): (T,) int64 token ends (exclusive, no trailing whitespace).

    Returns:
        np.ndarray: (T,) float64, equal bit for bit to ``float(token)``.

    Raises:
        NotFastPath: if a token is not a JSON number.
    """
    if starts.shape[0] == 0:
        return np.zeros(0)
    padded = bytes(_WIDTH) + data
    words = np.ndarray(shape=(len(padded) - 7, ), dtype=np.uint64, buffer=padded, strides=(1, ))
    lengths = ends - starts
    negative = np.frombuffer(padded, dtype=np.uint8)[starts + _WIDTH] == _MINUS
    pad = np.maximum(_WIDTH - lengths, 0) + negative  # a leading '-' is padded with '0' too
    low, high = words[ends], words[ends + 8]  # the 16 bytes ending at each token's end
    low_pad = _LOW_BYTES[np.minimum(pad, 8)]
    high_pad = _LOW_BYTES[np.clip(pad - 8, 0, 8)]
    low = (low & ~low_pad) | (_ZEROS & low_pad)
    high = (high & ~high_pad) | (_ZEROS & high_pad)
    dot_low, dot_high = _dot_bytes(low), _dot_bytes(high)
    low += dot_low >> np.uint64(6)  # '.' + 2 == '0'
    high += dot_high >> np.uint64(6)
    from_low, from_high = _bytes_from(dot_low), _bytes_from(dot_high)
    dot_count = _byte_count(dot_low) + _byte_count(dot_high)
    has_dot = dot_count == 1
    frac_len = np.where(has_dot, np.where(from_high > 0, from_high - 1, from_low + 7), 0)
    block = _swar_digits(low).astype(np.int64) * 100000000 + \
        _swar_digits(high).astype(np.int64)
    tail = block % _POW10_INT[frac_len]
    mantissa = np.where(has_dot, (block + 9 * tail) // 10, block)

    body = lengths - negative  # characters after the sign
    lead = np.frombuffer(padded, dtype=np.uint8)[starts + _WIDTH + negative]
    leading_zero = (lead == _ZERO) & (body >= 2) & ~(has_dot & (frac_len == body - 2))
    fast = ((lengths <= _WIDTH) & (body >= 1) & _only_digits(low) & _only_digits(high) &
            (dot_count <= 1) & ~(has_dot & ((frac_len == 0) | (frac_len == body - 1)))
            & ~leading_zero & (mantissa <= _TWO_POW_53))
    values = mantissa / _POW10_FLOAT[frac_len] * np.where(negative, -1.0, 1.0)
    if not fast.all():
        slow = np.flatnonzero(~fast)
        values[slow] = _decode_slow(data, starts[slow], ends[slow])
    return values


def split_tokens(buffer: np.ndarray, segment_starts: np.ndarray,
                 segment_counts: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Bounds of the first ``segment_counts[g]`` comma-separated tokens of each segment.

    Segments are laid out back to back in ``buffer``, each followed by one extra comma.

    Args:
        buffer (np.ndarray): (B,) uint8 bytes.
        segment_starts (np.ndarray): (G,) int64 offset of each segment.
        segment_counts (np.ndarray): (G,) int64 tokens wanted per segment.

    Returns:
        tuple[np.ndarray, np.ndarray]: ``starts`` and ``ends`` (sum of counts,), stripped of
        whitespace, segment-major.

    Raises:
        NotFastPath: if a segment holds fewer tokens than wanted.
    """
    commas = np.flatnonzero(buffer == _COMMA)
    first_comma = np.searchsorted(commas, segment_starts)
    total = int(segment_counts.sum())
    segment_of = np.repeat(np.arange(segment_counts.shape[0]), segment_counts)
    offsets = np.zeros(segment_counts.shape[0], dtype=np.int64)
    np.cumsum(segment_counts[:-1], out=offsets[1:])
    rank = np.arange(total) - offsets[segment_of]
    end_comma = first_comma[segment_of] + rank
    segment_ends = np.append(segment_starts[1:], buffer.shape[0]) - 1
    if total and (end_comma[-1] >= commas.shape[0] or np.any(
            commas[np.minimum(end_comma, commas.shape[0] - 1)] > segment_ends[segment_of])):
        raise NotFastPath('fewer tokens than expected')
    ends = commas[end_comma] if total else np.zeros(0, dtype=np.int64)
    starts = np.where(rank == 0, segment_starts[segment_of], commas[end_comma - 1] + 1)
    return strip_token_bounds(buffer, starts, ends)

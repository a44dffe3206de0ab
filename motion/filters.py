"""Signal filters for motions: zero-phase low-pass, bone-length repair and short-gap filling.

Every filter returns a new Motion (the input is never modified) and records what it did in
``meta["filters"]``; anything it could not do (a clip too short, a gap too long) goes to ``warnings``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .errors import GaitwebError
from .motion import INFERRED, NOT_TRACKED, Motion
from .quaternions import align_hemispheres
from .signal import any_last


def _record(motion: Motion, entry: str) -> dict:
    meta = dict(motion.meta)
    meta["filters"] = [*motion.meta.get("filters", []), entry]
    return meta


def _interpolate_nans(columns: np.ndarray) -> np.ndarray:
    """Columns (F, K) with NaNs replaced by linear interpolation (edges held), for filtering only."""
    out = columns.copy()
    frames = np.arange(len(out))
    for k in np.flatnonzero(np.isnan(out).any(axis=0)):
        good = ~np.isnan(out[:, k])
        if good.any():
            out[:, k] = np.interp(frames, frames[good], out[good, k])
    return out


def _lowpass_columns(columns: np.ndarray, order: int, wn: float) -> np.ndarray:
    """Zero-phase filtering of (F, K) along frames; NaNs are bridged for the filter and put back.

    ``sosfiltfilt(sos, x, axis=0, padlen=...)`` step by step (odd extension, forward and backward ``sosfilt``
    from the steady state scaled to the first sample), with the design and its steady state taken from
    the per-(order, wn) cache: scipy would solve for the steady state again on every call."""
    from scipy.signal import sosfilt  # see lowpass

    sos = butter_lowpass_sos(order, wn)
    zi = _butter_lowpass_zi(int(order), float(wn))[:, :, None]          # (sections, 2, 1): over the columns
    nan = np.isnan(columns)
    default_padlen = 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))
    padlen = min(default_padlen, len(columns) - 1)
    x = _interpolate_nans(columns)
    if padlen > 0:
        x = np.concatenate([2 * x[:1] - x[padlen:0:-1], x, 2 * x[-1:] - x[-2:-padlen - 2:-1]])
    forward, _ = sosfilt(sos, x, axis=0, zi=zi * x[:1])
    backward, _ = sosfilt(sos, forward[::-1], axis=0, zi=zi * forward[-1:])
    filtered = backward[::-1][padlen:len(backward) - padlen]
    filtered[nan] = np.nan
    return filtered


def butter_lowpass_sos(order: int, wn: float) -> np.ndarray:
    """Second-order sections of a Butterworth low-pass at ``wn`` (a fraction of Nyquist), designed once
    per (order, wn): the design costs more than filtering a clip, and a query's capture is filtered
    several times at the same few cutoffs. A fresh copy each call (scipy's ``sosfilt`` wants it writable)."""
    return _butter_lowpass_sos(int(order), float(wn)).copy()


@lru_cache(maxsize=64)
def _butter_lowpass_zi(order: int, wn: float) -> np.ndarray:
    """Each section's state after a unit step (``scipy.signal.sosfilt_zi``) of the cached design."""
    from scipy.signal import sosfilt_zi

    zi = sosfilt_zi(_butter_lowpass_sos(order, wn))
    zi.flags.writeable = False
    return zi


@lru_cache(maxsize=64)
def _butter_lowpass_sos(order: int, wn: float) -> np.ndarray:
    # scipy.signal is imported here, not at the top: it pulls in scipy.stats (about a second of import)
    # and the file readers that use this module's gap filling never low-pass.
    from scipy.signal import butter

    return butter(order, wn, btype="low", output="sos")


def lowpass(motion: Motion, cutoff_hz: float = 6.0, order: int = 4) -> Motion:
    """Zero-phase Butterworth low-pass (``sosfiltfilt``) of positions, or of root positions and
    hemisphere-aligned quaternion components (renormalized) for rotational motions.

    Clips shorter than the filter's default padding are filtered with the padding cut to the clip;
    a clip of fewer than 3 frames is returned unchanged with a warning.
    """
    nyquist = motion.fps / 2
    if not 0 < cutoff_hz < nyquist:
        raise GaitwebError(
            f"low-pass cutoff must be between 0 and the Nyquist frequency {nyquist:g} Hz, "
            f"got {cutoff_hz:g} Hz"
        )
    if order < 1:
        raise GaitwebError(f"low-pass filter order must be at least 1, got {order}")
    if motion.n_frames < 3:
        result = motion.copy()
        result.warnings.append(f"low-pass skipped: {motion.n_frames} frames are too few to filter")
        return result
    wn = 2 * cutoff_hz / motion.fps  # the normalization scipy's ``fs=`` makes
    meta = _record(motion, f"lowpass {cutoff_hz:g} Hz order {order}")
    F = motion.n_frames
    if motion.positions is not None:
        pos = _lowpass_columns(motion.positions.reshape(F, -1), order, wn).reshape(motion.positions.shape)
        return motion.copy(positions=pos, meta=meta)
    quats = align_hemispheres(motion.rotations)
    quats = _lowpass_columns(quats.reshape(F, -1), order, wn).reshape(quats.shape)
    quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
    root = _lowpass_columns(motion.root_positions, order, wn)
    local = None
    if motion.local_translations is not None:
        local = _lowpass_columns(motion.local_translations.reshape(F, -1), order, wn).reshape(
            motion.local_translations.shape
        )
    return motion.copy(rotations=quats, root_positions=root, local_translations=local, meta=meta)


def repair_bone_lengths(motion: Motion) -> Motion:
    """Position data with every bone set to its median length along the parent→child direction,
    root outward (vectorized over frames); the skeleton's offsets get the same lengths. A child sitting
    exactly on its parent takes the bone's median direction; a missing (NaN) one stays missing.

    Rotational motions already have constant bones and are returned as an unchanged copy.
    """
    if motion.positions is None:
        return motion.copy()
    sk = motion.skeleton
    raw = motion.positions
    fixed = raw.copy()
    offsets = sk.offsets.copy()
    for j in range(1, sk.n_joints):
        p = sk.parents[j]
        bone = raw[:, j] - raw[:, p]
        length = np.linalg.norm(bone, axis=1)
        valid = np.isfinite(length) & (length > 1e-9)
        if not valid.any():
            continue
        median = float(np.median(length[valid]))
        direction = np.where(valid[:, None], bone / np.where(valid, length, 1.0)[:, None], np.nan)
        degenerate = np.isfinite(length) & ~valid  # child on its parent: use the rest direction
        rest_dir = np.median(bone[valid] / length[valid, None], axis=0)
        direction[degenerate] = rest_dir / max(np.linalg.norm(rest_dir), 1e-12)
        fixed[:, j] = fixed[:, p] + median * direction
        rest = np.linalg.norm(offsets[j])
        if rest > 1e-12:
            offsets[j] *= median / rest
    skeleton = type(sk)(sk.names, sk.parents.copy(), offsets, dict(sk.end_sites))
    return motion.copy(skeleton=skeleton, positions=fixed, meta=_record(motion, "repair_bone_lengths"))


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open (start, stop) frame runs where ``mask`` (F,) is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def column_runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Half-open runs where ``mask`` (F, K) is true, in every column at once: (column, start, stop) arrays,
    by column then start (what :func:`true_runs` gives column by column)."""
    edges = np.diff(np.pad(mask, ((1, 1), (0, 0))).astype(np.int8), axis=0).T      # (K, F + 1)
    column, start = np.nonzero(edges == 1)
    return column, start, np.nonzero(edges == -1)[1]


def _fill_array(
    values: np.ndarray, missing: np.ndarray, max_frames: int, fps: float, names: list[str]
) -> tuple[np.ndarray, list[tuple[int, int, int]], list[str]]:
    """Fill the short inner gaps of ``values`` (F, K, D) where ``missing`` (F, K); returns the filled
    array, the filled runs (k, start, stop) and a description of the runs left alone.

    The fill is scipy's ``PchipInterpolator`` through each column's valid frames, evaluated in its gaps;
    a gap's cubic depends only on the valid frames either side of it and their neighbours, so every gap of
    every column is computed at once from those four frames (the same formulas in the same order: equal to
    scipy's up to float rounding, ``tests/test_filters.py``)."""
    F = len(missing)
    column, start, stop = column_runs(missing)
    inner = (start > 0) & (stop < F) & (stop - start <= max_frames)
    filled = list(zip(column[inner].tolist(), start[inner].tolist(), stop[inner].tolist(), strict=True))
    left = [f"{names[k]} {a / fps:.2f}-{b / fps:.2f} s" for k, a, b in zip(column[~inner], start[~inner],
                                                                           stop[~inner], strict=True)]
    values = values.copy()
    if filled:
        k, a, b = column[inner], start[inner], stop[inner]
        values[_gap_frames(a, b), np.repeat(k, b - a)] = _pchip_in_gaps(values, ~missing, k, a, b)
    return values, filled, left


def _gap_frames(start: np.ndarray, stop: np.ndarray) -> np.ndarray:
    """The frames start..stop-1 of every run, concatenated."""
    lengths = stop - start
    return np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths - start, lengths)


def _pchip_in_gaps(values: np.ndarray, good: np.ndarray, k: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """PCHIP values (frames of every gap, D) in the gaps a..b-1 of columns k, from the valid frames of each
    column (``good`` (F, K)): the knots a-1 and b, their derivatives from the valid frames before and after
    them (scipy's weighted harmonic mean, its one-sided end formula, or the slope when a column has just
    those two), then scipy's cubic Hermite coefficients evaluated as its ``PPoly`` does."""
    F = len(values)
    frames = np.arange(F)[:, None]
    before = np.maximum.accumulate(np.where(good, frames, -1), axis=0)               # last valid ≤ f
    after = np.minimum.accumulate(np.where(good, frames, F)[::-1], axis=0)[::-1]     # first valid ≥ f
    lo, hi = a - 1, b
    prev = np.where(lo > 0, before[np.maximum(lo - 1, 0), k], -1)
    nxt = np.where(hi + 1 < F, after[np.minimum(hi + 1, F - 1), k], F)
    has_prev, has_next = (prev >= 0)[:, None], (nxt < F)[:, None]
    y_lo, y_hi = values[lo, k], values[hi, k]
    y_prev, y_next = values[np.maximum(prev, 0), k], values[np.minimum(nxt, F - 1), k]
    h = (hi - lo).astype(np.float64)[:, None]
    h_prev, h_next = (lo - prev).astype(np.float64)[:, None], (nxt - hi).astype(np.float64)[:, None]
    slope = (y_hi - y_lo) / h
    with np.errstate(divide="ignore", invalid="ignore"):
        slope_prev, slope_next = (y_lo - y_prev) / h_prev, (y_next - y_hi) / h_next
        d_lo = np.where(has_prev, _pchip_inner(h_prev, h, slope_prev, slope),
                        np.where(has_next, _pchip_end(h, h_next, slope, slope_next), slope))
        d_hi = np.where(has_next, _pchip_inner(h, h_next, slope, slope_next),
                        np.where(has_prev, _pchip_end(h, h_prev, slope, slope_prev), slope))
    t = (d_lo + d_hi - 2 * slope) / h
    c0, c1, c2, c3 = t / h, (slope - d_lo) / h - t, d_lo, y_lo
    gap = np.repeat(np.arange(len(k)), b - a)
    s = (_gap_frames(a, b) - lo[gap]).astype(np.float64)[:, None]
    return c3[gap] + c2[gap] * s + c1[gap] * (s * s) + c0[gap] * (s * s * s)


def _pchip_inner(h_before: np.ndarray, h_after: np.ndarray, m_before: np.ndarray, m_after: np.ndarray) -> np.ndarray:
    """PCHIP derivative at an inner knot: 0 where the slopes either side differ in sign or one is 0,
    else their weighted harmonic mean (scipy's ``_find_derivatives``)."""
    flat = (np.sign(m_after) != np.sign(m_before)) | (m_after == 0) | (m_before == 0)
    w1, w2 = 2 * h_after + h_before, h_after + 2 * h_before
    return np.where(flat, 0.0, 1.0 / ((w1 / m_before + w2 / m_after) / (w1 + w2)))


def _pchip_end(h0: np.ndarray, h1: np.ndarray, m0: np.ndarray, m1: np.ndarray) -> np.ndarray:
    """PCHIP derivative at an end knot: the one-sided three-point estimate, kept shape-preserving (scipy's
    ``PchipInterpolator._edge_case``)."""
    d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    wrong_sign = np.sign(d) != np.sign(m0)
    overshoot = ~wrong_sign & (np.sign(m0) != np.sign(m1)) & (np.abs(d) > 3.0 * np.abs(m0))
    return np.where(wrong_sign, 0.0, np.where(overshoot, 3.0 * m0, d))


def gap_frames(max_gap_s: float, fps: float) -> int:
    """``max_gap_s`` as a whole number of frames at ``fps``, rounded to the nearest: a rate measured from
    timestamps (29.998 Hz) must not turn 0.2 s into 5 frames here and a 6-frame gap into 0.2001 s there."""
    return int(np.floor(max_gap_s * fps + 0.5))


def fill_gaps(motion: Motion, max_gap_s: float = 0.2) -> Motion:
    """Interpolate (shape-preserving PCHIP through the valid frames) joints that are NaN or not tracked
    over gaps of at most ``max_gap_s`` bounded by valid frames on both sides; filled frames become
    ``INFERRED``. Longer gaps and gaps at the clip's ends are left as they are and reported.

    Rotational motions: NaN root positions and NaN quaternions (hemisphere-aligned, renormalized).
    """
    if max_gap_s < 0:
        raise GaitwebError(f"max_gap_s must be >= 0, got {max_gap_s}")
    max_frames = gap_frames(max_gap_s, motion.fps)
    meta = _record(motion, f"fill_gaps {max_gap_s:g} s")
    names = motion.skeleton.names
    if motion.positions is not None:
        missing = any_last(np.isnan(motion.positions))
        if motion.tracking is not None:
            missing |= motion.tracking == NOT_TRACKED
        positions, filled, left = _fill_array(motion.positions, missing, max_frames, motion.fps, names)
        tracking = None if motion.tracking is None else motion.tracking.copy()
        if tracking is not None:
            for k, a, b in filled:
                tracking[a:b, k] = INFERRED
        result = motion.copy(positions=positions, tracking=tracking, meta=meta)
    else:
        root = motion.root_positions[:, None]
        root, filled_root, left_root = _fill_array(
            root, any_last(np.isnan(root)), max_frames, motion.fps, ["root position"]
        )
        quats = align_hemispheres(motion.rotations)
        quats, filled, left = _fill_array(quats, any_last(np.isnan(quats)), max_frames, motion.fps, names)
        quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
        filled, left = filled + filled_root, left + left_root
        result = motion.copy(root_positions=root[:, 0], rotations=quats, meta=meta)
    if filled:
        result.warnings.append(f"filled {len(filled)} gap(s) of at most {max_gap_s:g} s by interpolation")
    if left:
        shown = "; ".join(left[:6]) + (f"; … {len(left) - 6} more" if len(left) > 6 else "")
        result.warnings.append(
            f"left {len(left)} gap(s) unfilled (longer than {max_gap_s:g} s or at an end): {shown}"
        )
    return result

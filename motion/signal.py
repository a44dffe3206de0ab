"""The few signal-processing steps the motion core's everyday path needs, in numpy alone.

Why not scipy here: on the project's 2-core machine ``import scipy.signal`` costs about 2.2 CPU-seconds (it
pulls in scipy.stats, scipy.interpolate and scipy.ndimage), four times the 0.5 s that reading a BVH file and
finding its gait cycles may take in ``gaitweb motion info`` (issue 14: ≤ 1 s). Each function reproduces one
scipy call exactly — the same algorithm, not an approximation — and ``tests/test_signal.py`` checks it
against scipy on random and real signals; everything else in the project keeps using scipy.

- :func:`butter2_lowpass_filtfilt` = ``sosfiltfilt(butter(2, cutoff / nyquist, output="sos"), x, axis=0,
  padlen=padlen)``: the 2nd-order Butterworth biquad (bilinear transform with pre-warping), odd extension,
  steady-state initial conditions, forward and backward passes. The recursion is evaluated as a convolution
  with the filter's impulse response (computed to below 1e-16 of its peak) plus its free response to the
  initial state, by FFT, so no per-sample Python loop runs.
- :func:`find_peaks` = ``scipy.signal.find_peaks(x, prominence=p, distance=d)[0]``.
- :func:`moving_average` = ``scipy.ndimage.uniform_filter1d(x, size, axis=0, mode="nearest")``.
- :func:`all_last`, :func:`any_last`, :func:`norm_last` = ``x.all(axis=-1)``, ``x.any(axis=-1)``,
  ``np.linalg.norm(x, axis=-1)`` for a short last axis (xyz, a quaternion) by element-wise operations:
  numpy's reductions over a last axis of 3 cost about 100 µs on a capture's (frames, joints, 3), these 15.
- :func:`percentiles` = ``numpy.percentile(x, q, axis=-1)`` (linear method) by one sort and numpy's own
  index, weight and interpolation arithmetic, without its generic dispatch (~0.15 ms a call); only the
  sign of a zero where 0.0 and -0.0 tie can differ.
- :func:`nanmedian` = ``numpy.nanmedian(x, axis)`` by one sort (numpy's own goes through masked arrays
  below 600 samples per lane, about ten times slower on the cleaning's small per-joint columns).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

#: The impulse response is computed until it falls below this share of its largest value.
IMPULSE_TAIL = 1e-17


def butter2_coefficients(normalized_cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the digital 2nd-order Butterworth low-pass with cutoff ``normalized_cutoff`` (a share of
    Nyquist, in (0, 1)), as ``scipy.signal.butter(2, normalized_cutoff)`` designs it."""
    if not 0.0 < normalized_cutoff < 1.0:
        raise ValueError(f"normalized cutoff must be in (0, 1), not {normalized_cutoff}")
    k = math.tan(math.pi * normalized_cutoff / 2.0)
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    b = np.array([b0, 2.0 * b0, b0])
    a = np.array([1.0, 2.0 * (k * k - 1.0) * norm, (1.0 - math.sqrt(2.0) * k + k * k) * norm])
    return b, a


def _free_responses(a: np.ndarray, length: int) -> tuple[np.ndarray, np.ndarray]:
    """Outputs g0, g1 of the transposed direct-form II biquad with denominator ``a`` and no input, from the
    unit initial states (z0, z1) = (1, 0) and (0, 1); at most ``length`` samples, cut where they have decayed
    below :data:`IMPULSE_TAIL` (read-only: shared between calls, see :func:`_decays`)."""
    g0, g1 = _decays(float(a[1]), float(a[2]))
    return g0[:length], g1[:length]


@lru_cache(maxsize=32)
def _decays(a1: float, a2: float) -> tuple[np.ndarray, np.ndarray]:
    """The whole free responses of :func:`_free_responses` (both obey y[n] = -a1 y[n-1] - a2 y[n-2] from
    n = 2 on), computed once per denominator: a query's capture is filtered at the same few cutoffs
    several times, and the scalar recursion costs more than the FFT filtering itself."""
    radius = math.sqrt(abs(a2))  # of the two poles; below 1 for every Butterworth design
    length = int(math.ceil(math.log(IMPULSE_TAIL) / math.log(max(radius, 1e-3)))) + 8
    g0, g1 = np.zeros(length), np.zeros(length)
    g0[0], g1[0] = 1.0, 0.0
    g0[1], g1[1] = -a1, 1.0
    # a scalar recursion over the response's taps (about 90 for a 6 Hz cutoff at 60 fps), not over the signal
    for n in range(2, length):
        g0[n] = -a1 * g0[n - 1] - a2 * g0[n - 2]
        g1[n] = -a1 * g1[n - 1] - a2 * g1[n - 2]
    g0.flags.writeable = g1.flags.writeable = False
    return g0, g1


def _filter(x: np.ndarray, b: np.ndarray, a: np.ndarray, state: np.ndarray) -> np.ndarray:
    """``scipy.signal.sosfilt`` of the biquad (b, a) along axis 0 from the initial state ``state`` (2, ...):
    the convolution of x with the impulse response (by FFT) plus the free response to the state."""
    n = len(x)
    g0, g1 = _free_responses(a, n)
    # after an impulse the state is (b1 - a1 b0, b2 - a2 b0); the later outputs are its free response
    impulse = np.concatenate([b[:1], (b[1] - a[1] * b[0]) * g0[:-1] + (b[2] - a[2] * b[0]) * g1[:-1]])
    size = 1 << (n + len(impulse) - 1).bit_length()
    shape = (-1,) + (1,) * (x.ndim - 1)
    forced = np.fft.irfft(np.fft.rfft(x, size, axis=0) * np.fft.rfft(impulse, size).reshape(shape), size, axis=0)[:n]
    forced[:len(g0)] += g0.reshape(shape) * state[0] + g1.reshape(shape) * state[1]
    return forced


def butter2_lowpass_filtfilt(values: np.ndarray, normalized_cutoff: float, padlen: int) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass of ``values`` along axis 0, as ``scipy.signal.sosfiltfilt``
    with ``butter(2, normalized_cutoff, output="sos")`` and ``padlen`` computes it."""
    values = np.asarray(values, dtype=float)
    if padlen >= len(values):
        raise ValueError(f"padlen {padlen} must be smaller than the signal's {len(values)} samples")
    b, a = butter2_coefficients(normalized_cutoff)
    if padlen > 0:
        first, last = values[:1], values[-1:]
        extended = np.concatenate([2 * first - values[padlen:0:-1], values, 2 * last - values[-2:-padlen - 2:-1]])
    else:
        extended = values
    gain = b.sum() / a.sum()
    steady = np.array([gain - b[0], b[2] - a[2] * gain])  # the state a constant input of 1 leaves
    state = steady.reshape((2,) + (1,) * (values.ndim - 1))
    forward = _filter(extended, b, a, state * extended[:1])
    backward = _filter(forward[::-1], b, a, state * forward[-1:])[::-1]
    return backward[padlen:len(backward) - padlen] if padlen > 0 else backward


def find_peaks(x: np.ndarray, *, prominence: float, distance: float) -> np.ndarray:
    """Indices of the local maxima of the 1-D signal ``x`` (plateaus by their middle) at least ``distance``
    samples apart (higher peaks win) whose prominence is at least ``prominence``: ``scipy.signal.find_peaks``."""
    x = np.asarray(x, dtype=float)
    if len(x) < 3:
        return np.empty(0, dtype=np.intp)
    # runs of equal values; a run is a peak when both neighbouring runs are lower and it touches no edge
    starts = np.concatenate([[0], np.flatnonzero(x[1:] != x[:-1]) + 1])  # (np.r_ costs more than the search)
    ends = np.append(starts[1:] - 1, len(x) - 1)
    value = x[starts]
    inner = np.arange(1, len(starts) - 1)
    is_peak = (value[inner - 1] < value[inner]) & (value[inner + 1] < value[inner])
    peaks = (starts[inner[is_peak]] + ends[inner[is_peak]]) // 2
    if len(peaks) > 1 and distance > 1:
        peaks = peaks[_keep_by_distance(peaks, x[peaks], math.ceil(distance))]
    if len(peaks) == 0:
        return peaks.astype(np.intp)
    return peaks[peak_prominences(x, peaks) >= prominence].astype(np.intp)


def _keep_by_distance(peaks: np.ndarray, priority: np.ndarray, distance: int) -> np.ndarray:
    """Mask of the peaks kept when, from the highest down, each removes its lower neighbours nearer than
    ``distance`` (scipy's ``_select_by_peak_distance``; the same argsort, so ties break the same way)."""
    keep = np.ones(len(peaks), dtype=bool)
    if np.diff(peaks).min() >= distance:  # (peaks ascending) none is near another
        return keep
    for j in np.argsort(priority)[::-1]:
        if keep[j]:
            near = np.abs(peaks - peaks[j]) < distance
            near[j] = False
            keep &= ~near
    return keep


def peak_prominences(x: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """Prominence of each peak: its height above the higher of the lowest points on either side before the
    signal rises above the peak (or ends), as ``scipy.signal.peak_prominences`` without a window. All peaks
    at once on a (peaks, samples) grid: a walk's signal has a few dozen peaks over a few hundred samples."""
    frames = np.arange(len(x))
    height = x[peaks][:, None]
    higher = ~(x[None, :] <= height)                      # above the peak (NaN counts as above, as in scipy)
    at = peaks[:, None]
    left = np.where(higher & (frames < at), frames, -1).max(axis=1)[:, None] + 1
    right = np.where(higher & (frames > at), frames, len(x)).min(axis=1)[:, None] - 1
    left_min = np.where((frames >= left) & (frames <= at), x, np.inf).min(axis=1)
    right_min = np.where((frames >= at) & (frames <= right), x, np.inf).min(axis=1)
    return height[:, 0] - np.maximum(left_min, right_min)


def moving_average(values: np.ndarray, size: int) -> np.ndarray:
    """Mean over a window of ``size`` samples along axis 0, edges repeated: ``uniform_filter1d(values, size,
    axis=0, mode="nearest")`` (for an even size the window reaches one sample further back than forward)."""
    values = np.asarray(values, dtype=float)
    before, after = size // 2, size - size // 2 - 1
    padded = np.concatenate([np.repeat(values[:1], before, axis=0), values, np.repeat(values[-1:], after, axis=0)])
    sums = np.cumsum(padded, axis=0)
    sums = np.concatenate([np.zeros_like(sums[:1]), sums])
    return (sums[size:] - sums[:-size]) / size


def nanmedian(values: np.ndarray, axis: int = 0) -> np.ndarray:
    """Median along ``axis`` ignoring NaN, as ``np.nanmedian`` computes it (the middle value, or the mean of
    the two middle ones), NaN for an all-NaN lane and without its warning: one sort puts NaN last, then
    each lane's finite count picks its middle."""
    ordered = np.sort(values, axis=axis)
    if ordered.shape[axis] == 0:
        return np.full(np.delete(ordered.shape, axis), np.nan)
    count = np.count_nonzero(~np.isnan(ordered), axis=axis, keepdims=True)
    low = np.take_along_axis(ordered, np.maximum((count - 1) // 2, 0), axis=axis)
    high = np.take_along_axis(ordered, np.minimum(count // 2, ordered.shape[axis] - 1), axis=axis)
    return np.squeeze(np.where(count > 0, (low + high) / 2, np.nan), axis=axis)


def percentiles(values: np.ndarray, q: list[float]) -> np.ndarray:
    """``np.percentile(values, q, axis=-1)``, shape (len(q), ...): the sorted lane's two neighbouring order
    statistics of the virtual index (n − 1)·q/100, interpolated as numpy's ``_lerp`` does (from the upper
    one when the weight is ≥ ½); a lane holding NaN gives NaN. Where 0.0 and -0.0 tie, the zero's sign may
    differ from numpy's (it partitions, this sorts)."""
    ordered = np.sort(values, axis=-1)
    n = ordered.shape[-1]
    virtual = (n - 1) * np.true_divide(q, 100)
    below = np.floor(virtual)
    above = below + 1
    top = virtual >= n - 1
    below[top] = above[top] = -1
    below, above = below.astype(np.intp), above.astype(np.intp)
    weight = virtual - below
    a, b = np.moveaxis(ordered[..., below], -1, 0), np.moveaxis(ordered[..., above], -1, 0)
    weight = weight.reshape(weight.shape + (1,) * (a.ndim - 1))
    diff = b - a
    out = np.where(weight >= 0.5, b - diff * (1 - weight), a + diff * weight)
    return np.where(np.isnan(ordered[..., -1]), np.nan, out)


def all_last(mask: np.ndarray) -> np.ndarray:
    """``mask.all(axis=-1)`` by element-wise ands over the (short) last axis."""
    out = mask[..., 0].copy()
    for k in range(1, mask.shape[-1]):
        out &= mask[..., k]
    return out


def any_last(mask: np.ndarray) -> np.ndarray:
    """``mask.any(axis=-1)`` by element-wise ors over the (short) last axis."""
    out = mask[..., 0].copy()
    for k in range(1, mask.shape[-1]):
        out |= mask[..., k]
    return out


def norm_last(vectors: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(vectors, axis=-1)``: the squares summed in numpy's order (first to last), then the root."""
    total = vectors[..., 0] * vectors[..., 0]
    for k in range(1, vectors.shape[-1]):
        total = total + vectors[..., k] * vectors[..., k]
    return np.sqrt(total)

"""Lidar range noise as a pure function of (robot key, scan counter, bin): counter-based standard normal draws.

An env draws one 63-bit key per episode from its generator and numbers its scans; the noise of scan ``c`` is
the ``c``-th row of that key's stream, the same numbers whichever way the scans are batched: a vector env
computes the noise of all its robots in one compiled call instead of one generator call per robot (~4 us each)
and still equals N single envs bit for bit.

The stream of a scan: 64-bit words ``SplitMix64(base + k * golden)``, k = 1, 2, ... (the finaliser of Steele,
Lea and Flood 2014; ``base`` hashes the key and the counter). Each word gives one standard normal by Marsaglia
and Tsang's ziggurat (2000; 128 layers), its layer from the low 7 bits and its value from the high 32 (separate
bits: Doornik 2005); the few draws outside a layer's box take more words.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53
_R = 3.442619855899
"""Start [sigma] of the ziggurat's tail (128 layers)."""


def _ziggurat_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Marsaglia and Tsang's 128-layer tables (kn: box limits of |value| in 2**31 units; wn: scales; fn: the
    density at the layer edges)."""
    m1 = 2147483648.0
    dn = tn = _R
    vn = 9.91256303526217e-3
    kn, wn, fn = np.zeros(128, np.int64), np.zeros(128), np.zeros(128)
    q = vn / math.exp(-0.5 * dn * dn)
    kn[0], kn[1] = int((dn / q) * m1), 0
    wn[0], wn[127] = q / m1, dn / m1
    fn[0], fn[127] = 1.0, math.exp(-0.5 * dn * dn)
    for i in range(126, 0, -1):
        dn = math.sqrt(-2.0 * math.log(vn / dn + math.exp(-0.5 * dn * dn)))
        kn[i + 1] = int((dn / tn) * m1)
        tn = dn
        fn[i] = math.exp(-0.5 * dn * dn)
        wn[i] = dn / m1
    return kn, wn, fn


_KN, _WN, _FN = _ziggurat_tables()


@njit(cache=True)
def _mix(z):
    """The SplitMix64 finaliser of the uint64 ``z``."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def _unit(word):
    """A uniform in (0, 1] from a 64-bit word."""
    return (float(word >> np.uint64(11)) + 1.0) * _TO_UNIT


@njit(cache=True)
def scan_noise(keys, counters, out) -> None:
    """Fill ``out`` (R, B) float32 with standard normal draws: row ``r`` is scan ``counters[r]`` (int64 >= 0)
    of the robot keyed ``keys[r]`` (int64 >= 0)."""
    kn, wn, fn = _KN, _WN, _FN  # compile-time constants
    for r in range(out.shape[0]):
        base = _mix(np.uint64(keys[r]) ^ _mix(np.uint64(counters[r]) * _GOLDEN + _GOLDEN))
        k = np.uint64(0)
        for j in range(out.shape[1]):
            while True:
                k += np.uint64(1)
                word = _mix(base + k * _GOLDEN)
                layer = np.int64(word & np.uint64(127))
                hz = np.int64(np.int32(np.uint32(word >> np.uint64(32))))
                x = hz * wn[layer]
                if abs(hz) < kn[layer]:
                    break
                if layer == 0:  # the tail beyond _R
                    while True:
                        k += np.uint64(2)
                        t = -math.log(_unit(_mix(base + (k - np.uint64(1)) * _GOLDEN))) / _R
                        y = -math.log(_unit(_mix(base + k * _GOLDEN)))
                        if y + y >= t * t:
                            break
                    x = _R + t if hz > 0 else -_R - t
                    break
                k += np.uint64(1)
                u = _unit(_mix(base + k * _GOLDEN))
                if fn[layer] + u * (fn[layer - 1] - fn[layer]) < math.exp(-0.5 * x * x):
                    break
            out[r, j] = x


def draw_key(rng: np.random.Generator) -> int:
    """A new noise key (an int in [0, 2**63 - 1)) from ``rng``."""
    return int(rng.integers(0, 2**63 - 1))

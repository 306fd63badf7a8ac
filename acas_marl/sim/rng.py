"""NumPy's seeded PCG64 streams, compiled: the generators ``reset(seed=s)`` creates, for many seeds.

``AcasParallelEnv.reset(seed=s)`` draws its encounter from
``gymnasium.utils.seeding.np_random(s)``, i.e. ``numpy.random.Generator(PCG64(SeedSequence(s)))``.
Building one such generator costs ~25 us in NumPy (``SeedSequence`` hashes in Python-level code),
more than flying the encounter; a Monte-Carlo run of 10^6 encounters would spend most of its time
there. This module computes the same streams with numba: :func:`seed_states` gives each seed's
PCG64 state exactly as NumPy seeds it, and the ``next_*`` functions draw from a state the way
NumPy's ``Generator`` does, bit for bit (tests/test_rng.py compares them with NumPy on thousands
of seeds):

* ``next_double``: ``Generator.random()``, ``(next_uint64 >> 11) * 2**-53``;
* ``uniform``: ``Generator.uniform(low, high)``, ``low + (high - low) * next_double``;
* ``integers``: ``Generator.integers(n)`` for ``1 <= n <= 2**32`` (Lemire's method on the
  bit generator's buffered 32-bit draws, which is what NumPy does below 2**32).

A state is a row of six ``uint64``: the 128-bit LCG state (high, low word), its increment (high,
low), and the buffered-32-bit flag and value of NumPy's ``PCG64``.

References: O'Neill, *PCG: A family of simple fast space-efficient statistically good algorithms
for random number generation* (2014); NumPy's ``SeedSequence`` (``numpy/random/bit_generator.pyx``)
and ``pcg64.h``.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["STATE_WORDS", "integers", "next_double", "next_uint64", "seed_states", "uniform"]

#: uint64 words per generator state.
STATE_WORDS = 6

_M32 = np.uint64(0xFFFFFFFF)
# SeedSequence's hash constants
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_MULT_L = np.uint64(0xCA01F9DD)
_MIX_MULT_R = np.uint64(0x4973F715)
_XSHIFT = np.uint64(16)
_POOL = 4
# PCG64's 128-bit multiplier, high and low word
_MUL_HI = np.uint64(2549297995355413924)
_MUL_LO = np.uint64(4865540595714422341)
_S32 = np.uint64(32)
_S64M = np.uint64(63)
_ONE = np.uint64(1)
_ZERO = np.uint64(0)
_DOUBLE = 1.0 / 9007199254740992.0


@numba.njit(cache=True, inline="always")
def _hashmix(value: np.uint64, hc: np.ndarray) -> np.uint64:
    value = (value ^ hc[0]) & _M32
    hc[0] = (hc[0] * _MULT_A) & _M32
    value = (value * hc[0]) & _M32
    return value ^ (value >> _XSHIFT)


@numba.njit(cache=True, inline="always")
def _mix(x: np.uint64, y: np.uint64) -> np.uint64:
    r = ((_MIX_MULT_L * x) - (_MIX_MULT_R * y)) & _M32
    return r ^ (r >> _XSHIFT)


@numba.njit(cache=True, inline="always")
def _mulhi(a: np.uint64, b: np.uint64) -> np.uint64:
    """High 64 bits of the 128-bit product of two uint64."""
    a_lo = a & _M32
    a_hi = a >> _S32
    b_lo = b & _M32
    b_hi = b >> _S32
    ll = a_lo * b_lo
    lh = a_lo * b_hi
    hl = a_hi * b_lo
    hh = a_hi * b_hi
    mid = (ll >> _S32) + (lh & _M32) + (hl & _M32)
    return hh + (lh >> _S32) + (hl >> _S32) + (mid >> _S32)


@numba.njit(cache=True, inline="always")
def _step(st: np.ndarray) -> None:
    """state = state * MULT + inc (mod 2**128), in place on a state row."""
    s_hi, s_lo, i_hi, i_lo = st[0], st[1], st[2], st[3]
    lo = s_lo * _MUL_LO
    hi = _mulhi(s_lo, _MUL_LO) + s_hi * _MUL_LO + s_lo * _MUL_HI
    new_lo = lo + i_lo
    carry = _ONE if new_lo < lo else _ZERO
    st[0] = hi + i_hi + carry
    st[1] = new_lo


@numba.njit(cache=True)
def _seed_one(seed: np.uint64, out: np.ndarray) -> None:
    # SeedSequence(seed): entropy as little-endian 32-bit words ([0] for 0), mixed into 4 words
    n_words = 1 if seed <= _M32 else 2
    entropy = np.zeros(2, dtype=np.uint64)
    entropy[0] = seed & _M32
    entropy[1] = seed >> _S32
    hc = np.empty(1, dtype=np.uint64)
    hc[0] = _INIT_A
    pool = np.empty(_POOL, dtype=np.uint64)
    for i in range(_POOL):
        pool[i] = _hashmix(entropy[i] if i < n_words else _ZERO, hc)
    for i_src in range(_POOL):
        for i_dst in range(_POOL):
            if i_src != i_dst:
                pool[i_dst] = _mix(pool[i_dst], _hashmix(pool[i_src], hc))
    # generate_state(4, uint64): 8 words of 32 bits, pairs read little-endian
    words = np.empty(8, dtype=np.uint64)
    h = _INIT_B
    for i in range(8):
        v = (pool[i % _POOL] ^ h) & _M32
        h = (h * _MULT_B) & _M32
        v = (v * h) & _M32
        words[i] = v ^ (v >> _XSHIFT)
    vals = np.empty(4, dtype=np.uint64)
    for k in range(4):
        vals[k] = words[2 * k] | (words[2 * k + 1] << _S32)
    # pcg64_set_seed(seed = vals[0:2], inc = vals[2:4]); srandom: state 0, inc = 2 inc + 1,
    # step, state += seed, step
    out[0] = _ZERO
    out[1] = _ZERO
    out[2] = (vals[2] << _ONE) | (vals[3] >> _S64M)
    out[3] = (vals[3] << _ONE) | _ONE
    _step(out)
    lo = out[1] + vals[1]
    carry = _ONE if lo < out[1] else _ZERO
    out[0] = out[0] + vals[0] + carry
    out[1] = lo
    _step(out)
    out[4] = _ZERO  # has_uint32
    out[5] = _ZERO  # uinteger


@numba.njit(cache=True)
def _seed_all(seeds: np.ndarray, out: np.ndarray) -> None:
    for k in range(seeds.shape[0]):
        _seed_one(np.uint64(seeds[k]), out[k])


def seed_states(seeds: np.ndarray) -> np.ndarray:
    """The PCG64 state of ``numpy.random.PCG64(numpy.random.SeedSequence(s))`` for each seed.

    Args:
        seeds: non-negative integer seeds below 2**63, shape (n,).

    Returns:
        States, shape (n, :data:`STATE_WORDS`) uint64.

    Raises:
        ValueError: a seed is negative.
    """
    seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
    if seeds.size and int(seeds.min()) < 0:
        raise ValueError(f"seeds must be non-negative, got {int(seeds.min())}")
    out = np.empty((seeds.shape[0], STATE_WORDS), dtype=np.uint64)
    _seed_all(seeds, out)
    return out


@numba.njit(cache=True, inline="always")
def next_uint64(st: np.ndarray) -> np.uint64:
    """The next 64-bit output of a state row (PCG64's XSL-RR), advancing it."""
    _step(st)
    hi = st[0]
    x = hi ^ st[1]
    rot = hi >> np.uint64(58)
    return (x >> rot) | (x << ((np.uint64(64) - rot) & _S64M))


@numba.njit(cache=True, inline="always")
def _next_uint32(st: np.ndarray) -> np.uint64:
    if st[4] != _ZERO:
        st[4] = _ZERO
        return st[5]
    v = next_uint64(st)
    st[4] = _ONE
    st[5] = v >> _S32
    return v & _M32


@numba.njit(cache=True, inline="always")
def next_double(st: np.ndarray) -> float:
    """``Generator.random()``: a double in [0, 1)."""
    return float(next_uint64(st) >> np.uint64(11)) * _DOUBLE


@numba.njit(cache=True, inline="always")
def uniform(st: np.ndarray, low: float, high: float) -> float:
    """``Generator.uniform(low, high)``."""
    return low + (high - low) * next_double(st)


@numba.njit(cache=True, inline="always")
def integers(st: np.ndarray, n: int) -> np.int64:
    """``Generator.integers(n)`` for ``1 <= n <= 2**32``: Lemire's bounded draw on 32 bits."""
    rng = np.uint64(n - 1)
    if rng == _ZERO:
        return np.int64(0)
    if rng == _M32:
        return np.int64(_next_uint32(st))
    excl = rng + _ONE
    m = _next_uint32(st) * excl
    left = m & _M32
    if left < excl:
        threshold = (_M32 - rng) % excl
        while left < threshold:
            m = _next_uint32(st) * excl
            left = m & _M32
    return np.int64(m >> _S32)

"""Counter-based random numbers shared by the numba kernels and their numpy twins.

A uniform is a hash (splitmix64 finaliser) of (stream key, index); normals and unit-disk
points are read from fixed seeded tables at hashed offsets. Results depend only on the seed,
the cycle, the stream and the index, never on thread scheduling.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: normals table: 2**16 float32 (256 KiB, stays in L2) plus a pad so a particle block
#: never wraps; each block of particles reads its normals at a hashed offset
NORMAL_TABLE_BITS = 16
NORMAL_TABLE_SIZE = 1 << NORMAL_TABLE_BITS
NORMAL_TABLE_PAD = 64  # 4 normals x 16 particles (kernels.PARTICLE_BLOCK)

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_TABLE_MASK = np.uint64(NORMAL_TABLE_SIZE - 1)
#: table of points uniform in the unit disk (birth velocity prior)
DISK_TABLE_BITS = 15  # 256 KiB: stays in L2
DISK_TABLE_SIZE = 1 << DISK_TABLE_BITS
_DISK_MASK = np.uint64(DISK_TABLE_SIZE - 1)
_INV53 = 1.0 / 9007199254740992.0
_MASK64 = (1 << 64) - 1


def make_normal_table(seed: int) -> np.ndarray:
    """(NORMAL_TABLE_SIZE + NORMAL_TABLE_PAD,) float32 standard normals from ``seed``."""
    rng = np.random.Generator(np.random.PCG64(seed))
    return rng.standard_normal(NORMAL_TABLE_SIZE + NORMAL_TABLE_PAD).astype(np.float32)


def make_disk_table(seed: int) -> np.ndarray:
    """(DISK_TABLE_SIZE, 2) float32 points uniform in the unit disk from ``seed``."""
    rng = np.random.Generator(np.random.PCG64(seed + 0x5EED))
    rad = np.sqrt(rng.random(DISK_TABLE_SIZE))
    ang = 2.0 * np.pi * rng.random(DISK_TABLE_SIZE)
    return np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1).astype(np.float32)


def stream_key(seed: int, cycle: int, stream: int) -> np.uint64:
    """The 64-bit key of one random stream of one cycle (used by kernels and twins): uint64
    arithmetic modulo 2**64, in Python ints (numpy scalars need an errstate context per
    call, which cost about 0.3 ms a cycle)."""
    k = int(seed) * int(_GOLDEN) + int(cycle) * int(_M1) + int(stream) * int(_M2)
    return np.uint64(_mix64_py(k & _MASK64))


def counter_uniform_scalar(key: np.uint64, index: int = 0) -> float:
    """The uniform in [0, 1) of (key, index), as the kernels compute it."""
    h = int(key) ^ ((index * int(_GOLDEN)) & _MASK64)
    return float(_mix64_py(h) >> 11) * _INV53


def _mix64_py(x: int) -> int:
    m = _MASK64
    x &= m
    x ^= x >> 30
    x = (x * 0xBF58476D1CE4E5B9) & m
    x ^= x >> 27
    x = (x * 0x94D049BB133111EB) & m
    x ^= x >> 31
    return x


@njit(cache=True, inline="always")
def _mix64(x):  # type: ignore[no-untyped-def]
    x ^= x >> _S30
    x *= _M1
    x ^= x >> _S27
    x *= _M2
    x ^= x >> _S31
    return x


@njit(cache=True, inline="always")
def _hash(key, index):  # type: ignore[no-untyped-def]
    return _mix64(key ^ (np.uint64(index) * _GOLDEN))


@njit(cache=True, inline="always")
def _uniform(key, index):  # type: ignore[no-untyped-def]
    return float(_hash(key, index) >> _S11) * _INV53

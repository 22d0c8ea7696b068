"""MS5837-30BA arithmetic, pure: PROM CRC4 and the datasheet's first- and second-order compensation.

Integer math as the TE datasheet defines it (MS5837-30BA rev C2, "Pressure and temperature
calculation" and "Second order temperature compensation"). Divisions by powers of two are
arithmetic shifts, i.e. they round towards −∞: that is what reproduces the datasheet's worked
example (dT = −5962 → TEMP = 1981, SENS = 1145816755, P = 39998); C-style truncation would give
TEMP = 1982. (The example's printed OFF, 2381326464, is a misprint of 2381323464: the other values
only follow from the latter.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = [
    "Calibration",
    "Compensated",
    "compensate",
    "crc4",
    "first_order",
]


def crc4(words: Sequence[int]) -> int:
    """The PROM's 4-bit CRC over words C0..C6 (C0's top nibble, the CRC itself, taken as 0).

    Args:
        words: the seven 16-bit PROM words C0..C6 as read.
    """
    prom = [words[0] & 0x0FFF, *[w & 0xFFFF for w in words[1:7]], 0]
    rem = 0
    for i in range(16):
        rem ^= (prom[i >> 1] & 0x00FF) if i % 2 else (prom[i >> 1] >> 8)
        for _ in range(8):
            rem = ((rem << 1) ^ 0x3000) if rem & 0x8000 else (rem << 1)
            rem &= 0xFFFF
    return (rem >> 12) & 0x000F


@dataclass(frozen=True, slots=True)
class Calibration:
    """The factory coefficients C1..C6 (and C0's CRC and version) of one sensor."""

    c: tuple[int, int, int, int, int, int, int]

    @classmethod
    def from_prom(cls, words: Sequence[int]) -> Calibration:
        """Check and wrap the PROM words C0..C6.

        Raises:
            ValueError: wrong word count or a CRC mismatch (a bad read, or not an MS5837).
        """
        if len(words) != 7:
            msg = f"expected 7 PROM words, got {len(words)}"
            raise ValueError(msg)
        stored = (words[0] >> 12) & 0xF
        computed = crc4(words)
        if stored != computed:
            msg = f"PROM CRC mismatch: stored {stored:#x}, computed {computed:#x}"
            raise ValueError(msg)
        w = tuple(int(x) & 0xFFFF for x in words)
        return cls((w[0], w[1], w[2], w[3], w[4], w[5], w[6]))

    @property
    def version(self) -> int:
        """Sensor version, (C0 >> 5) & 0x7F (0x1A: 30BA26)."""
        return (self.c[0] >> 5) & 0x7F


@dataclass(frozen=True, slots=True)
class Compensated:
    """One conversion's result.

    Attributes:
        temp_cdeg: temperature, 0.01 °C.
        pressure_dmbar: pressure, 0.1 mbar (= 10 Pa).
    """

    temp_cdeg: int
    pressure_dmbar: int

    @property
    def temperature_c(self) -> float:
        """Temperature, °C."""
        return self.temp_cdeg / 100.0

    @property
    def pressure_pa(self) -> float:
        """Absolute pressure, Pa."""
        return self.pressure_dmbar * 10.0


def _first(cal: Calibration, d1: int, d2: int) -> tuple[int, int, int, int]:
    c = cal.c
    dt = d2 - (c[5] << 8)
    temp = 2000 + ((dt * c[6]) >> 23)
    off = (c[2] << 16) + ((c[4] * dt) >> 7)
    sens = (c[1] << 15) + ((c[3] * dt) >> 8)
    return dt, temp, off, sens


def first_order(cal: Calibration, d1: int, d2: int) -> Compensated:
    """First-order compensation only (the datasheet's worked example checks this)."""
    _, temp, off, sens = _first(cal, d1, d2)
    return Compensated(temp, (((d1 * sens) >> 21) - off) >> 13)


def compensate(cal: Calibration, d1: int, d2: int) -> Compensated:
    """First- and second-order compensation of raw ADC values ``d1`` (pressure), ``d2`` (temp).

    Second order, 30BA: below 20 °C ``Ti = 3·dT²/2³³``, ``OFFi = 3·(TEMP−2000)²/2``,
    ``SENSi = 5·(TEMP−2000)²/8``, and below −15 °C additionally ``OFFi += 7·(TEMP+1500)²``,
    ``SENSi += 4·(TEMP+1500)²``; at or above 20 °C ``Ti = 2·dT²/2³⁷``,
    ``OFFi = (TEMP−2000)²/16``, ``SENSi = 0``. Then ``TEMP2 = TEMP − Ti``,
    ``P2 = (D1·(SENS−SENSi)/2²¹ − (OFF−OFFi))/2¹³``.
    """
    dt, temp, off, sens = _first(cal, d1, d2)
    cold = temp - 2000
    if temp < 2000:
        ti = (3 * dt * dt) >> 33
        offi = (3 * cold * cold) >> 1
        sensi = (5 * cold * cold) >> 3
        if temp < -1500:
            very = temp + 1500
            offi += 7 * very * very
            sensi += 4 * very * very
    else:
        ti = (2 * dt * dt) >> 37
        offi = (cold * cold) >> 4
        sensi = 0
    off2 = off - offi
    sens2 = sens - sensi
    return Compensated(temp - ti, (((d1 * sens2) >> 21) - off2) >> 13)

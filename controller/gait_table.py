"""The gait table: gaits as data, in the integer phase form of OpenSHC's ``gait.yaml``.

A gait is ``stance_phase``, ``swing_phase`` (the cycle lasts ``period = stance_phase + swing_phase``
units), ``phase_offset`` (units) and per leg an ``offset_multiplier`` (legs in LEG_NAMES order: LF LM LR
RF RM RR). Derived: the duty factor ``beta = stance_phase / period`` and each leg's phase offset
``offset_l = (offset_multiplier_l * phase_offset mod period) / period``. With the global gait phase
``Phi`` the leg's phase is ``phi_l = frac(Phi + offset_l)``; the leg's swing window is
``beta <= phi_l < 1``, so leg ``l`` swings while ``Phi`` is in ``[beta - offset_l, 1 - offset_l)``
(mod 1): a larger offset swings earlier in the cycle.

The one table of the gaits: the CasADi gait stage (:mod:`controller.gait`) selects its constants by the
``gait`` input, the interface takes the number of gaits from it, and docs/walking.md lists it.
This module is data only (no CasADi, no imports of the controller).
"""
from __future__ import annotations

from dataclasses import dataclass

#: the legs in the controller's order (controller.description.LEG_NAMES)
LEG_ORDER = ("LF", "LM", "LR", "RF", "RM", "RR")


@dataclass(frozen=True)
class Gait:
    """One row of the gait table (OpenSHC integer form)."""

    name: str
    stance_phase: int
    swing_phase: int
    phase_offset: int
    offset_multiplier: tuple[int, int, int, int, int, int]  # per leg, LEG_ORDER

    @property
    def period(self) -> int:
        """Length of the cycle in phase units."""
        return self.stance_phase + self.swing_phase

    @property
    def duty_factor(self) -> float:
        """beta: the fraction of the cycle a leg is in its stance window."""
        return self.stance_phase / self.period

    @property
    def offsets(self) -> tuple[float, ...]:
        """Per leg (LEG_ORDER) the phase offset in [0, 1)."""
        return tuple((m * self.phase_offset % self.period) / self.period for m in self.offset_multiplier)

    def swing_start(self, leg: int) -> float:
        """The global phase Phi in [0, 1) at which leg ``leg``'s swing window begins."""
        return (self.stance_phase - m_units(self, leg)) % self.period / self.period

    def in_swing_window(self, leg: int, phase: float) -> bool:
        """True if leg ``leg`` is in its swing window at the global phase ``phase`` (closed form)."""
        phi = (phase + self.offsets[leg]) % 1.0
        return phi >= self.duty_factor


def m_units(gait: Gait, leg: int) -> int:
    """Leg ``leg``'s phase offset in phase units (0 <= . < period)."""
    return gait.offset_multiplier[leg] * gait.phase_offset % gait.period


#: tripod: LF, RM, LR (multiplier 0) alternate with RF, LM, RR (multiplier 1); half a cycle apart
TRIPOD = Gait("tripod", 2, 2, 2, (0, 1, 0, 1, 0, 1))
#: ripple: on each side rear, middle, front in turn (back to front), the right side half a cycle after
#: the left; two legs swing at any time, overlapping by half a swing
RIPPLE = Gait("ripple", 4, 2, 1, (0, 2, 4, 3, 5, 1))
#: wave: one leg at a time, LR LM LF then RR RM RF (back to front on each side, sides half a cycle apart)
WAVE = Gait("wave", 10, 2, 2, (3, 4, 5, 0, 1, 2))

GAITS: tuple[Gait, ...] = (TRIPOD, RIPPLE, WAVE)
N_GAITS = len(GAITS)

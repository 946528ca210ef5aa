"""The lowest instability of any kind (Eq. 10 counts every root): the rule a flutter margin and a clearance use."""

from __future__ import annotations


def lowest_instability(q_f: float | None, divergence_q: float | None) -> tuple[float | None, str | None]:
    """``(q_inst, kind)``: the lower of the flutter point (``kind`` 'flutter', omega > 0) and the lowest
    zero-frequency crossing (``kind`` 'divergence': static divergence, a rigid-body or roll-subsidence root
    destabilised by feedback, a control reversal); ``(None, None)`` when neither is in the range."""
    if q_f is None and divergence_q is None:
        return None, None
    if divergence_q is None or (q_f is not None and q_f <= divergence_q):
        return q_f, "flutter"
    return divergence_q, "divergence"


class LowestInstability:
    """``q_inst`` and ``kind`` of a result with ``q_f`` and ``divergence_q`` (state space or exact)."""

    q_f: float | None
    divergence_q: float | None

    @property
    def q_inst(self) -> float | None:
        """The lowest instability of any kind (Eq. 10 counts every root): ``min(q_f, divergence_q)``."""
        return lowest_instability(self.q_f, self.divergence_q)[0]

    @property
    def kind(self) -> str | None:
        """What the lowest instability is: 'flutter' (omega > 0), 'divergence' (omega = 0) or None."""
        return lowest_instability(self.q_f, self.divergence_q)[1]

"""The proof level of the certificate: robust stability and every magnitude spec over the whole
parameter box and every frequency, not samples (:func:`prove`).

- :mod:`~.intervals`: vectorised interval arithmetic with outward rounding;
- :mod:`~.enclose`: the plant's coefficients enclosed over boxes of its parameters;
- :mod:`~.charts`: the closed loop at s = jω over boxes, in a low and a high frequency chart;
- :mod:`~.search`: best-first branch and bound, and its budget (:class:`ProofOptions`);
- :mod:`~.stability`: zero exclusion; :mod:`~.magnitude`: the magnitude specs;
- :mod:`~.prove`: :func:`prove`; :mod:`~.verdicts`: what a proof says.
"""

from tuner.certificate.proof.prove import prove
from tuner.certificate.proof.search import ProofOptions
from tuner.certificate.proof.verdicts import PROVEN, REFUTED, UNDECIDED, Proof, ProofResult

__all__ = ["PROVEN", "REFUTED", "UNDECIDED", "Proof", "ProofOptions", "ProofResult", "prove"]

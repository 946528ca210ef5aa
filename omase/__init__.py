"""omase: aeroservoelastic design with analytic sensitivities of flutter and stability margins.

Implements M. Karpel's first-order state-space ASE model and the exact derivatives of flutter
dynamic pressure, flutter frequency, gain margins and phase margins (J. Aircraft).
"""

__version__ = "0.1.0"

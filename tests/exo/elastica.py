"""Reference solution of the inextensible elastica, independent of exosim's beam.

A straight cantilever of length L, clamped at the origin along +x, carries a dead
tip force P at angle γ and a tip moment m. With φ(s) the tangent angle, moment
balance gives EI·φ'' = P·sin(φ − γ), whose first integral is

    φ'(φ)² = (m/EI)² + (2P/EI)·[cos(φ_L − γ) − cos(φ − γ)].

While φ grows monotonically (0 ≤ φ_L < γ), arc length and tip position are
quadratures over φ: L = ∫dφ/φ', x_L = ∫cos φ dφ/φ', y_L = ∫sin φ dφ/φ'; φ_L is
the root of the first. The endpoint singularity (m = 0) is removed by φ = φ_L − u².

"""

import math

from scipy.integrate import quad
from scipy.optimize import brentq


def _integrals(phi_tip, P, gamma, m, EI):
    def integrand(u, f):
        # cos(φ_L − γ) − cos(φ − γ) = −2·sin((φ_L + φ)/2 − γ)·sin(u²/2), stable near u = 0
        phi = phi_tip - u * u
        lean = -2 * math.sin((phi_tip + phi) / 2 - gamma)
        if m == 0.0:  # divide the u out analytically: sin(u²/2)/u² → 1/2
            ratio = math.sin(u * u / 2) / (u * u) if u > 0 else 0.5
            return 2 * f(phi) / math.sqrt(2 * P / EI * lean * ratio)
        return 2 * u * f(phi) / math.sqrt((m / EI) ** 2 + 2 * P / EI * lean * math.sin(u * u / 2))

    def integrate(f):
        return quad(integrand, 0.0, math.sqrt(phi_tip), args=(f,), epsabs=1e-14, epsrel=1e-13)[0]

    return integrate(lambda p: 1.0), integrate(math.cos), integrate(math.sin)


def elastica_tip(length, EI, force_magnitude, force_angle, moment=0.0):
    """Tip (x, y, angle) of the cantilever elastica, for 0 < φ_L < force_angle."""
    target = length

    def excess(phi_tip):
        return _integrals(phi_tip, force_magnitude, force_angle, moment, EI)[0] - target

    # L(φ_L) grows without bound as φ_L → γ: approach γ until the length is passed.
    limit = force_angle if force_magnitude > 0 else 4 * math.pi
    upper = limit / 2
    while excess(upper) < 0:
        upper = (upper + limit) / 2
    phi_tip = brentq(excess, 1e-9, upper, xtol=1e-14, rtol=1e-14)
    _, x, y = _integrals(phi_tip, force_magnitude, force_angle, moment, EI)
    return x, y, phi_tip

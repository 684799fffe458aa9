"""The thesis's hand-derived closed forms, typed in NumPy: oracles for the tests only.

Everything here is independent of jaxsnake (no autodiff): the formulas are copied from the
thesis, with one printed typo corrected (see `lambda_dots`). Arguments are floats or NumPy
arrays; `c` is the tuple (c1, c2, c4, c6, c7) of conserved momenta (2.30).

Checked symbolically (sympy, by solving (2.31)–(2.35) and the Euler–Lagrange equations of
(2.8) exactly) at random parameters, states and c's: (2.38)–(2.41), (2.44) and (2.45) as
printed agree with the exact solution to rounding; (2.42) as printed has the wrong overall
sign.
"""

import numpy as np

sin, cos, tan = np.sin, np.cos, np.tan


def csc(z):
    return 1.0 / np.sin(z)


def cot(z):
    return np.cos(z) / np.sin(z)


def mass_matrix_227(m, r, J0, J1, theta, phi):
    """The thesis's aᵢⱼ (2.27), the Hessian ∂²L₁/∂q̇² of (2.8) in the order (2.9).

    (2.26) writes L₁ = Σ aᵢⱼ q̇ᵢq̇ⱼ without the factor ½; the matrix printed in (2.27) (with
    m, m r², 2J₁ on the diagonal) is the Hessian, L₁ = ½ Σ aᵢⱼ q̇ᵢq̇ⱼ."""
    sp, sm, cp, cm = sin(theta + phi), sin(theta - phi), cos(theta + phi), cos(theta - phi)
    rc = r * cos(phi)
    return np.array(
        [
            [m, 0, 0, 0, 0, -sp, -sm],
            [0, m, 0, 0, 0, cp, cm],
            [0, 0, m * r**2, J0, 0, -rc, rc],
            [0, 0, J0, J0, 0, 0, 0],
            [0, 0, 0, 0, 2 * J1, 0, 0],
            [-sp, cp, -rc, 0, 0, 0, 0],
            [-sm, cm, rc, 0, 0, 0, 0],
        ],
        dtype=float,
    )


def det_mass_matrix(m, r, J0, J1, phi):
    """det a = 8 J₀J₁ cos²φ (m r² − J₀ sin²φ) (derived symbolically from (2.27)): zero at
    sin²φ = m r²/J₀ (φ = ±60° for (2.25), simple zero) and at φ = ±90° (double zero)."""
    return 8 * J0 * J1 * cos(phi) ** 2 * (m * r**2 - J0 * sin(phi) ** 2)


def constraints_22_23(r, q, qdot):
    """(G₁, G₂) of (2.2)–(2.3) from q = (x, y, θ, ψ, φ, …) and q̇ of the same layout."""
    theta, phi = q[..., 2], q[..., 4]
    xd, yd, thd = qdot[..., 0], qdot[..., 1], qdot[..., 2]
    G1 = -sin(theta + phi) * xd + cos(theta + phi) * yd - r * cos(phi) * thd
    G2 = -sin(theta - phi) * xd + cos(theta - phi) * yd + r * cos(phi) * thd
    return G1, G2


def momenta_231_237(m, r, J0, J1, q, qdot):
    """(p₁, …, p₇) of (2.31)–(2.37)."""
    theta, phi = q[..., 2], q[..., 4]
    xd, yd, thd, psd, phd, l1d, l2d = (qdot[..., i] for i in range(7))
    G1, G2 = constraints_22_23(r, q, qdot)
    p1 = m * xd - sin(theta + phi) * l1d - sin(theta - phi) * l2d
    p2 = m * yd + cos(theta + phi) * l1d + cos(theta - phi) * l2d
    p3 = m * r**2 * thd + J0 * psd + r * cos(phi) * (l2d - l1d)
    p4 = J0 * (thd + psd)
    p5 = 2 * J1 * phd
    return np.stack([p1, p2, p3, p4, p5, G1, G2], axis=-1)


def lambda_dots(m, r, c, theta, phi, thetadot):
    """λ̇₁ (2.41) and λ̇₂ (2.42, sign corrected).

    (2.42) is printed as λ̇₂ = −csc²2φ {sin 2φ [cos(θ+φ)c₁ + sin(θ+φ)c₂] + m[cos 2φ c₆ − c₇
    + 2r cos³φ θ̇]}; solving (2.31)–(2.35) exactly gives the same expression with a plus
    sign in front (the symbolic solution equals minus the printed one identically). The
    thesis's (2.16), the same formula, has the same typo.
    """
    c1, c2, _, c6, c7 = c
    s2 = sin(2 * phi)
    k = m * (2 * r * cos(phi) ** 3 * thetadot)
    l1 = -(csc(2 * phi) ** 2) * (
        s2 * (cos(theta - phi) * c1 + sin(theta - phi) * c2) + m * (c6 - cos(2 * phi) * c7) + k
    )
    l2 = +(csc(2 * phi) ** 2) * (
        s2 * (cos(theta + phi) * c1 + sin(theta + phi) * c2) + m * (cos(2 * phi) * c6 - c7) + k
    )
    return l1, l2


def velocities_238_242(m, r, J0, c, theta, phi, thetadot):
    """(ẋ, ẏ, ψ̇, λ̇₁, λ̇₂) of (2.38)–(2.42) ((2.42) sign-corrected, see `lambda_dots`)."""
    _, _, c4, c6, c7 = c
    xd = -csc(2 * phi) * (
        cos(theta - phi) * c6 - cos(theta + phi) * c7 + 2 * r * cos(theta) * cos(phi) ** 2 * thetadot
    )
    yd = -csc(2 * phi) * (
        sin(theta - phi) * c6 - sin(theta + phi) * c7 + 2 * r * sin(theta) * cos(phi) ** 2 * thetadot
    )
    psd = c4 / J0 - thetadot
    l1, l2 = lambda_dots(m, r, c, theta, phi, thetadot)
    return xd, yd, psd, l1, l2


def theta_ddot_244(m, r, J0, c, theta, phi, thetadot, phidot):
    """θ̈ of (2.44), as printed."""
    c1, c2, _, c6, c7 = c
    return (
        1.0
        / (4 * m * r**2 - 4 * sin(phi) ** 2 * J0)
        * (
            2
            * sin(phi)
            * (
                -(sin(theta) * c1 - cos(theta) * c2) * (c6 - c7)
                + (cos(theta) * c1 + sin(theta) * c2) * (c6 + c7) * tan(phi)
            )
            + r
            * (
                4 * cos(theta) * c1
                + 4 * sin(theta) * c2
                + m * (3 + cos(2 * phi)) * csc(phi) * (c6 - c7)
                + 8 * m * r * cot(phi) * thetadot
            )
            * phidot
        )
    )


def phi_ddot_245(m, r, J1, c, theta, phi, thetadot):
    """φ̈ of (2.45), as printed (it does not depend on φ̇)."""
    c1, c2, _, c6, c7 = c
    cp, sp = cos(phi), sin(phi)
    return (
        1.0
        / (2 * J1)
        * (
            csc(2 * phi) ** 3
            * (
                m
                * (
                    -2 * cos(2 * phi) * c6**2
                    + 3 * c6 * c7
                    + cos(4 * phi) * c6 * c7
                    - 2 * cos(2 * phi) * c7**2
                    - 2 * r * cp**3 * (3 + cos(2 * phi)) * (c6 - c7) * thetadot
                    - 8 * r**2 * cp**4 * thetadot**2
                )
                + 4
                * cp
                * sp
                * c2
                * (-cos(theta) * sp**3 * (c6 + c7) - cp**2 * sin(theta) * (cp * (c6 - c7) + 2 * r * thetadot))
                + c1
                * (
                    4 * cp * sin(theta) * sp**4 * (c6 + c7)
                    - 4 * cos(theta) * cp**3 * sp * (cp * (c6 - c7) + 2 * r * thetadot)
                )
            )
        )
    )


def closed_form_rhs(m, r, J0, J1, c):
    """The thesis's reduced system as a first-order ODE for `scipy.integrate.solve_ivp`:
    z = (θ, φ, θ̇, φ̇, x, y, ψ, λ₁, λ₂) with θ̈, φ̈ from (2.44)–(2.45) and the cyclic
    coordinates from (2.38)–(2.42). Singular where sin 2φ = 0 (the csc 2φ of (2.38))."""

    def rhs(t, z):
        theta, phi, thd, phd = z[:4]
        xd, yd, psd, l1, l2 = velocities_238_242(m, r, J0, c, theta, phi, thd)
        thdd = theta_ddot_244(m, r, J0, c, theta, phi, thd, phd)
        phdd = phi_ddot_245(m, r, J1, c, theta, phi, thd)
        return np.array([thd, phd, thdd, phdd, xd, yd, psd, l1, l2])

    return rhs

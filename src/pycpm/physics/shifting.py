"""Particle shifting of Lind et al. (2012, J. Comput. Phys. 231:1499): dr = -D grad C, a capped explicit
diffusion of the particle concentration, off the free-surface band or, there, along the surface only and
never out of the water."""

import math
from typing import NamedTuple

import numba
import numpy as np


class ShiftScales(NamedTuple):
    """The scalars of a shift: the step's largest fluid speed U, L0, r_e, the coefficient A and dt."""

    speed: float
    spacing: float
    radius: float
    coefficient: float
    dt: float


#: Largest diffusion number D / h^2 of particle shifting. Repeated shifting grows a step-to-step
#: alternation from about 0.5 (0.51 on a perturbed lattice, 2D and 3D, somewhat less on disordered
#: water: docs/theory.md, particle shifting); this is half of that.
SHIFTING_DIFFUSION = 0.25


@numba.njit(cache=True, parallel=True)
def shifting(positions, is_fluid, near_surface, pairs, scales, along_surface):
    """Particle shifting of Lind et al. (2012, J. Comput. Phys. 231:1499), with D = A h U dt (Skillen et al. 2013).

    ``pairs`` = (offsets, indices) of the neighbour list; ``scales`` a :class:`ShiftScales`.

    U is the largest fluid speed of the step, so that slow regions (a wall corner
    under a fast jet) are kept regular too; a fluid at rest is not shifted.

    The shift is an explicit diffusion of the concentration with diffusion number D / h^2,
    D is capped at SHIFTING_DIFFUSION h^2: one fast splash particle with an uncapped D / h^2
    above 0.5 makes the whole flow alternate from step to step (docs/theory.md, "The time step").

    dr_i = -D grad C_i, C the particle concentration sum_j L0^d W(r_ij) with the
    Wendland C2 kernel of support r_e = 2h; wall and dummy particles count, so nothing
    is shifted into a wall. Water and air particles count alike, so a water-air interface
    is shifted as the bulk is. Particles on and next to the free surface (``near_surface``)
    are not shifted: Lind's free-surface correction keeps the part of grad C tangential to
    the surface, and with the normal n = grad C / |grad C| that part is zero. With
    ``along_surface`` they are, by that correction with n = -c / |c| instead, c = sum_j (r_j - r_i)
    over the support (walls included): dr_i = -D (I - n n) grad C_i, no shift out of the water
    and the disorder along the surface shifted; a particle with c = 0 is not shifted. Where a wall
    stands above the water (a contact line) it tilts n, and (I - n n) grad C may then lead up the
    wall: of dr_i the part away from the fluid neighbours' side f = sum_fluid j (r_j - r_i) is dropped
    too, so that dr_i . f >= 0.
    """
    offsets, indices = pairs
    speed, spacing, radius, coefficient, dt = scales
    n, dim = positions.shape
    shift = np.zeros((n, dim))
    h = 0.5 * radius
    norm = 7.0 / (4.0 * math.pi * h * h) if dim == 2 else 21.0 / (16.0 * math.pi * h**3)
    # grad_i W_ij = W'(r) (r_i - r_j) / r with W'(r) / r = -5 norm (1 - q/2)^3 / h^2 (q = r / h): no
    # division by r, and the pair at r = 0 adds nothing. grad C_i = L0^d sum_j grad_i W_ij.
    pair_factor = 5.0 * norm * spacing**dim / (h * h)
    limit = radius * radius
    for i in numba.prange(n):
        if not is_fluid[i] or (near_surface[i] and not along_surface):
            continue
        x, y = positions[i, 0], positions[i, 1]
        z = positions[i, 2] if dim == 3 else 0.0
        g0 = g1 = g2 = 0.0  # grad C_i / pair_factor, in scalars (no array per particle)
        band = near_surface[i]  # Shifted along the surface only
        c0 = c1 = c2 = 0.0  # Sum of r_j - r_i over the support: towards the particles, against the surface normal
        f0 = f1 = f2 = 0.0  # The same over fluid neighbours only: towards the water
        for p in range(offsets[i], offsets[i + 1]):
            j = indices[p]
            d0 = x - positions[j, 0]
            d1 = y - positions[j, 1]
            d2 = z - positions[j, 2] if dim == 3 else 0.0
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            if r2 >= limit:
                continue
            s = 1.0 - 0.5 * math.sqrt(r2) / h
            f = s * s * s
            g0 -= f * d0
            g1 -= f * d1
            g2 -= f * d2
            if band:
                c0 -= d0
                c1 -= d1
                c2 -= d2
                if is_fluid[j]:
                    f0 -= d0
                    f1 -= d1
                    f2 -= d2
        if band:  # Keep the part of grad C across n = -c / |c| only
            c = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            if c == 0.0:
                continue
            normal_part = (g0 * c0 + g1 * c1 + g2 * c2) / (c * c)
            g0 -= normal_part * c0
            g1 -= normal_part * c1
            g2 -= normal_part * c2
            # dr = -D grad C must not lead out of the water: where a wall tilts n (a contact line), drop the
            # part of dr away from the fluid neighbours' side f, i.e. keep grad C . f <= 0.
            f_squared = f0 * f0 + f1 * f1 + f2 * f2
            outward = g0 * f0 + g1 * f1 + g2 * f2
            if outward > 0.0:
                g0 -= outward * f0 / f_squared
                g1 -= outward * f1 / f_squared
                g2 -= outward * f2 / f_squared
        # dr_i = -D grad C_i, capped so that no particle moves more than a fifth of a spacing in one step.
        scale = -min(coefficient * h * speed * dt, SHIFTING_DIFFUSION * h * h) * pair_factor
        length = abs(scale) * math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        if length > 0.2 * spacing:
            scale *= 0.2 * spacing / length
        shift[i, 0] = scale * g0
        shift[i, 1] = scale * g1
        if dim == 3:
            shift[i, 2] = scale * g2
    return shift

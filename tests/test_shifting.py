"""Particle shifting (physics/shifting.py): the size of the shift and its stability."""

import numpy as np
import pytest

from pycpm.neighbours import find_neighbours
from pycpm.operators import influence_radius
from pycpm.physics.shifting import SHIFTING_DIFFUSION, ShiftScales, shifting

SPACING = 0.005
RADIUS = influence_radius(SPACING)
H = 0.5 * RADIUS
DT = 1e-3


def perturbed_lattice(seed=0, n=30):
    lattice = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2) * SPACING
    inner = np.all((lattice > 4 * SPACING) & (lattice < (n - 5) * SPACING), axis=1)
    noise = np.random.default_rng(seed).normal(0.0, 0.01 * SPACING, lattice.shape)
    return lattice, lattice + noise * inner[:, None], inner


def shift(positions, inner, speed, near_surface=None, along_surface=False):
    neighbours = find_neighbours(positions, RADIUS)
    return shifting(
        positions,
        inner,
        np.zeros(len(positions), bool) if near_surface is None else near_surface,
        (neighbours.offsets, neighbours.indices),
        ShiftScales(speed, SPACING, RADIUS, 2.0, DT),
        along_surface,
    )


def speed_for(diffusion_number):
    """The speed U at which D = A h U dt (A = 2) has D / h^2 = ``diffusion_number``."""
    return diffusion_number * H / (2.0 * DT)


def test_shift_grows_with_speed_up_to_the_diffusion_cap():
    _, positions, inner = perturbed_lattice()
    slow = np.abs(shift(positions, inner, speed_for(0.1))[inner]).max()
    twice = np.abs(shift(positions, inner, speed_for(0.2))[inner]).max()
    capped = np.abs(shift(positions, inner, speed_for(SHIFTING_DIFFUSION))[inner]).max()
    fast = np.abs(shift(positions, inner, speed_for(4.0))[inner]).max()
    assert twice == pytest.approx(2.0 * slow, rel=1e-12)
    assert fast == pytest.approx(capped, rel=1e-12)


def test_shifting_at_a_splash_speed_does_not_alternate():
    """One particle at the speed of a splash sets U for all: uncapped, D / h^2 = 1 grew a
    step-to-step alternation by 5 % a step; capped, the disorder decays."""
    lattice, positions, inner = perturbed_lattice()
    start = np.abs(positions - lattice)[inner].max()
    previous = None
    for _ in range(60):
        step = shift(positions, inner, speed_for(1.0))
        if previous is not None:
            assert np.sum(step[inner] * previous[inner]) >= 0.0
        previous = step
        positions = positions + step
    drift = positions - lattice
    drift -= drift[inner].mean(axis=0)
    assert np.abs(drift[inner]).max() < 0.5 * start


def test_no_shift_on_or_next_to_the_free_surface():
    """Lind's tangential correction with n = grad C / |grad C| leaves nothing: such particles stay put."""
    _, positions, inner = perturbed_lattice(seed=3)
    near_surface = positions[:, 1] > 20 * SPACING
    moved = shift(positions, inner, 1.0, near_surface)
    assert np.all(moved[near_surface] == 0.0)
    assert np.abs(moved[inner & ~near_surface]).max() > 1e-3 * SPACING


def test_along_the_surface_the_shift_keeps_only_its_part_across_the_normal():
    """With ``along_surface`` the band's shift is the bulk's -D grad C less its part along n, n from the centroid of
    the particle's neighbours: nothing pushes the band out of the water, its disorder along the surface is shifted."""
    _, positions, inner = perturbed_lattice(seed=3)
    water = positions[:, 1] < 22.5 * SPACING  # The free surface above row 22
    positions, inner = positions[water], inner[water]
    near_surface = positions[:, 1] > 19.5 * SPACING
    band = near_surface & inner
    bulk = shift(positions, inner, 1.0)
    along = shift(positions, inner, 1.0, near_surface, along_surface=True)
    neighbours = find_neighbours(positions, RADIUS)
    centroid, fluid_side = np.zeros_like(positions), np.zeros_like(positions)
    for i in np.flatnonzero(band):
        js = neighbours.indices[neighbours.offsets[i] : neighbours.offsets[i + 1]]
        js = js[np.linalg.norm(positions[js] - positions[i], axis=1) < RADIUS]
        centroid[i] = (positions[js] - positions[i]).sum(axis=0)
        fluid_side[i] = (positions[js[inner[js]]] - positions[i]).sum(axis=0)
    n = centroid[band] / np.linalg.norm(centroid[band], axis=1)[:, None]
    top = positions[band, 1] > 20.5 * SPACING  # Supports cut by the surface: n points into the water
    assert top.sum() > 10 and np.all(n[top, 1] < -0.9)
    expected = bulk[band] - np.einsum("ij,ij->i", bulk[band], n)[:, None] * n
    # Beside the lattice's solid edges nothing of it may lead away from the fluid neighbours' side f
    f = fluid_side[band]
    outward = np.minimum(np.einsum("ij,ij->i", expected, f), 0.0)
    expected -= (outward / np.einsum("ij,ij->i", f, f))[:, None] * f
    np.testing.assert_allclose(along[band], expected, rtol=0, atol=1e-9 * np.abs(bulk[band]).max())
    alone = np.all(centroid[band] == fluid_side[band], axis=1)  # No solid in the support: exactly across n
    assert alone.sum() > 40
    assert np.abs(np.einsum("ij,ij->i", along[band][alone], n[alone])).max() < 1e-9 * np.abs(bulk[band]).max()
    assert np.abs(along[band]).max() > 0.1 * np.abs(bulk[band]).max()
    np.testing.assert_array_equal(along[inner & ~near_surface], bulk[inner & ~near_surface])


def wendland_concentration(points, particles):
    """C(x) = L0^2 sum_j W(|x - r_j|), Wendland C2 (2D) of support 2h, by brute force."""
    q = np.linalg.norm(points[:, None, :] - particles[None, :, :], axis=2) / H
    w = 7.0 / (4.0 * np.pi * H * H) * np.clip(1.0 - 0.5 * q, 0.0, None) ** 4 * (1.0 + 2.0 * q)
    return SPACING**2 * w.sum(axis=1)


def test_shift_is_minus_d_times_the_concentration_gradient():
    """dr_i = -D grad C_i with D = A h U dt, grad C by central differences of C itself (not of the
    kernel's formula for dW/dr), for the fluid away from the lattice's edges."""
    _, positions, inner = perturbed_lattice(seed=5)
    speed = speed_for(0.1)
    moved = shift(positions, inner, speed)
    probe = np.flatnonzero(inner)[::7]
    step = 1e-6 * SPACING
    gradient = np.empty((len(probe), 2))
    for a in range(2):
        offset = np.zeros(2)
        offset[a] = step
        gradient[:, a] = (
            wendland_concentration(positions[probe] + offset, positions)
            - wendland_concentration(positions[probe] - offset, positions)
        ) / (2.0 * step)
    expected = -2.0 * H * speed * DT * gradient
    assert np.abs(expected).max() > 1e-4 * SPACING  # The lattice's noise gives a shift to measure
    np.testing.assert_allclose(moved[probe], expected, rtol=0, atol=1e-6 * np.abs(expected).max())


def test_at_a_contact_line_the_surface_shift_does_not_lead_out_of_the_water():
    """A band particle at a wall that reaches above the water: the wall tilts n = -c / |c|, and the part of
    -D grad C across that n alone lifted the particle up the wall, out of the water. The shift keeps
    instead no part away from its fluid neighbours' side f = sum over fluid j of (r_j - r_i)."""
    fx, fy = np.meshgrid(np.arange(20) + 0.5, np.arange(16) + 0.5, indexing="ij")
    water = np.stack([fx.ravel(), fy.ravel()], 1) * SPACING  # Fluid in the corner of a wall and a floor
    water += np.random.default_rng(1).normal(0.0, 0.01 * SPACING, water.shape)
    side = [(x, y) for x in (0, -1, -2) for y in range(-2, 26)]  # The wall stands 10 L0 above the water
    floor = [(x, y) for y in (0, -1, -2) for x in range(1, 24)]
    positions = np.vstack([water, np.array(side + floor, float) * SPACING])
    fluid = np.arange(len(positions)) < len(water)
    contact = np.flatnonzero(fluid & (positions[:, 0] < SPACING) & (positions[:, 1] > 15 * SPACING))[0]
    positions[contact] += [0.2 * SPACING, 0.2 * SPACING]  # Off the wall and a little above its row
    near_surface = fluid & (positions[:, 1] > 13 * SPACING)
    along = shift(positions, fluid, 1.0, near_surface, along_surface=True)[contact]
    bulk = shift(positions, fluid, 1.0)[contact]
    offsets = positions - positions[contact]
    support = np.linalg.norm(offsets, axis=1) < RADIUS
    c, f = offsets[support].sum(axis=0), offsets[support & fluid].sum(axis=0)
    n = c / np.linalg.norm(c)
    across = bulk - (bulk @ n) * n  # Across the tilted normal only: up the wall and away from the water
    assert across[1] > 0.0 and across @ f < -0.05 * np.abs(bulk).max() * np.linalg.norm(f)
    expected = across - (across @ f) / (f @ f) * f
    np.testing.assert_allclose(along, expected, rtol=0, atol=1e-9 * np.abs(bulk).max())
    assert along @ f >= -1e-12 * np.abs(bulk).max() * np.linalg.norm(f)

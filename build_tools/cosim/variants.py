"""A family of cylinders: seeded variants of the plant's parameters.

Our users identify and control their own cylinders, so defaults and fitter
settings are tested on plants they were not tuned on. A variant scales the
physical properties of the default plant (SYSTEM.md section 3) by independent,
seeded factors drawn uniformly from ``[1 - spread, 1 + spread]``:

=================  ==========================================================
property           parameters it moves
=================  ==========================================================
``bore``           ``area`` (the factor applies to the piston area)
``preload``        ``f_0``
``valve_omega``    the valve's natural frequency: ``c`` by the factor squared,
                   ``b`` by the factor (the damping ratio stays), ``a`` so that
                   the static gain ``a/c`` stays
``valve_gain``     the static valve gain ``a/c``: ``a`` by the factor
``tau_fill``       ``tau_fill``
``tau_exh``        ``tau_exh``
``seal_friction``  ``f_c0`` and ``mu_c`` by one factor
``tool_mass``      ``m_l``
=================  ==========================================================

A variant is a plain dict of plant parameters by FMI name, the form a
``--plant-params`` JSON file has and that a master sets on the plant FMU
(:func:`build_tools.cosim.parameters.read_plant_params` reads one).
"""
from __future__ import annotations

import dataclasses
import random
from collections.abc import Iterable, Mapping

from grindfmu.fmu_src.parameters import fmi_name
from grindfmu.fmu_src.plant.model import PlantParams

#: the properties a variant moves, in the order their factors are drawn
PROPERTIES = ("bore", "preload", "valve_omega", "valve_gain", "tau_fill", "tau_exh", "seal_friction",
              "tool_mass")

_FIELDS = {fmi_name(f.name): f.name for f in dataclasses.fields(PlantParams)}


def scaled_plant(factors: Mapping[str, float], base: PlantParams | None = None) -> dict[str, float]:
    """Plant parameters (by FMI name) with the properties of ``base`` scaled by ``factors``.

    Parameters
    ----------
    factors : mapping
        Property name (see :data:`PROPERTIES`) -> factor [-]; missing ones are 1.
    base : PlantParams, optional
        The plant to scale; the default plant if omitted.

    Returns
    -------
    dict
        Only the parameters that change, by FMI name.
    """
    unknown = sorted(set(factors) - set(PROPERTIES))
    if unknown:
        raise ValueError(f"unknown plant properties {', '.join(unknown)}; choose from {', '.join(PROPERTIES)}")
    base = base if base is not None else PlantParams()
    f = {name: float(factors.get(name, 1.0)) for name in PROPERTIES}
    omega = f["valve_omega"]
    c = base.c * omega * omega
    out = {
        "area": base.area * f["bore"],
        "f_0": base.f_0 * f["preload"],
        "b": base.b * omega,
        "c": c,
        "a": base.valve_gain * f["valve_gain"] * c,
        "tau_fill": base.tau_fill * f["tau_fill"],
        "tau_exh": base.tau_exh * f["tau_exh"],
        "f_c0": base.f_c0 * f["seal_friction"],
        "mu_c": base.mu_c * f["seal_friction"],
        "m_l": base.m_l * f["tool_mass"],
    }
    return {name: value for name, value in out.items() if value != getattr(base, _FIELDS[name])}


def plant_variant(seed: int, *, spread: float = 0.3, properties: Iterable[str] = PROPERTIES) -> dict[str, float]:
    """One seeded variant of the default plant.

    Parameters
    ----------
    seed : int
        Seed of the factors; the same seed gives the same plant.
    spread : float
        Largest relative change of each property, in ``[0, 1)``.
    properties : iterable of str
        The properties to move; the others keep their defaults.

    Returns
    -------
    dict
        Plant parameters by FMI name (only those that change).
    """
    if not 0.0 <= spread < 1.0:
        raise ValueError(f"spread = {spread} must be in [0, 1)")
    chosen = set(properties)
    rng = random.Random(seed)
    factors = {}
    for name in PROPERTIES:  # always draw every factor, so a subset keeps the others' values
        u = rng.uniform(1.0 - spread, 1.0 + spread)
        if name in chosen:
            factors[name] = u
    return scaled_plant(factors)


def plant_variants(n: int, *, seed: int = 0, spread: float = 0.3,
                   properties: Iterable[str] = PROPERTIES) -> list[dict[str, float]]:
    """``n`` seeded variants: :func:`plant_variant` with the seeds ``seed``, ``seed + 1``, ..."""
    properties = tuple(properties)
    return [plant_variant(seed + k, spread=spread, properties=properties) for k in range(n)]

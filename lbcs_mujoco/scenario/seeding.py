"""A scenario under a seed: the swarms, start jitter and fault noise a seed draws.

    seeded, redraws = seeded_raw(raw, seed=4, jitter=0.5, source="f.yaml")

Seed `s` regenerates every generated swarm `i` (count/center/spread/seed) with the seed
`SeedSequence([s, i, own_seed]).generate_state(1)[0]`, and a jitter R moves each car's start
x, y uniformly within a disk of radius R. If that start is invalid (a boid on a car, a car in a
wall margin), the draw is repeated with `[s, i, own_seed, attempt]` (and the jitter stream's
attempt), so every seed yields a valid start, deterministically. Studies, the Gymnasium
environment and the multi-agent environment seed their runs through `seeded_raw`.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from ..errors import ScenarioError
from .spec import scenario_from_dict

MAX_REDRAWS = 50
JITTER_STREAM = 0x6A177E5  # separates the jitter RNG stream from the swarm seeds
FAULT_STREAM = 0xFA017  # separates the fault-noise seed (physics.faults.seed) likewise


def swarm_seed(seed: int, index: int, own_seed: int, attempt: int = 0) -> int:
    """The seed of generated swarm `index` (its file seed `own_seed`) under the run's seed."""
    words = [seed, index, own_seed] + ([attempt] if attempt else [])
    return int(np.random.SeedSequence(words).generate_state(1)[0])


def apply_seed(raw: dict, seed: int, jitter: float = 0.0, attempt: int = 0) -> dict:
    """A copy of `raw` with every generated swarm reseeded, car starts jittered and, when
    the scenario has `physics.faults`, their noise reseeded (`faults.seed`)."""
    raw = copy.deepcopy(raw)
    faults = (raw.get("physics") or {}).get("faults") if isinstance(raw.get("physics"),
                                                                      dict) else None
    if isinstance(faults, dict):
        own = faults.get("seed", 0)
        own = own if isinstance(own, int) and not isinstance(own, bool) else 0
        faults["seed"] = swarm_seed(seed, FAULT_STREAM, own)
    for index, swarm in enumerate(raw.get("swarms") or []):
        if isinstance(swarm, dict) and "positions" not in swarm and isinstance(
                swarm.get("seed"), int) and not isinstance(swarm.get("seed"), bool):
            swarm["seed"] = swarm_seed(seed, index, swarm["seed"], attempt)
    if jitter > 0:
        rng = np.random.default_rng(np.random.SeedSequence([seed, JITTER_STREAM, attempt]))
        for car in raw.get("cars") or []:
            radius = jitter * math.sqrt(rng.random())
            angle = 2 * math.pi * rng.random()
            start = car["start"]
            car["start"] = [float(start[0]) + radius * math.cos(angle),
                            float(start[1]) + radius * math.sin(angle), *start[2:]]
    return raw


def seeded_raw(raw: dict, seed: int, jitter: float, source: str) -> tuple[dict, int]:
    """`raw` under `seed` with a valid start, and how many draws were redrawn to get it."""
    last: ScenarioError | None = None
    for attempt in range(MAX_REDRAWS):
        seeded = apply_seed(raw, seed, jitter, attempt)
        try:
            scenario_from_dict(seeded, source, raw.get("name", "scenario"))
        except ScenarioError as err:
            last = err
            continue
        return seeded, attempt
    assert last is not None
    raise ScenarioError(source, last.key_path, f"seed {seed}: no valid start in {MAX_REDRAWS} "
                        f"draws; last: {last.message}")

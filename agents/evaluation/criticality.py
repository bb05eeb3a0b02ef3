"""The field's criticality measures of an episode, computed by commonroad-crime on its CommonRoad
export (the ``crime`` extra, imported only here and only when asked: ``hmdp-benchmark --crime``).

:func:`crime_measures` reads an exported episode back with commonroad-io and evaluates, for the
ego against every other vehicle (crime's own choice of vehicles and definitions):

* at every step: crime's time-to-collision (constant accelerations) against each vehicle, its
  minimum, and from it TET [s] (time with a TTC at or below crime's τ = 2 s) and TIT [s²] (the
  shortfall below τ integrated over time), for the worst vehicle as crime's TET and TIT take it
  (crime's own TET/TIT loop over the trajectory's list indices as time steps, which misses the
  last steps of an episode and those of a recording that does not start at step 0);
* at every decision instant (every ``stride`` steps): time headway and the required
  longitudinal deceleration, as their worst;
* post-encroachment time, which crime defines at intersections only (∞ here, reported as None).

crime 0.4.0's TTC takes the other vehicle's acceleration as a magnitude (its braking counts as
speeding up), the ego's with its sign. Infinite values (nothing closing, nothing ahead) are reported as None, as the env's metrics do;
``crime_undefined`` counts the evaluations crime could not make (it raises where the ego lies on
no lanelet of a recorded road, say), which count as undefined.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import warnings
from pathlib import Path

import numpy as np

CRIME_KEYS = (
    "crime_ttc_min",
    "crime_thw_min",
    "crime_required_deceleration_max",
    "crime_pet_min",
    "crime_tet",
    "crime_tit",
    "crime_undefined",
)
"""The measures of :func:`crime_measures`, in their order in the tables."""


def _finite(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _worst(values: list[float], worst=min) -> float | None:
    finite = [float(v) for v in values if v is not None and not np.isnan(v)]
    return _finite(worst(finite)) if finite else None


class _Failures:
    """Counts the evaluations crime could not make (it raises where the ego lies on no lanelet,
    say): those are undefined (NaN), as crime's own missing states are."""

    def __init__(self) -> None:
        self.count = 0

    def __call__(self, evaluate, *args) -> float:
        try:
            value = evaluate(*args, verbose=False)
        except (IndexError, ValueError, AttributeError):
            self.count += 1
            return math.nan
        return math.nan if value is None else value


def _series(measure, steps: range, failures: _Failures) -> list[float]:
    return [failures(measure.compute_criticality, k) for k in steps]


def _exposure(
    ttc, others: list[int], steps: range, tau: float, dt: float, failures: _Failures
) -> tuple[float | None, float, float]:
    """Crime's TTC of the ego against each vehicle at every step; its minimum [s], and TET [s]
    and TIT [s²] as crime defines them (per vehicle, Σ dt over TTC <= τ and Σ (τ - TTC) dt; the
    worst vehicle), over every step of the episode."""
    lowest, tet, tit = math.inf, 0.0, 0.0
    for vehicle in others:
        values = np.array([failures(ttc.compute, vehicle, k) for k in steps], dtype=float)
        values = values[~np.isnan(values)]
        below = values[values <= tau]
        lowest = min(lowest, values.min(initial=math.inf))
        tet, tit = max(tet, dt * below.size), max(tit, dt * float(np.sum(tau - below)))
    return _finite(lowest), round(tet, 4), round(tit, 4)


def crime_measures(path: str | Path, ego_id: int, stride: int = 4) -> dict[str, float | None]:
    """commonroad-crime's measures of the ego ``ego_id`` in the CommonRoad file ``path``.

    :param stride: steps between the instants time headway and the required deceleration are
        evaluated at (the decision period: 4 steps of T_l by default); TTC, TET and TIT take every step
    :raises ImportError: without commonroad-crime, saying how to install it
    """
    try:
        from commonroad.common.file_reader import CommonRoadFileReader
        from commonroad_crime.data_structure.configuration import CriMeConfiguration
        from commonroad_crime.measure import PET, THW, TTC, ALongReq
    except ImportError as error:
        raise ImportError(
            f"commonroad-crime is not installed: pip install 'hmdp-gym[crime]' ({error})"
        ) from error
    logging.getLogger("commonroad_crime").setLevel(logging.ERROR)
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):  # crime prints its warnings
        warnings.simplefilter("ignore")
        scenario, _ = CommonRoadFileReader(str(path)).open(lanelet_assignment=True)
        config = CriMeConfiguration()
        config.update(ego_id=ego_id, sce=scenario)
        ego = scenario.obstacle_by_id(ego_id)
        first, last = ego.initial_state.time_step, ego.prediction.final_time_step
        others = [o.obstacle_id for o in scenario.dynamic_obstacles if o.obstacle_id != ego_id]
        failures = _Failures()
        ttc_min, tet, tit = _exposure(
            TTC(config), others, range(first, last + 1), config.time.tau, scenario.dt, failures
        )
        sampled = range(first, last + 1, stride)
        required = [a for a in _series(ALongReq(config), sampled, failures) if not np.isnan(a)]
        return {
            "crime_ttc_min": ttc_min,
            "crime_thw_min": _worst(_series(THW(config), sampled, failures)),
            "crime_required_deceleration_max": _worst([max(-a, 0.0) for a in required], max),
            "crime_pet_min": _finite(failures(PET(config).compute_criticality, first)),
            "crime_tet": tet,
            "crime_tit": tit,
            "crime_undefined": failures.count,
        }

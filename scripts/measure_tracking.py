"""Measure the MPC low level's tracking errors against the ideal execution the fail-safe check models.

On an empty two-lane road (so no emergency brake and no MPC ellipse acts), for every start speed of
a grid and every mode sequence (Cruise or Acceleration, then Braking to rest; a QLC, reversed by a
Return at each of its decision instants or completed, then Braking), the env runs once with the MPC
low level. At every decision instant d the check's model is re-anchored on the car's state, as
:func:`agents.planning.ego_kernels.ego_row` anchors it, and predicts the rest of the run with the
commanded accelerations integrated exactly (the ideal low level); the MPC's lateral position is
compared with its mode's reference (what the ideal low level executes).

Printed, and stated in :class:`agents.planning.safety.SafetyAssumptions`:

* longitudinal: e = x_mpc - x_model against the model's speed change Δv since d (the MPC's speed
  reference restarts from the car's speed at every switch and integrates the commanded
  accelerations, which it tracks closely; its position lags by about τ·Δv, as a first-order
  tracker's with time constant τ): the fit is floor + τ·|Δv| with the worst observed error and
  the sign of e (the car is ahead of the model when it brakes, behind when it accelerates);
* lateral: |lat_mpc - lat_ref| against the reference's lateral speed r at the last reversal (a
  Return begun while the QLC moves sideways): floor + c·r.

Run: ``PYTHONPATH=. python scripts/measure_tracking.py``
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import hmdp_gym
from hmdp_gym.hmdp import Mode
from hmdp_gym.longitudinal import longitudinal_step


def _row(world):
    ego = world.ego
    x, lat, _, v = ego.state.tolist()
    ref = ego.reference
    return (x, lat, v, float(ego.acceleration), float(ref.lat(world.time)), float(ref.lat_rate(world.time)),
            float(ref.acceleration))  # fmt: skip


def _stepped(speed: float, modes: list[int]) -> np.ndarray:
    """The run, one row per T_l step, with a column marking the decision instants."""
    scenario = {"ego": {"lane": 0, "x": 0.0, "speed": speed}, "vehicles": [], "duration": 30.0}
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": scenario, "low_level": "mpc", "after_goal": "agent"})
    env.reset(seed=0)
    u = env.unwrapped
    world = u.world
    rows = []
    n = int(round(u.config["simulation_frequency"] / u.config["policy_frequency"]))
    for mode in modes:
        if not u.action_masks()[mode]:  # (a Return runs to its end before Braking)
            mode = world.ego.mode if u.action_masks()[world.ego.mode] else Mode.CRUISE
        if mode != world.ego.mode:
            world.ego.switch(mode, world.time)
        for i in range(n):
            rows.append((*_row(world), 1.0 if i == 0 else 0.0))
            world.step()
    env.close()
    return np.array(rows)


def _longitudinal(run: np.ndarray, dt: float, horizon: int) -> np.ndarray:
    """(Δv, e) at every step within ``horizon`` steps after every decision instant of a run."""
    out = []
    for d in np.flatnonzero(run[:, 7] > 0):
        x, v = run[d, 0], run[d, 2]
        for k in range(d, min(len(run) - 1, d + horizon)):
            x, v, _ = longitudinal_step(x, v, run[k, 6], dt)
            out.append((v - run[d, 2], run[k + 1, 0] - x))
    return np.array(out).reshape(-1, 2)


def _lateral_error(run: np.ndarray) -> float:
    """Largest |lat - ref lat| of a run [m]."""
    return float(np.abs(run[:, 1] - run[:, 4]).max())


def measure(speed: float, horizon: int) -> dict:
    """The errors at one start speed: lateral without reversal, per reference lateral speed at a
    reversal, and longitudinal (floor and τ) over ``horizon`` T_l steps after each decision."""
    cruise, acc, brake, qlc, ret = Mode.CRUISE, Mode.ACCELERATION, Mode.BRAKING, Mode.QLC, Mode.RETURN
    plain = [[qlc] * 7 + [cruise] * 10, [qlc] * 7 + [brake] * 30]
    braking = [
        [cruise] * 2 + [brake] * 40,
        [acc] * 3 + [brake] * 40,
        [brake] * 3 + [cruise] * 5 + [brake] * 30,
    ]
    runs = {tuple(m): _stepped(speed, m) for m in plain + braking}
    lateral_plain = max(_lateral_error(runs[tuple(m)]) for m in plain)
    reversals = []
    for j in range(1, 6):
        run = _stepped(speed, [qlc] * j + [ret] * 7 + [cruise] * 10)
        r = abs(run[4 * j - 1, 5])  # the reference's lateral speed as the Return begins
        reversals.append((r, _lateral_error(run)))
        runs[("reversal", j)] = run
    groups = {"braking": [tuple(m) for m in braking], "lane change": [tuple(m) for m in plain],
              "reversal": [("reversal", j) for j in range(1, 6)]}  # fmt: skip
    longitudinal = {}
    for name, keys in groups.items():
        samples = np.concatenate([_longitudinal(runs[key], 0.1, horizon) for key in keys])
        dv, e = np.abs(samples).T
        floor = float(e[dv <= SMALL_CHANGE].max()) if np.any(dv <= SMALL_CHANGE) else 0.0
        big = dv > SMALL_CHANGE
        tau = float(np.max((e[big] - floor) / dv[big])) if np.any(big) else 0.0
        longitudinal[name] = (floor, max(tau, 0.0), float(e.max()))
        if name == "braking":  # how far the car falls behind the model, beyond the lag of speeding up
            behind = -samples[:, 1] - max(tau, 0.0) * np.maximum(samples[:, 0], 0.0)
            longitudinal["behind"] = (float(behind.max()), 0.0, float(behind.max()))
    c = max((err - lateral_plain) / r for r, err in reversals if r > 0.1)
    return dict(speed=speed, lateral_plain=lateral_plain, c=c, worst_lateral=max(err for _, err in reversals),
                longitudinal=longitudinal)  # fmt: skip


SMALL_CHANGE = 6.0
"""The floor is the largest error while the speed has changed by at most this [m/s] (a stop from it)."""
SPEEDS = (0.5, 1.0, 2.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 13.0, 18.0, 23.0, 28.0, 33.0)


TRACKING_SPEED = 5.0
"""From this speed on the MPC tracks a lane change (below it a 2.4 s lane change lags 0.3-2 m)."""
REVERSAL_SPEED = 8.0
"""From this speed on a reversal's errors are bounded as stated (below it up to 12 m lengthwise)."""


def main() -> None:
    horizon = 100  # 10 s: longer than every fallback of the check's grid
    print(
        "speed  lateral: no reversal  c [s]  worst  | longitudinal (floor [m], tau [s], worst [m]): braking; lane change; reversal"
    )
    table = []
    for v in SPEEDS:
        m = measure(v, horizon)
        table.append(m)
        groups = "; ".join(
            f"{f:.3f} {t:.4f} {w:.3f}" for key, (f, t, w) in m["longitudinal"].items() if key != "behind"
        )
        print(f"{v:5.1f}  {m['lateral_plain']:20.3f}  {m['c']:5.3f}  {m['worst_lateral']:5.3f}  | {groups}")
    tracked = [m for m in table if m["speed"] >= TRACKING_SPEED]
    reversing = [m for m in table if m["speed"] >= REVERSAL_SPEED]
    floor = max(m["longitudinal"]["braking"][0] for m in table)
    print("SafetyAssumptions (the worst over the grid's speeds where each applies):")
    print(f"  tracking_speed {TRACKING_SPEED}, tracking_reversal_speed {REVERSAL_SPEED} m/s")
    print(
        f"  tracking_lateral {max(m['lateral_plain'] for m in tracked):.3f} m (no reversal, v >= {TRACKING_SPEED})"
    )
    print(f"  tracking_reversal_gain {max(m['c'] for m in reversing):.3f} s (v >= {REVERSAL_SPEED})")
    print(f"  tracking_longitudinal {floor:.3f} m; tracking_longitudinal_gain "
          f"{max(_gain(m, floor) for m in table):.4f} s (no lateral motion, all speeds); behind the model "
          f"{max(m['longitudinal']['behind'][0] for m in table):.3f} m beyond the gain's lag when faster")  # fmt: skip
    print(f"  tracking_lane_change {max(m['longitudinal']['lane change'][2] * m['speed'] for m in tracked):.2f} m²/s "
          f"(v >= {TRACKING_SPEED}); tracking_reversal_longitudinal "
          f"{max(m['longitudinal']['reversal'][2] for m in reversing):.3f} m (v >= {REVERSAL_SPEED})")  # fmt: skip


def _gain(m: dict, floor: float) -> float:
    """The braking group's gain [s]: above its own floor, so above the global one too."""
    return m["longitudinal"]["braking"][1]


if __name__ == "__main__":
    main()

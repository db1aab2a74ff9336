"""The wall follower's gain search: a random search for the gains of the
fastest run that still covers a room (``python -m benchmarks.follower_gains``
prints the follower's time to the maximum in both built-in rooms and the best
coverage at top speeds 1.0 and 1.5 m/s).  The shipped gains in
``sims/wallfollow/follower.py`` came from it."""

from __future__ import annotations

import numpy as np

from sims.wallfollow.follower import (
    DEFAULT_GAINS,
    GAIN_HIGH,
    GAIN_LOW,
    GAIN_NAMES,
    _controller,
    default_gains,
    steps_to_max,
)  # noqa: F401


def search_gains(rooms, top_speed: float, n_candidates: int = 1024, rounds: int = 4, seed: int = 0, params=None):
    """Random search over the follower's gains at a fixed top speed.

    Round 1 samples the box ``GAIN_LOW..GAIN_HIGH``; later rounds sample
    +-15% around the best so far.  Every candidate runs in every room (one
    vmapped rollout per room and round).  Returns ``{room.name: (best
    fitness, covered, gains)}`` with each room's own best, and the gains
    best on the sum of fitness over the rooms (``"both"``).
    """
    import jax.numpy as jnp

    from sims.wallfollow.robot import sim_params
    from sims.wallfollow.simulate import rollout_batch

    params = sim_params() if params is None else params
    rng = np.random.default_rng(seed)
    low = np.array([top_speed] + list(GAIN_LOW[1:]))
    high = np.array([top_speed] + list(GAIN_HIGH[1:]))
    arrays = {room.name: room.arrays(None) for room in rooms}
    best = {}
    best_both = (-np.inf, None)
    center = None
    for _round in range(rounds):
        if center is None:
            cand = rng.uniform(low, high, size=(n_candidates, len(GAIN_NAMES)))
            cand[0] = DEFAULT_GAINS
        else:
            cand = center * rng.uniform(0.85, 1.15, size=(n_candidates, len(GAIN_NAMES)))
            cand[0] = center
        cand[:, 0] = top_speed
        cand = cand.astype(np.float32)
        total = np.zeros(n_candidates)
        for room in rooms:
            out = rollout_batch(_controller, jnp.asarray(cand), arrays[room.name], params)
            fits, cov = np.asarray(out.fitness), np.asarray(out.covered)
            total += fits
            i = int(np.argmax(fits))
            if room.name not in best or fits[i] > best[room.name][0]:
                best[room.name] = (float(fits[i]), int(cov[i]), tuple(float(v) for v in cand[i]))
        i = int(np.argmax(total))
        if total[i] > best_both[0]:
            best_both = (float(total[i]), cand[i].copy())
        center = best_both[1].astype(np.float64)
    best["both"] = (best_both[0], None, tuple(float(v) for v in best_both[1]))
    return best


def main():
    """Print the follower's time to the maximum fitness in both built-in
    rooms and the best coverage at top speeds 1.0 and 1.5 m/s
    (``python -m benchmarks.follower_gains``)."""
    import time

    from sims.wallfollow import load_room
    from sims.wallfollow.robot import sim_params

    params = sim_params()
    rooms = [load_room("env1"), load_room("env2")]
    print(f"wall follower, gains {dict(zip(GAIN_NAMES, DEFAULT_GAINS))}")
    for room in rooms:
        steps, f = steps_to_max(room)
        when = f"{steps} steps ({steps * 0.05:.2f} s)" if steps is not None else "never"
        print(f"  {room.name}: fitness {f:.0f} of {room.max_fitness}, maximum reached after {when}")
    for speed in (1.0, 1.5):
        t0 = time.time()
        scaled = {room.name: steps_to_max(room, default_gains(speed)) for room in rooms}
        best = search_gains(rooms, speed, params=params)
        print(f"top speed {speed} m/s:")
        print(
            "  default gains, speed scaled: "
            + ", ".join(
                f"{k} fitness {f:.0f}" + (f" (maximum after {st} steps)" if st is not None else "")
                for k, (st, f) in scaled.items()
            )
        )
        for room in rooms:
            f, cov, g = best[room.name]
            print(
                f"  searched, {room.name}: best fitness {f:.0f} ({cov} of {room.max_fitness} cells), gains {np.round(g, 3).tolist()}"  # noqa: E501
            )
        print(
            f"  searched, best on both rooms: gains {np.round(best['both'][2], 3).tolist()} ({time.time() - t0:.0f} s)"
        )


if __name__ == "__main__":
    main()

"""VecSim's throughput: robot-steps a second (robots x physics ticks, at 240 Hz) for a
batch of worlds, on one worker thread and on one per core.

    maturin develop --release -m crates/clusterspace-py/Cargo.toml
    python crates/clusterspace-py/benches/vec_sim.py [seconds per case]

Each case steps the batch 24 ticks a call (0.1 s simulated, an action every tenth of a
second) for the given wall time after a warm-up, and prints the best of three runs.
"""

import os
import pathlib
import sys
import time

import clusterspace

SCENES = pathlib.Path(__file__).resolve().parents[3] / "scenes"


def fleet(pairs):
    """`pairs` two-omnibot clusters on a grid, each driving along +x at 0.1 m/s with the
    cluster avoidance law on (1 m detection radius), sensed by the overhead tracker."""
    columns = 10
    robots, clusters = [], []
    for k in range(pairs):
        x, y = 1.0 + 1.5 * (k // columns), 1.0 + 1.2 * (k % columns)
        robots.append(f'(name: "r{k}a", chassis: "omnibot", pose: (x: {x}, y: {y + 0.2}))')
        robots.append(f'(name: "r{k}b", chassis: "omnibot", pose: (x: {x}, y: {y - 0.2}))')
        clusters.append(
            f"""(name: "pair{k}", robots: ["r{k}a", "r{k}b"],
            mission: Velocity(centroid_velocity_m_s: (0.1, 0.0), d_m: 0.2, theta_c_deg: 0.0),
            controller: (rate_hz: 4.0, gains: (d: 0.3, theta_c: 0.3, phi1: 0.5, phi2: 0.5)),
            avoidance: (gain: 0.003, exponent: 2.0, detection_radius_m: 1.0),
            sensing: (robots: Vision, obstacles: Vision))"""
        )
    width = 3.0 + 1.5 * ((pairs - 1) // columns) + 10.0
    return f"""Scene(
    name: "fleet_{pairs}",
    seed: 1,
    duration_s: 1000.0,
    physics_rate_hz: 240.0,
    world: (min: (0.0, 0.0), max: ({width}, 13.0)),
    robots: [{", ".join(robots)}],
    clusters: [{", ".join(clusters)}],
)"""


CASES = [
    ("IV.B rotational (2 robots)", str(SCENES / "paper_iv_b_rotational.ron"), 16),
    ("crossing (20 robots)", str(SCENES / "crossing.ron"), 4),
    ("fleet of 50 pairs (100 robots)", fleet(50), 2),
    ("fleet of 50 pairs (100 robots)", fleet(50), 8),
    ("fleet of 250 pairs (500 robots)", fleet(250), 2),
]


def throughput(scene, worlds, threads, seconds):
    batch = clusterspace.VecSim(scene, worlds, threads=threads)
    robots = sum(len(w["robots"]) for w in batch.layout())
    batch.step(240)
    best = 0.0
    for _ in range(3):
        start, ticks = time.perf_counter(), 0
        while time.perf_counter() - start < seconds:
            batch.step(24)
            ticks += 24
        best = max(best, robots * ticks / (time.perf_counter() - start))
    return best


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 2.0
    cores = os.cpu_count()
    print(f"| case | worlds | robot-steps / s, 1 thread | robot-steps / s, {cores} threads |")
    print("|---|---|---|---|")
    for name, scene, worlds in CASES:
        one = throughput(scene, worlds, 1, seconds)
        every = throughput(scene, worlds, cores, seconds)
        print(f"| {name} | {worlds} | {one:.3g} | {every:.3g} |", flush=True)


if __name__ == "__main__":
    main()

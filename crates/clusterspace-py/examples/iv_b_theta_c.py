"""The paper's IV.B (rotational) run from Python: theta_c against time, plotted to
theta_c.png with matplotlib when it is installed. Run from the repository's root."""

import math
import sys

import clusterspace

sim = clusterspace.Sim.from_scene("scenes/paper_iv_b_rotational.ron")
theta_c = sim.observe()["clusters"][0]["variables"].index("theta_c")
times, true, measured, desired = [], [], [], []
while sim.time_s < 140.0 - 1e-6:
    sim.run_for(0.25)
    cluster = sim.observe()["clusters"][0]
    times.append(sim.time_s)
    true.append(math.degrees(cluster["true"][theta_c]))
    sensed = cluster["measured"]  # None until the camera's first fix
    measured.append(math.nan if sensed is None else math.degrees(sensed[theta_c]))
    desired.append(math.degrees(cluster["desired"][theta_c]))
peak = max(true, key=abs)
print(f"theta_c peaked at {peak:.1f} deg and ended at {true[-1]:.1f} deg")
print(f"collisions: {sim.report()['collisions']}")

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    sys.exit("no plot: pip install matplotlib")
plt.plot(times, measured, ".", markersize=2, label="measured (overhead camera)")
plt.plot(times, true, label="true")
plt.plot(times, desired, "--", label="desired")
plt.xlabel("time (s)")
plt.ylabel("theta_c (deg)")
plt.title("IV.B: the pair turns through the gate")
plt.legend()
out = sys.argv[1] if len(sys.argv) > 1 else "theta_c.png"
plt.savefig(out, dpi=120)
print(f"plot: {out}")

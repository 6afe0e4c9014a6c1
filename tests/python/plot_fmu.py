"""Plots the closed loop simulated by fmpy's simulate_ssp: the robot's true and dead-reckoned
path on the paper world and the navigator's wheel speeds. Writes fmu/reference/closed_loop.png.

Run: .venv/bin/python tests/python/plot_fmu.py (after cargo run --release -p fmu)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from fmpy.ssp.simulation import simulate_ssp  # noqa: E402

from fmuhelp import REFERENCE  # noqa: E402
from paths import RELEASE_FMU_DIR, fmu_files  # noqa: E402

SSP = fmu_files(RELEASE_FMU_DIR)[3]


def main():
    r = simulate_ssp(str(SSP), stop_time=80.0, step_size=0.02)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 5))
    ax.plot(r["plant.true_x"], r["plant.true_y"], label="true path")
    ax.plot(r["plant.x"], r["plant.y"], "--", label="dead reckoning")
    ax.plot(r["plant.goal_x"][-1], r["plant.goal_y"][-1], "r*", markersize=14, label="goal")
    ax.set(xlim=(0, 6), ylim=(0, 8), aspect="equal", xlabel="x (m)", ylabel="y (m)",
           title="agv_closed_loop.ssp on the paper world")
    ax.legend(loc="lower right")
    bx.plot(r["time"], r["navigator.wheel_speed_left"], label="wheel_speed_left")
    bx.plot(r["time"], r["navigator.wheel_speed_right"], label="wheel_speed_right")
    bx.set(xlabel="time (s)", ylabel="m/s", title="navigator outputs")
    bx.legend()
    fig.tight_layout()
    out = REFERENCE / "closed_loop.png"
    fig.savefig(out, dpi=80)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

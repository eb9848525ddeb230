"""pycpm against PySPH's weakly compressible SPH on the same dam break: wall time to solution.

Run: .venv/bin/python benchmarks/bench_pysph.py [--fluid 25600 100000] [--end-time 0.3] [--threads 2]

Not a test and not in CI: it installs PySPH (PyPI ``pysph``, compiled with Cython) into its own
virtual environment (``--venv``, default runs/pysph-venv) the first time, then for each fluid
particle count runs the same problem in both codes and writes ``pysph.json``, ``pysph.md`` and
``pysph.png`` (the far-wall pressure of both) into ``--out``.

The problem is pycpm's built-in ``dam-break``: a water column 0.1 m x 0.2 m at the left of a
0.4 m tank, gravity 9.81, both codes on a square lattice of spacing dx = sqrt(0.02 / fluid) (the
same fluid particles), to the same physical time (default 0.3 s: the surge reaches the far wall at
0.21 s). The pressure sensor is the far wall's, 0.01 m above the floor.

PySPH: ``WCSPHScheme`` (Tait equation of state with gamma = 7, c0 = 10 sqrt(2 g H) for the column
height H, artificial viscosity alpha = 0.1, Wendland quintic kernel, h = 1.3 dx, predictor-corrector
integrator, as in PySPH's own 2D dam break) at the fixed step dt = 0.125 h / c0, with four layers of
boundary particles outside the walls and no lid (the jet stays below the tank's 0.6 m by 0.3 s).
With PySPH's adaptive step instead (about 0.3 h / c0 here) the run at 25,538 fluid particles blew
up at t = 0.126 s (a surface particle beside the left wall at 4000 m/s, then a segmentation fault).
Its sensor is the Shepard (kernel-weighted) average of the fluid pressure within 2h of the sensor
point, read after every step. pycpm: the case as shipped (walls, dummy layers, its lid) with its
sensor read after every step (``on_step``; the probes keep the case's 1 ms interval, which
leaves the time step free), on the same number of threads.
Wall time to solution is each code's run from the start of its time loop, compilation excluded
(PySPH compiles on the first run of a given size; pycpm's kernels are compiled by a 2 ms warm-up run).
"""

import argparse
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

from pycpm.validation.dam_break import impact_peak

COLUMN = (0.1, 0.2)  # width a, height 2a [m]
TANK = 0.4
SENSOR = (0.4, 0.01)
GRAVITY = 9.81

#: The PySPH run, written to a file and run in PySPH's environment. Reads its parameters from argv.
PYSPH_APP = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from pysph.base.kernels import WendlandQuintic
    from pysph.base.utils import get_particle_array
    from pysph.solver.application import Application
    from pysph.sph.integrator import PECIntegrator
    from pysph.sph.scheme import WCSPHScheme

    DX, END, WIDTH, HEIGHT, TANK, SX, SY = (float(v) for v in sys.argv[1:8])
    OUT = sys.argv[8]
    RHO, G, HDX, LAYERS = 1000.0, 9.81, 1.3, 4
    C0 = 10.0 * np.sqrt(2.0 * G * HEIGHT)
    H = HDX * DX


    def lattice(x0, x1, y0, y1):
        x, y = np.meshgrid(np.arange(x0 + DX / 2, x1 - 1e-12, DX), np.arange(y0 + DX / 2, y1 - 1e-12, DX))
        return x.ravel(), y.ravel()


    class DamBreak(Application):
        def create_scheme(self):
            return WCSPHScheme(["fluid"], ["boundary"], dim=2, rho0=RHO, c0=C0, h0=H, hdx=HDX, gy=-G,
                               alpha=0.1, beta=0.0, gamma=7.0, hg_correction=True, update_h=True)

        def configure_scheme(self):
            self.scheme.configure_solver(kernel=WendlandQuintic(dim=2), integrator_cls=PECIntegrator, tf=END,
                                         dt=0.125 * H / C0, adaptive_timestep=False, n_damp=50, fixed_h=False,
                                         pfreq=10**9)

        def create_particles(self):
            xf, yf = lattice(0.0, WIDTH, 0.0, HEIGHT)
            band = LAYERS * DX
            xw, yw = lattice(-band, TANK + band, -band, 0.6)
            outside = (xw < 0) | (xw > TANK) | (yw < 0)
            fluid = get_particle_array(name="fluid", x=xf, y=yf, h=H, m=RHO * DX * DX, rho=RHO)
            boundary = get_particle_array(name="boundary", x=xw[outside], y=yw[outside], h=H, m=RHO * DX * DX,
                                          rho=RHO)
            self.scheme.setup_properties([fluid, boundary])
            self.counts = (fluid.get_number_of_particles(), boundary.get_number_of_particles())
            self.readings, self.started = [], None
            return [fluid, boundary]

        def pre_step(self, solver):
            if self.started is None:
                self.started = time.perf_counter()

        def post_step(self, solver):
            fluid = self.particles[0]
            x, y, p = fluid.get("x", "y", "p")
            q = np.hypot(x - SX, y - SY) / H
            near = q < 2.0
            w = np.where(near, (1 - q / 2) ** 4 * (2 * q + 1), 0.0)[near]  # Wendland C2 shape, Shepard-normalised
            self.readings.append((solver.t, float(np.sum(w * p[near]) / np.sum(w)) if near.any() else 0.0))


    app = DamBreak(fname="dam_break_pysph", output_dir=OUT + "/pysph_output")
    app.run(["--disable-output"] + sys.argv[9:])
    wall = time.perf_counter() - app.started
    np.savetxt(OUT + "/pysph_sensor.csv", np.array(app.readings), delimiter=",", header="time,pressure")
    print("RESULT", wall, len(app.readings), app.counts[0], app.counts[1])
    """
)


def ensure_pysph(venv: Path) -> Path:
    python = venv / "bin" / "python"
    if not python.exists():
        print(f"installing PySPH into {venv} (once; it compiles with Cython)", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run(
            [str(python), "-m", "pip", "install", "-q", "numpy", "cython", "setuptools", "wheel"], check=True
        )
        subprocess.run([str(python), "-m", "pip", "install", "-q", "pysph"], check=True)
    return python


def run_pysph(python: Path, dx: float, end: float, threads: int, out: Path) -> dict:
    app = out / "pysph_app.py"
    app.write_text(PYSPH_APP, encoding="utf-8")
    args = [str(v) for v in (dx, end, *COLUMN, TANK, *SENSOR, out)]
    args += ["--openmp"] if threads > 1 else []
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    done = subprocess.run([str(python), str(app), *args], env=env, capture_output=True, text=True)
    result = [line for line in done.stdout.splitlines() if line.startswith("RESULT")]
    if done.returncode != 0 or not result:
        raise SystemExit(f"PySPH run failed (exit {done.returncode}):\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    wall, steps, fluid, boundary = result[0].split()[1:]
    sensor = np.loadtxt(out / "pysph_sensor.csv", delimiter=",")
    return {"wall_s": float(wall), "steps": int(steps), "fluid": int(fluid), "boundary": int(boundary)} | _impact(
        sensor[:, 0], sensor[:, 1]
    )


def run_pycpm(dx: float, end: float, threads: int, out: Path) -> dict:
    code = textwrap.dedent(
        f"""
        import numba, numpy as np
        from pathlib import Path
        from pycpm.case import load_case
        from pycpm.simulation import Simulation
        from pycpm.validation.dam_break import EveryStep
        numba.set_num_threads({threads})
        over = ["particle_spacing={dx}", "output.snapshot_interval=10"]
        warm = load_case("dam-break", over + ["end_time={2e-3}"]).case
        Simulation(warm, Path("{out}/pycpm_warmup")).run(progress=False)
        case = load_case("dam-break", over + ["end_time={end}"]).case
        sensor = EveryStep("P_far_wall")
        Simulation(case, Path("{out}/pycpm")).run(progress=False, on_step=sensor)
        np.savetxt("{out}/pycpm_sensor.csv", np.column_stack([sensor.time, sensor.pressure]), delimiter=",")
        """
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"pycpm run failed (exit {done.returncode}):\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    summary = json.loads((out / "pycpm" / "summary.json").read_text(encoding="utf-8"))
    sensor = np.loadtxt(out / "pycpm_sensor.csv", delimiter=",")
    return {
        "wall_s": summary["wall_time_s"],
        "steps": summary["steps"],
        "fluid": summary["particles"]["fluid"],
        "boundary": summary["particles"]["wall"] + summary["particles"]["dummy"],
        "time_solver_s": summary["time_solver_s"],
    } | _impact(sensor[:, 0], sensor[:, 1])


def _impact(t, p) -> dict:
    """Peak, its time, the maxima standing out by a quarter of it within 0.02 s of the arrival (as the dam-break
    validation counts them), and the roughness: RMS of the second difference over those 0.02 s, resampled at 0.1 ms."""
    peak, when, maxima = impact_peak(t, p)
    arrival = t[np.argmax(p > 0.1 * peak)]
    grid = np.arange(arrival, arrival + 0.02, 1e-4)
    rough = float(np.sqrt(np.mean(np.diff(np.interp(grid, t, p), 2) ** 2)))
    return {"peak_pa": peak, "peak_time_s": when, "maxima": maxima, "roughness_pa": rough, "series": (t, p)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fluid", type=int, nargs="+", default=[25600, 100000], help="fluid particle counts")
    parser.add_argument("--end-time", type=float, default=0.3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--venv", type=Path, default=Path("runs/pysph-venv"))
    parser.add_argument("--out", type=Path, default=Path("runs/bench-pysph"))
    args = parser.parse_args()
    python = ensure_pysph(args.venv.resolve())
    rows = []
    for fluid in args.fluid:
        dx = float(np.sqrt(COLUMN[0] * COLUMN[1] / fluid))
        out = (args.out / f"fluid_{fluid}").resolve()
        out.mkdir(parents=True, exist_ok=True)
        started = time.perf_counter()
        pycpm = run_pycpm(dx, args.end_time, args.threads, out)
        pysph = run_pysph(python, dx, args.end_time, args.threads, out)
        rows.append({"dx": dx, "pycpm": pycpm, "pysph": pysph})
        print(
            f"fluid {fluid}: pycpm {pycpm['wall_s']:.1f} s, PySPH {pysph['wall_s']:.1f} s "
            f"({time.perf_counter() - started:.0f} s with set-up)",
            flush=True,
        )
    _write(rows, args)


def _write(rows, args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), 1, figsize=(9, 3 * len(rows)), squeeze=False)
    lines = [
        f"Dam break to t = {args.end_time} s on {args.threads} threads; wall time to solution, compilation excluded.",
        "",
        "| fluid (pycpm / PySPH) | dx [m] | code | boundary particles | steps | wall [s] | pycpm / PySPH | "
        "impact peak [Pa] at t [s] | maxima | roughness [Pa] |",
        "|---|---:|---|---:|---:|---:|---:|---|---:|---:|",
    ]
    for row, ax in zip(rows, axes[:, 0]):
        ratio = row["pycpm"]["wall_s"] / row["pysph"]["wall_s"]
        for name in ("pycpm", "pysph"):
            r = row[name]
            t, p = r.pop("series")
            ax.plot(t, p, lw=0.8, label=f"{'PySPH WCSPH' if name == 'pysph' else 'pycpm'}")
            lines.append(
                f"| {row['pycpm']['fluid']} / {row['pysph']['fluid']} | {row['dx']:.3g} | {name} | {r['boundary']} | "
                f"{r['steps']} | {r['wall_s']:.1f} | {ratio:.2f} | {r['peak_pa']:.0f} at {r['peak_time_s']:.4f} | "
                f"{r['maxima']} | {r['roughness_pa']:.0f} |"
            )
        ax.set(xlabel="t [s]", ylabel="far-wall pressure [Pa]", title=f"{row['pycpm']['fluid']} fluid particles")
        ax.set_xlim(0.18, args.end_time)
        ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "pysph.png", dpi=110)
    (args.out / "pysph.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (args.out / "pysph.json").write_text(json.dumps(rows, indent=2), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

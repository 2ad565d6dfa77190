"""``vtol-paper``: the paper's experiments, in-process and seeded, with a Markdown + PNG report.

Experiments (paper section 4, Fig. 6–14):
- design: u_eq, the hover Jacobian A, B, C, D and the continuous LQE gain for Q = 0.1·I, R = 0.01 (eq. 6);
- hover: the nonlinear plant held at u_eq for 20 s without noise (Fig. 6);
- r_sweep: the filter for R = 0.01, 10000, 1e-6 (Fig. 7–12). As in the paper the filter is given the
  hover input, so motion is information only the barometer carries. Two runs per R: a hover disturbed by a
  random vertical gust (estimation error against truth) and a 1 m/s climb (how far the estimate lags);
- step_paper: the 10 m step from the ground with the raw reference (Fig. 13–14);
- step_shaped: the same with the reference generator on and barometer noise on;
- step_shipped: the raw step again with the shipped parameters, i.e. with the disturbance observer that is not the
  paper's (ALT_DOB_EN; the two above fly the paper's loop, ALT_DOB_EN 0): the profile it must still reproduce.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from autopilot.core.design import linearise, lqe
from autopilot.core.estimator import AltitudeKF, KfConfig
from autopilot.core.model import TABLE_1, VehicleModel
from autopilot.core.params import ParamSet
from sim_bridge.plant.baro import BaroConfig
from sim_bridge.plant.dynamics import VerticalPlant

from . import beyond
from .closed_loop import ClosedLoop
from .figures import save_figure
from .metrics import step_metrics

R_VALUES = (0.01, 10000.0, 1e-6)
RATE_HZ = 100.0


def design_figures() -> dict:
    model = VehicleModel()
    lin = linearise(model)
    res = lqe(lin.A, np.eye(2), lin.C, 0.1 * np.eye(2), 0.01)
    return {
        "u_eq": model.u_hover,
        "A": lin.A.tolist(),
        "B": lin.B.tolist(),
        "C": lin.C.tolist(),
        "D": lin.D.tolist(),
        "lqe_gain": res.K[:, 0].tolist(),
        "lqe_poles": [complex(p).real for p in res.poles],
    }


def hover_experiment(duration_s: float = 20.0, alt0_m: float = 10.0) -> tuple[dict, dict]:
    """Fig. 6: the plant at u_eq from rest in the air; deviation from the start altitude."""
    model = VehicleModel()
    plant = VerticalPlant(alt_m=alt0_m)
    dt = 1.0 / RATE_HZ
    t, z, v = [0.0], [0.0], [0.0]
    for k in range(int(duration_s * RATE_HZ)):
        plant.step(model.u_hover, dt)
        t.append((k + 1) * dt)
        z.append(plant.alt_m - alt0_m)
        v.append(plant.climb_mps)
    z_arr, v_arr = np.asarray(z), np.asarray(v)
    summary = {"max_abs_alt_m": float(np.max(np.abs(z_arr))), "max_abs_climb_mps": float(np.max(np.abs(v_arr)))}
    return summary, {"t": np.asarray(t), "alt": z_arr, "climb": v_arr}


def _gust(rng: np.random.Generator, n: int, dt: float, std_n: float, tau_s: float) -> np.ndarray:
    """Ornstein–Uhlenbeck vertical force (N): standard deviation ``std_n``, correlation time ``tau_s``."""
    a = math.exp(-dt / tau_s)
    b = std_n * math.sqrt(1.0 - a * a)
    f = np.empty(n)
    x = 0.0
    for k in range(n):
        x = a * x + b * rng.standard_normal()
        f[k] = x
    return f


def _kf_run(r: float, truth_alt: np.ndarray, meas: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    model = VehicleModel()
    kf = AltitudeKF(model, KfConfig(q_alt=0.1, q_climb=0.1, r_alt=r, gate_nis=1e12))
    kf.reset(float(truth_alt[0]))
    est_z, est_v = np.empty(len(meas)), np.empty(len(meas))
    for k, zm in enumerate(meas):
        if k:
            kf.predict(dt, model.u_hover)
        kf.fuse_baro(float(zm))
        e = kf.estimate
        est_z[k], est_v[k] = e.alt_m, e.climb_mps
    return est_z, est_v


def r_sweep(seed: int = 7, duration_s: float = 60.0, noise_std_m: float = 0.1) -> tuple[list, dict]:
    """Fig. 7–12 in numbers: RMS errors against truth for each R and the lag on a 1 m/s climb."""
    dt = 1.0 / RATE_HZ
    n = int(duration_s * RATE_HZ)
    rng = np.random.default_rng(seed)
    model = VehicleModel()
    # Truth 1: hover at 10 m disturbed by a gentle gust (0.05 N rms, 2 s correlation) so the truth moves.
    gust = _gust(rng, n, dt, 0.05, 2.0)
    plant = VerticalPlant(alt_m=10.0, disturbance=lambda t: gust[min(int(t * RATE_HZ + 1e-9), n - 1)])
    hover_z, hover_v = np.empty(n), np.empty(n)
    for k in range(n):
        hover_z[k], hover_v[k] = plant.alt_m - 10.0, plant.climb_mps
        plant.step(model.u_hover, dt)
    hover_meas = hover_z + noise_std_m * rng.standard_normal(n)
    # Truth 2: a steady 1 m/s climb (thrust balancing weight and drag), unknown to the filter.
    t = np.arange(n) * dt
    ramp_z = t * 1.0
    ramp_meas = ramp_z + noise_std_m * rng.standard_normal(n)
    rows, traces = [], {"t": t, "hover_alt": hover_z, "hover_climb": hover_v, "hover_meas": hover_meas, "R": {}}
    half = n // 2
    for r in R_VALUES:
        ez, ev = _kf_run(r, hover_z, hover_meas, dt)
        rz, _ = _kf_run(r, ramp_z, ramp_meas, dt)
        rows.append(
            {
                "R": r,
                "alt_rmse_m": float(np.sqrt(np.mean((ez - hover_z) ** 2))),
                "climb_rmse_mps": float(np.sqrt(np.mean((ev - hover_v) ** 2))),
                "meas_rmse_m": float(np.sqrt(np.mean((hover_meas - hover_z) ** 2))),
                "ramp_lag_s": float(np.mean(ramp_z[half:] - rz[half:]) / 1.0),
            }
        )
        traces["R"][r] = {"est_alt": ez, "est_climb": ev}
    return rows, traces


def step_experiment(
    shaped: bool, seed: int = 3, duration_s: float = 25.0, target_m: float = 10.0, shipped: bool = False
) -> tuple[dict, dict]:
    """Fig. 13–14: takeoff from the ground to ``target_m``; figures timed from the takeoff command. The paper's loop
    (no disturbance observer) unless ``shipped``."""
    params = ParamSet({"ALT_REF_ENABLE": 1 if shaped else 0, **({} if shipped else {"ALT_DOB_EN": 0})})
    cl = ClosedLoop(params, baro=BaroConfig(noise_std_m=0.1 if shaped else 0.0), seed=seed, rate_hz=RATE_HZ)
    cl.arm_and_takeoff(target_m)
    t0 = cl.time_s
    cl.run_for(duration_s)
    a = cl.trace.arrays()
    m = step_metrics(a["t"], a["alt"], a["climb"], target_m, t0, a["saturated"], cl.dt_s)
    m["thrust_max_n"] = float(np.max(a["thrust"][a["t"] >= t0]))
    m["thrust_limit_n"] = cl.core.model.thrust_max_n
    sel = a["t"] >= t0
    trace = {k: v[sel] for k, v in a.items()}
    trace["t"] = trace["t"] - t0
    return m, trace


def run_all(seed: int = 7) -> tuple[dict, dict]:
    report = design_figures()
    report["hover"], hover_tr = hover_experiment()
    report["r_sweep"], sweep_tr = r_sweep(seed)
    report["step_paper"], paper_tr = step_experiment(False, seed)
    report["step_shaped"], shaped_tr = step_experiment(True, seed)
    report["gains"] = {k: ParamSet()[k] for k in ("ALT_KP", "ALT_KI", "ALT_KD", "ALT_IMAX")}
    report["beyond_paper"], beyond_tr = beyond.drift_experiment(seed)  # after the paper's: their draws are theirs
    report["step_shipped"], shipped_tr = step_experiment(False, seed, shipped=True)
    report["dob"] = {k: ParamSet()[k] for k in ("ALT_DOB_EN", "ALT_DOB_W", "ALT_DOB_MAX")}
    report["beyond_wind"], wind_tr = beyond.wind_experiment(seed)
    traces = {"hover": hover_tr, "sweep": sweep_tr, "paper": paper_tr, "shaped": shaped_tr, "beyond": beyond_tr}
    return report, {**traces, "shipped": shipped_tr, "wind": wind_tr}


def _save(fig, out: Path, name: str, title: str) -> str:
    """Title ``fig``, write it to ``out/name`` and close it; returns ``name``."""
    fig.suptitle(title)
    return save_figure(fig, out, name)


def _hover_figure(out: Path, h: dict) -> str:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    ax[0].plot(h["t"], h["alt"], label="altitude − 10 m")
    ax[0].set_ylabel("altitude deviation [m]")
    ax[1].plot(h["t"], h["climb"], color="tab:orange", label="climb rate")
    ax[1].set_ylabel("climb rate [m/s]")
    ax[1].set_xlabel("time [s]")
    for a in ax:
        a.grid(True)
        a.legend(loc="upper right")
    return _save(fig, out, "fig6_hover.png", "Fig. 6 — hover at u_eq, no noise")


def _r_sweep_figure(out: Path, s: dict) -> str:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(len(R_VALUES), 2, figsize=(12, 9), sharex=True)
    sel = s["t"] <= 20.0
    for i, r in enumerate(R_VALUES):
        e = s["R"][r]
        ax[i, 0].plot(s["t"][sel], s["hover_meas"][sel], color="tab:green", lw=0.6, label="baro (noisy)")
        ax[i, 0].plot(s["t"][sel], s["hover_alt"][sel], color="tab:blue", label="truth")
        ax[i, 0].plot(s["t"][sel], e["est_alt"][sel], color="tab:purple", label="Kalman estimate")
        ax[i, 0].set_ylabel(f"R = {r:g}\naltitude − 10 m [m]")
        ax[i, 1].plot(s["t"][sel], s["hover_climb"][sel], color="tab:blue", label="truth")
        ax[i, 1].plot(s["t"][sel], e["est_climb"][sel], color="tab:orange", label="Kalman estimate")
        ax[i, 1].set_ylabel("climb rate [m/s]")
        for a in ax[i]:
            a.grid(True)
            a.legend(loc="upper right", fontsize=8)
    ax[-1, 0].set_xlabel("time [s]")
    ax[-1, 1].set_xlabel("time [s]")
    title = "Fig. 7–12 — Kalman filter for R = 0.01 (balanced), 10000 (over-filtering), 1e-6 (under-filtering)"
    return _save(fig, out, "fig7_12_r_sweep.png", title)


def _step_figure(out: Path, p: dict, title: str, name: str) -> str:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ax[0].plot(p["t"], p["ref_alt"], color="gold", label="reference")
    ax[0].plot(p["t"], p["alt"], color="tab:blue", label="truth")
    ax[0].plot(p["t"], p["est_alt"], color="tab:purple", ls="--", label="estimate")
    ax[0].set_ylabel("altitude [m]")
    ax[1].plot(p["t"], p["climb"], color="tab:blue", label="truth")
    ax[1].plot(p["t"], p["est_climb"], color="tab:orange", ls="--", label="estimate")
    ax[1].set_ylabel("climb rate [m/s]")
    ax[2].plot(p["t"], p["thrust"], color="tab:red", label="thrust command")
    ax[2].axhline(TABLE_1.thrust_max_n, color="k", ls=":", label="T_max = 3 m g")
    ax[2].axhline(TABLE_1.weight_n, color="grey", ls=":", label="m g")
    ax[2].set_ylabel("thrust [N]")
    ax[2].set_xlabel("time since takeoff command [s]")
    for a in ax:
        a.grid(True)
        a.legend(loc="lower right", fontsize=8)
    return _save(fig, out, name, f"Fig. 13–14 — {title}")


def _figures(out: Path, tr: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    files = [_hover_figure(out, tr["hover"]), _r_sweep_figure(out, tr["sweep"])]
    for key, title, name in (
        ("paper", "raw 10 m step (paper profile)", "fig13_14_step_paper.png"),
        ("shaped", "shaped reference, baro noise on", "fig13_14_step_shaped.png"),
    ):
        files.append(_step_figure(out, tr[key], title, name))
    return files + beyond.figures(out, tr["beyond"]) + beyond.wind_figures(out, tr["wind"], tr["paper"], tr["shipped"])


def _markdown(report: dict, files: list[str]) -> str:
    k = report["lqe_gain"]
    lines = [
        "# vtol-sitl — reproduction of the paper's experiments",
        "",
        f"- u_eq = {report['u_eq']:.4f} (paper 0.9042)",
        f"- A = {report['A']}, B = {[[round(x, 4) for x in r] for r in report['B']]}",
        f"- LQE gain K = [{k[0]:.4f}, {k[1]:.4f}] (paper eq. 6: [3.8608, 2.4528])",
        f"- hover at u_eq for 20 s: max |Δalt| = {report['hover']['max_abs_alt_m']:.2e} m, "
        f"max |climb| = {report['hover']['max_abs_climb_mps']:.2e} m/s",
        "",
        "## Kalman filter, R sweep",
        "",
        "| R | alt RMSE [m] | climb RMSE [m/s] | baro RMSE [m] | ramp lag [s] |",
        "|---|---|---|---|---|",
    ]
    for r in report["r_sweep"]:
        lines.append(
            f"| {r['R']:g} | {r['alt_rmse_m']:.4f} | {r['climb_rmse_mps']:.4f} | {r['meas_rmse_m']:.4f} "
            f"| {r['ramp_lag_s']:.3f} |"
        )
    lines += [
        "",
        "## 10 m step",
        "",
        "| profile | overshoot % | peak climb m/s | within 2 % [s] | within 0.5 % [s] | saturated [s] "
        "| final error [m] |",
        "|---|---|---|---|---|---|---|",
    ]
    for key in ("step_paper", "step_shaped", "step_shipped"):
        m = report[key]
        lines.append(
            f"| {key} | {m['overshoot_pct']:.3f} | {m['peak_climb_mps']:.3f} | {m['t_within_2pct_s']:.2f} | "
            f"{m['t_within_0p5pct_s']:.2f} | {m['thrust_saturated_s']:.2f} | {m['final_error_m']:+.4f} |"
        )
    g = report["gains"]
    lines += ["", f"Gains: Kp = {g['ALT_KP']}, Ki = {g['ALT_KI']}, Kd = {g['ALT_KD']}, ξ_max = {g['ALT_IMAX']} m·s", ""]
    d = report["dob"]
    lines += [
        f"step_shipped: the raw step with the shipped disturbance observer, ALT_DOB_W = {d['ALT_DOB_W']} rad/s.",
        "",
    ]
    lines += beyond.markdown(report["beyond_paper"])
    lines += beyond.wind_markdown(report["beyond_wind"])
    lines += [f"![{f}]({f})" for f in files]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="vtol-paper", description="Reproduce the paper's experiments in-process.")
    ap.add_argument(
        "--out", default="build/paper", help="folder for report.md and the PNG figures (default %(default)s)"
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object with the figures on stdout")
    ap.add_argument("--seed", type=int, default=7, help="random seed (default %(default)s)")
    ap.add_argument("--no-plots", action="store_true", help="skip the figures")
    args = ap.parse_args(argv)
    report, traces = run_all(args.seed)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        files = [] if args.no_plots else _figures(out, traces)
        (out / "report.md").write_text(_markdown(report, files))
        (out / "report.json").write_text(json.dumps(report, indent=2))
    except OSError as exc:
        print(f"vtol-paper: cannot write the report to {out}: {exc.strerror}; choose another --out", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(report))
    else:
        print((out / "report.md").read_text())
        print(f"report written to {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

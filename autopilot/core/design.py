"""Design tools: linearisation at hover and the continuous linear-quadratic estimator (LQE).

Pure functions in the manner of python-control's ``control.lqe``: they return gains, the Riccati solution
and the closed-loop poles, and raise :class:`ConfigError` on bad shapes.

SciPy's matrix exponential (the filters' discretisation) is remembered: in the process, and across processes in a
:class:`ResultStore` the shell installs (:func:`use_store`), which keeps SciPy's result bit for bit. A vehicle whose
design was computed before, by any earlier vehicle on the machine, then starts without importing SciPy at all
(0.2–0.5 s of CPU, half of a start). SciPy is imported on the first result not remembered; :func:`preload` imports
it at once, for a realtime vehicle, where no tick may wait on an import (nor on the store's files: it has none).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .errors import ConfigError
from .model import VehicleModel


@dataclass(frozen=True)
class LinearModel:
    """ẋ = A·x + B·δu, y = C·x + D·δu, with x = [alt_m, climb_mps] and δu = u − u_eq."""

    A: np.ndarray  # (2, 2)
    B: np.ndarray  # (2, 1)
    C: np.ndarray  # (1, 2)
    D: np.ndarray  # (1, 1)
    u_eq: float


def linearise(model: VehicleModel, u_eq: float | None = None) -> LinearModel:
    """Jacobian of eq. 7 at the hover point (paper eq. 4–5).

    ∂ż/∂x = [[0, 1], [0, −B/m]], ∂z̈/∂u = 2·k_u·u_eq/m; the barometer measures altitude: C = [1, 0].
    """
    u0 = model.u_hover if u_eq is None else float(u_eq)
    a = np.array([[0.0, 1.0], [0.0, -model.drag_nspm / model.mass_kg]])
    b = np.array([[0.0], [2.0 * model.thrust_coeff_n * u0 / model.mass_kg]])
    c = np.array([[1.0, 0.0]])
    d = np.array([[0.0]])
    return LinearModel(A=a, B=b, C=c, D=d, u_eq=u0)


@dataclass(frozen=True)
class LqeResult:
    """Gain ``K`` (n, p), Riccati solution ``P`` (n, n) and estimator poles eig(A − K·C)."""

    K: np.ndarray
    P: np.ndarray
    poles: np.ndarray


def lqe(A, G, C, Q, R) -> LqeResult:
    """Continuous Kalman–Bucy gain for ẋ = A·x + G·w, y = C·x + v, E[wwᵀ] = Q, E[vvᵀ] = R.

    Solves A·P + P·Aᵀ − P·Cᵀ·R⁻¹·C·P + G·Q·Gᵀ = 0 and returns K = P·Cᵀ·R⁻¹ (the dual of LQR).
    """
    A, G, C = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, G, C))
    Q, R = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (Q, R))
    n = A.shape[0]
    if A.shape != (n, n) or G.shape[0] != n or C.shape[1] != n:
        raise ConfigError(f"lqe: inconsistent shapes A{A.shape} G{G.shape} C{C.shape}")
    if Q.shape != (G.shape[1], G.shape[1]) or R.shape != (C.shape[0], C.shape[0]):
        raise ConfigError(f"lqe: Q{Q.shape} must match G's columns and R{R.shape} C's rows")
    if np.any(np.linalg.eigvalsh(R) <= 0.0):
        raise ConfigError("lqe: R must be positive definite")
    import scipy.linalg  # here, on first use: the sim needs no SciPy, and a vehicle needs it only for new designs

    P = scipy.linalg.solve_continuous_are(A.T, C.T, G @ Q @ G.T, R)
    K = P @ C.T @ np.linalg.inv(R)
    return LqeResult(K=K, P=P, poles=np.linalg.eigvals(A - K @ C))


class ResultStore(Protocol):
    """Bytes by key, kept between processes (:class:`autopilot.shell.design_store.DesignStore`); a store that
    cannot answer returns None, and one that cannot keep a value drops it."""

    def get(self, key: bytes) -> bytes | None: ...

    def put(self, key: bytes, value: bytes) -> None: ...


class _Remembered:
    def __init__(self) -> None:
        self.store: ResultStore | None = None
        self.expm: dict[bytes, bytes] = {}


_REMEMBERED = _Remembered()


def use_store(store: ResultStore | None) -> None:
    """Remember SciPy's results in ``store`` too (None: in this process only)."""
    _REMEMBERED.store = store


def preload() -> None:
    """Import SciPy now rather than at the first result not remembered."""
    import scipy.linalg  # noqa: F401


def expm_key(a: np.ndarray) -> bytes:
    """What :func:`expm` is asked, as the store's key: the name, the shape and the float64 entries."""
    return b"expm" + struct.pack("<2q", *a.shape) + a.tobytes()


def expm(m: np.ndarray) -> np.ndarray:
    """``scipy.linalg.expm(m)`` of a square float matrix, bit for bit, from memory when it was computed before."""
    a = np.ascontiguousarray(m, dtype=float)
    key = expm_key(a)
    mem = _REMEMBERED.expm
    raw = mem.get(key)
    if raw is None:
        store = _REMEMBERED.store
        raw = store.get(key) if store is not None else None
        if raw is None or len(raw) != a.nbytes:
            import scipy.linalg

            raw = np.ascontiguousarray(scipy.linalg.expm(a), dtype=float).tobytes()
            if store is not None:
                store.put(key, raw)
        if len(mem) > 256:
            mem.clear()
        mem[key] = raw
    return np.frombuffer(raw, dtype=float).reshape(a.shape).copy()


def discretise(lin: LinearModel, Q_c: np.ndarray, R_c: float, dt_s: float):
    """Zero-order-hold discretisation of the model and the continuous noise intensities.

    Van Loan's method gives F = e^{A·dt}, B_d = ∫e^{Aτ}dτ·B and Q_d = ∫e^{Aτ}·Q_c·e^{Aᵀτ}dτ; a continuous
    measurement intensity R_c sampled every dt has variance R_d = R_c / dt. With these, the steady-state
    discrete gain divided by dt tends to the continuous LQE gain as dt → 0.

    Returns (F (2,2), B_d (2,1), Q_d (2,2), R_d (1,1)).
    """
    if not dt_s > 0.0:
        raise ConfigError(f"discretise: dt_s must be > 0, got {dt_s!r}")
    n = lin.A.shape[0]
    # Van Loan block matrix for F and Q_d.
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -lin.A
    m[:n, n:] = Q_c
    m[n:, n:] = lin.A.T
    e = expm(m * dt_s)
    F = e[n:, n:].T
    Q_d = F @ e[:n, n:]
    Q_d = 0.5 * (Q_d + Q_d.T)
    # Input matrix by the augmented exponential.
    mb = np.zeros((n + 1, n + 1))
    mb[:n, :n] = lin.A
    mb[:n, n:] = lin.B
    B_d = expm(mb * dt_s)[:n, n:]
    R_d = np.array([[R_c / dt_s]])
    return F, B_d, Q_d, R_d

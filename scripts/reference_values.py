#!/usr/bin/env python3
"""Reference numbers for the controller crate's unit tests (dev-only).

Why this exists: the LQR gains, Riccati solutions, ZOH matrices and fuzzy surfaces asserted
in services/controller/src/{riccati,lqr,fuzzy}.rs come from independent implementations
(python-control, SciPy, scikit-fuzzy) so that the Rust code is checked against someone
else's numbers, not its own. The Rust tests contain the numbers printed here and never run
Python; rerun this only to regenerate them after a model or preset change.

Usage (dev machines only; nothing in the build or CI needs it):

    python3 -m venv /tmp/pyenv
    /tmp/pyenv/bin/pip install control numpy scipy scikit-fuzzy networkx  # skfuzzy.control needs networkx
    /tmp/pyenv/bin/python scripts/reference_values.py

Floats are printed with repr(): the shortest text that round-trips to the same f64, i.e.
full double precision (at most 17 significant digits).

Fuzzy reference: skfuzzy's ControlSystem with every universe np.linspace(-1, 1, 201)
(resolution 0.01, so every triangle vertex and the crossings +-0.25, +-0.75 are grid
points). skfuzzy 0.5 adds the points where each consequent's clipping level meets its own
membership function and takes the exact centroid of the piecewise-linear interpolant on
that upsampled universe; the Rust side computes the exact centroid of the true aggregate.
"""

import numpy as np
import scipy.linalg as sl
import control
import skfuzzy as fuzz
from skfuzzy import control as ctrl

# --- The model: RobotModel::default() in shared-types/src/model.rs ----------------------
M, m, I, b, l, g = 0.0754, 1.0, 0.01094, 0.65, 0.157, 9.8
WHEEL_R = 0.0316
p = I * (M + m) + M * m * l * l

A_FULL = np.array([
    [0.0, 1.0, 0.0, 0.0],
    [0.0, -(I + m * l * l) * b / p, -(m * m * g * l * l) / p, 0.0],
    [0.0, 0.0, 0.0, 1.0],
    [0.0, m * l * b / p, m * g * l * (M + m) / p, 0.0],
])
# Our sign convention: -m l / p on the pitch row (the paper has +m l / p).
B_FULL = np.array([[0.0], [(I + m * l * l) / p], [0.0], [-m * l / p]])
A_PITCH = A_FULL[2:, 2:].copy()
B_PITCH = B_FULL[2:, :].copy()

# name, model, Q diagonal, R
PRESETS = [
    ("Q1R1", "pitch", [10.0, 100.0], 0.001),
    ("Q2R2", "pitch", [100.0, 1000.0], 0.0001),
    ("full", "full", [100.0, 10.0, 100.0, 1.0], 0.1),
]


def fmt(v):
    return repr(float(v))


def vec(vs):
    return "[" + ", ".join(fmt(v) for v in vs) + "]"


def mat(mm):
    return "[" + ", ".join(vec(row) for row in np.asarray(mm)) + "]"


def cvec(vs):
    return "[" + ", ".join("(%s, %s)" % (fmt(z.real), fmt(z.imag)) for z in vs) + "]"


def model(name):
    return (A_PITCH, B_PITCH) if name == "pitch" else (A_FULL, B_FULL)


def zoh(a, bb, dt):
    sysd = control.c2d(control.ss(a, bb, np.eye(a.shape[0]), 0), dt, "zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


def sorted_poles(e):
    return sorted(np.asarray(e).ravel(), key=lambda z: (z.real, z.imag))


def lqr_section():
    print("// ---- LQR (python-control %s, scipy %s) ----" % (control.__version__,
                                                            __import__("scipy").__version__))
    print("// pitch model A = %s, B = %s" % (mat(A_PITCH), vec(B_PITCH.ravel())))
    for name, mdl, qd, r in PRESETS:
        a, bb = model(mdl)
        q = np.diag(qd)
        k, x, e = control.lqr(a, bb, q, r)
        k = np.asarray(k).ravel()
        print("// %s (%s model, Q = diag%s, R = %s)" % (name, mdl, tuple(qd), r))
        print("  continuous K [N per state unit] = %s" % vec(k))
        print("  continuous X = %s" % mat(x))
        print("  continuous poles (sorted by re, im) = %s" % cvec(sorted_poles(e)))
        for rate in (1000.0, 10000.0):
            ad, bd = zoh(a, bb, 1.0 / rate)
            mags = np.abs(np.linalg.eigvals(ad - bd @ k.reshape(1, -1)))
            print("  continuous K sampled at %g Hz: max |eig(Ad - Bd K)| = %s -> %s"
                  % (rate, fmt(mags.max()), "stable" if mags.max() < 1 else "UNSTABLE"))
        for rate in (1000.0, 10000.0):
            if rate == 10000.0 and name != "Q1R1":
                continue
            ad, bd = zoh(a, bb, 1.0 / rate)
            kd, xd, ed = control.dlqr(ad, bd, q, r)
            kd = np.asarray(kd).ravel()
            print("  discrete %g Hz: Ad = %s" % (rate, mat(ad)))
            print("  discrete %g Hz: Bd = %s" % (rate, vec(bd.ravel())))
            print("  discrete %g Hz: K = %s" % (rate, vec(kd)))
            print("  discrete %g Hz: X = %s" % (rate, mat(xd)))
            print("  discrete %g Hz: |poles| = %s" % (rate, vec(sorted(np.abs(ed)))))
    # Pitch designs on the robot: the loop on [v, phi, phi_dot] (x is a pure integrator).
    a3, b3 = A_FULL[1:, 1:], B_FULL[1:, :]
    for name, _, qd, r in PRESETS[:2]:
        k, _, _ = control.lqr(A_PITCH, B_PITCH, np.diag(qd), r)
        k3 = np.array([[0.0, *np.asarray(k).ravel()]])
        poles = sorted_poles(np.linalg.eigvals(a3 - b3 @ k3))
        print("// %s continuous K on the robot [v, phi, phi_dot]: poles = %s" % (name, cvec(poles)))
        for rate in (1000.0, 10000.0):
            ad, bd = zoh(a3, b3, 1.0 / rate)
            mags = np.abs(np.linalg.eigvals(ad - bd @ k3))
            print("  sampled at %g Hz: max |z| = %s" % (rate, fmt(mags.max())))
        if name == "Q1R1":
            ad, bd = zoh(A_PITCH, B_PITCH, 1e-3)
            kd, _, _ = control.dlqr(ad, bd, np.diag(qd), r)
            kd3 = np.array([[0.0, *np.asarray(kd).ravel()]])
            ad3, bd3 = zoh(a3, b3, 1e-3)
            mags = np.abs(np.linalg.eigvals(ad3 - bd3 @ kd3))
            print("// Q1R1 discrete 1 kHz K on the robot: max |z| = %s" % fmt(mags.max()))
    # Textbook cases with known solutions, checked here too.
    xa = sl.solve_continuous_are(np.array([[0.0, 1.0], [0.0, 0.0]]),
                                 np.array([[0.0], [1.0]]), np.eye(2), np.eye(1))
    print("// double integrator CARE X = %s (analytic [[sqrt3, 1], [1, sqrt3]])" % mat(xa))
    xd = sl.solve_discrete_are(np.eye(1), np.eye(1), np.eye(1), np.eye(1))
    print("// scalar DARE a=b=q=r=1: X = %s (analytic golden ratio)" % mat(xd))


PAPER = [  # rows: de (LN SN M SP LP); columns: e (LN SN M SP LP); outputs HN N Z P HP = 0..4
    [0, 1, 2, 3, 3],
    [0, 1, 2, 4, 4],
    [0, 0, 2, 4, 4],
    [0, 1, 2, 3, 4],
    [1, 1, 2, 3, 4],
]
PD = [[min(max(i + j - 2, 0), 4) for j in range(5)] for i in range(5)]
UNIVERSE = np.linspace(-1.0, 1.0, 201)


def fuzzy_system(table):
    e = ctrl.Antecedent(UNIVERSE, "e")
    de = ctrl.Antecedent(UNIVERSE, "de")
    u = ctrl.Consequent(UNIVERSE, "u")  # centroid is the default defuzzification
    in_names = ["LN", "SN", "M", "SP", "LP"]
    out_names = ["HN", "N", "Z", "P", "HP"]
    peaks = [(-1, -1, -0.5), (-1, -0.5, 0), (-0.5, 0, 0.5), (0, 0.5, 1), (0.5, 1, 1)]
    for k, abc in enumerate(peaks):
        e[in_names[k]] = fuzz.trimf(UNIVERSE, list(abc))
        de[in_names[k]] = fuzz.trimf(UNIVERSE, list(abc))
        u[out_names[k]] = fuzz.trimf(UNIVERSE, list(abc))
    rules = [ctrl.Rule(de[in_names[i]] & e[in_names[j]], u[out_names[table[i][j]]])
             for i in range(5) for j in range(5)]
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))


def fuzzy_eval(sim, ev, dev):
    sim.input["e"] = ev
    sim.input["de"] = dev
    sim.compute()
    return sim.output["u"]


SPOTS = [(0.13, -0.37), (0.61, 0.08), (-0.92, 0.44), (0.3, 0.3), (0.05, 0.0),
         (-0.27, 0.71), (0.999, -0.999), (0.01, 0.02)]


def fuzzy_section():
    print("// ---- fuzzy (scikit-fuzzy %s, universes linspace(-1, 1, 201)) ----"
          % fuzz.__version__)
    for name, table in (("paper", PAPER), ("pd", PD)):
        sim = fuzzy_system(table)
        grid = np.linspace(-1.0, 1.0, 11)
        print("// %s surface 11x11: rows e = -1..1, columns de = -1..1 (step 0.2)" % name)
        print("[")
        for ev in grid:
            print("    %s," % vec([fuzzy_eval(sim, ev, dev) for dev in grid]))
        print("]")
        print("// %s spot values (e, de, u)" % name)
        for ev, dev in SPOTS:
            print("    (%s, %s, %s)," % (fmt(ev), fmt(dev), fmt(fuzzy_eval(sim, ev, dev))))


if __name__ == "__main__":
    lqr_section()
    fuzzy_section()

"""State estimation and delay compensation under the hardware profile, measured.

Three parts (docs/hardware.md, "State estimation and delay compensation"):

* ``velocity``: the estimators side by side on the same closed-loop runs
  (:func:`drake_rbfn.studies.estimation.shadow_estimates`): the RMS error of each one's
  velocity against the true velocity of the sample time, on the loop run with the filtered
  difference and on the loop run with the observer and predictor;
* ``lag``: the phase lag of each estimator's velocity at the sliding loops' crossover
  (480 rad/s), from the linearised joint (the plant's inertia and viscous friction, the
  current loop, the hold, the delay) against the observer's nominal inertia: the frequency
  response of v_estimate / v, exact at the samples;
* ``tracking``: each controller family on the circle and the line with the filtered
  difference, the observer, and the observer with the delay predictor (the same gains),
  under the profile and under a harsher condition (500 Hz, 2 samples of delay, 14 bits).

    python scripts/estimator_study.py velocity --duration 4
    python scripts/estimator_study.py lag
    python scripts/estimator_study.py tracking --duration 4 --json out/estimator_tracking.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings

import numpy as np

from drake_rbfn import load_mechanism, load_scenario, simulate
from drake_rbfn.plants import initial_state
from drake_rbfn.studies.estimation import shadow_estimates, velocity_rms
from drake_rbfn.systems.joint_observer import integrator_chain, observer_gains

FAMILIES = {"circle": ("circle_ctc", "circle_rbfn_tuned", "circle_rbfn_tuned_full",
                       "circle_slotine_li"),
            "linear": ("linear_ctc", "linear_rbfn_tuned", "linear_rbfn_tuned_full",
                       "linear_slotine_li")}
ESTIMATORS = {"difference": {"kind": "difference"},
              "observer": {"kind": "observer"},
              "observer + predictor": {"kind": "observer", "predict_delay": True}}
HARSHER = {"controller.sample_period_s": 0.002, "sensors.delay_samples": 2,
           "sensors.encoder_counts_per_rev": [16384.0]}


def scenario(name: str, duration_s: float, changes: dict | None = None, estimator=None):
    s = load_scenario(name, profile="hardware")
    s.duration_s, s.metric_window_start_s = duration_s, min(0.5, duration_s / 2)
    for key, value in (changes or {}).items():
        owner = s
        *parents, leaf = key.split(".")
        for part in parents:
            owner = getattr(owner, part)
        setattr(owner, leaf, value)
    for key, value in (estimator or {}).items():
        setattr(s.controller.estimator, key, value)
    return s


def velocity_part(args) -> dict:
    shadows = {"difference 100 Hz": {"kind": "difference", "filter_hz": 100.0}}
    for f in (100.0, 200.0):
        shadows[f"observer {f:g} Hz"] = {"kind": "observer", "bandwidth_hz": f}
        shadows[f"observer {f:g} Hz + predictor"] = {"kind": "observer", "bandwidth_hz": f,
                                                      "predict": True}
    shadows["observer 200 Hz, no disturbance"] = {"kind": "observer", "bandwidth_hz": 200.0,
                                                  "disturbance": False}
    shadows["linear model 200 Hz"] = {"kind": "observer", "bandwidth_hz": 200.0,
                                      "model": "linear"}
    results = {}
    for case in args.cases or ("circle_ctc", "circle_slotine_li", "linear_rbfn_tuned"):
        for loop, estimator in (("difference", None), ("observer + predictor",
                                                       ESTIMATORS["observer + predictor"])):
            started = time.perf_counter()
            run = shadow_estimates(scenario(case, args.duration, estimator=estimator), shadows)
            rms = velocity_rms(run, shadows, 0.5)
            speed = np.sqrt(np.mean(run["v"][run["t"] >= 0.5] ** 2, axis=0))
            key = f"{case}, loop with {loop}"
            results[key] = {name: e.tolist() for name, e in rms.items()}
            results[key]["rms speed"] = speed.tolist()
            print(f"{key} ({time.perf_counter() - started:.0f} s); RMS joint speed "
                  f"{np.round(speed, 3).tolist()} rad/s", flush=True)
            for name, e in rms.items():
                print(f"  {name:34s} " + "  ".join(f"{x * 1e3:8.2f}" for x in e) + " mrad/s")
    return results


# --------------------------------------------------------------------------- the phase lag
def _expm(M: np.ndarray) -> np.ndarray:
    """exp(M) by scaling and squaring a Taylor series (small, well-scaled matrices)."""
    norm = np.linalg.norm(M, 1)
    k = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0 else 0
    A, E, term = M / 2**k, np.eye(len(M)), np.eye(len(M))
    for i in range(1, 20):
        term = term @ A / i
        E = E + term
    for _ in range(k):
        E = E @ E
    return E


def joint_responses(z, T, m, Fv, current_hz):
    """(P_q, P_v): the sampled joint's position and velocity per held torque, at z."""
    wa = 2 * math.pi * current_hz
    A = np.array([[0, 1, 0], [0, -Fv / m, 1 / m], [0, 0, -wa]])
    B = np.array([0, 0, wa])
    M = np.zeros((4, 4))
    M[:3, :3], M[:3, 3] = A * T, B * T
    E = _expm(M)
    Phi, gamma = E[:3, :3], E[:3, 3]
    resolvents = [np.linalg.solve(zz * np.eye(3) - Phi, gamma) for zz in z]
    return np.array([r[0] for r in resolvents]), np.array([r[1] for r in resolvents])


def estimator_response(z, T, d, P_q, P_v, spec, m_hat):
    """v_estimate / v at z for the joint (P_q, P_v), the measurement d samples late."""
    if spec["kind"] == "difference":
        a = 1 - math.exp(-2 * math.pi * spec["filter_hz"] * T)
        D = (1 - 1 / z) / T * a / (1 - (1 - a) / z)
        return D * z ** (-d) * P_q / P_v
    order = 3 if spec.get("disturbance", True) else 2
    L = observer_gains([spec["bandwidth_hz"]], T, order)[0]
    Phi, C = integrator_chain(T, order), np.eye(order)[0]
    gamma = np.zeros(order)
    gamma[:2] = T * T / 2 / m_hat, T / m_hat
    K = np.eye(order) - np.outer(L, C)
    out = []
    for zz, pq, pv in zip(z, P_q, P_v, strict=True):
        y = zz ** (-d) * pq  # the measurement per torque
        u = zz ** (-d)  # the command paired with it
        x_bar = np.linalg.solve(zz * np.eye(order) - Phi @ K, Phi @ L * y + gamma * u)
        x_hat = K @ x_bar + L * y
        if spec.get("predict") and d > 0:
            x_hat = np.linalg.matrix_power(Phi, d) @ x_hat + sum(
                np.linalg.matrix_power(Phi, d - 1 - j) @ gamma * zz ** (-d + j)
                for j in range(d))
        out.append(x_hat[1] / pv)
    return np.array(out)


def lag_part(args) -> dict:
    s = load_scenario("circle_slotine_li", profile="hardware")
    true, nominal = load_mechanism("fivebar"), load_mechanism("fivebar", com_scale=0.9)
    q = initial_state(true, s.initial_point_m)[0][true.active_q_index]
    m, m_hat = true.dynamics.mass_matrix(q)[0, 0], nominal.dynamics.mass_matrix(q)[0, 0]
    results = {}
    for label, T, d in (("profile", 1e-3, 1), ("harsher", 2e-3, 2)):
        w = np.array([args.crossover])
        z = np.exp(1j * w * T)
        for Fv, what in ((s.plant.friction.viscous_Nms, "with friction"), (0.0, "no friction")):
            P_q, P_v = joint_responses(z, T, m, Fv, s.actuators.bandwidth_hz[0])
            specs = {"difference 100 Hz": {"kind": "difference", "filter_hz": 100.0}}
            for f in (100.0, 200.0):
                specs[f"observer {f:g} Hz"] = {"kind": "observer", "bandwidth_hz": f}
                specs[f"observer {f:g} Hz + predictor"] = {"kind": "observer",
                                                            "bandwidth_hz": f, "predict": True}
            for name, spec in specs.items():
                E = estimator_response(z, T, d, P_q, P_v, spec, m_hat)[0]
                key = f"{label}, {what}, {name}"
                results[key] = {"gain": abs(E), "phase_deg": math.degrees(np.angle(E))}
                print(f"{key:55s} |E| {abs(E):6.3f}  phase {math.degrees(np.angle(E)):+7.1f} deg")
    return results


# --------------------------------------------------------------------------- tracking
def tracking_part(args) -> dict:
    results = {}
    conditions = {"profile": {}, "harsher": HARSHER}
    for condition in args.conditions:
        for cases in FAMILIES.values():
            for case in cases:
                for label, estimator in ESTIMATORS.items():
                    s = scenario(case, args.duration, conditions[condition], estimator)
                    started = time.perf_counter()
                    try:
                        with warnings.catch_warnings():
                            warnings.simplefilter("ignore")
                            m = simulate(s).metrics
                        row = {"rms_mm": 1e3 * float(np.hypot(*m["ee_rms_error_m"].values())),
                               "saturated": [float(x) for x in m["saturated_fraction"]],
                               "peak_torque_Nm": [float(x) for x in m["peak_torque_Nm"]]}
                    except Exception as error:  # a diverged run is a result too
                        row = {"error": " ".join(str(error).split())[:200]}
                    results[f"{condition}|{case}|{label}"] = row
                    print(f"{condition:8s} {case:24s} {label:22s} "
                          + (f"{row['rms_mm']:8.4f} mm, saturated "
                             f"{np.round(np.multiply(row['saturated'], 100), 1).tolist()} %"
                             if "rms_mm" in row else row["error"])
                          + f" ({time.perf_counter() - started:.0f} s)", flush=True)
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("part", choices=("velocity", "lag", "tracking"))
    parser.add_argument("--duration", type=float, default=4.0, help="s, each run's length")
    parser.add_argument("--cases", nargs="*", default=None, help="velocity: the loops")
    parser.add_argument("--conditions", nargs="*", default=["profile", "harsher"])
    parser.add_argument("--crossover", type=float, default=480.0, help="rad/s, lag part")
    parser.add_argument("--json", default=None, help="write the results here")
    args = parser.parse_args(argv)
    results = {"velocity": velocity_part, "lag": lag_part, "tracking": tracking_part}[
        args.part](args)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"duration_s": args.duration, args.part: results}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Adapted parameters against their bounds: a long circle run of each adaptive controller.

Run:  python scripts/adaptive_bounds_study.py [--duration 60] [--drift-window 10]
          [--cases circle_rbfn_tuned circle_slotine_li circle_full] [--json OUT.json]
      python scripts/adaptive_bounds_study.py --table-from OUT.json   (reprint, no run)

For every adapted parameter group of each case (SAP plant at 1 ms, the scenario otherwise as
it is), prints the bound that applies, the range the group took over [0, T], the closest
approach to a bound (as a fraction of the bound's width; negative: outside), and the drift
over the last ``--drift-window`` seconds, ``max_k |x_k(T) - x_k(T - window)|``, in the group's
units and relative to its width (the bound's width when finite, else the group's own
excursion over [0, T], marked ``exc``).

Which bound applies:

* Slotine-Li: the projection box ``[lower, upper]`` of ``SlotineLiController`` (each lumped
  inertial parameter within the configured relative width of the nominal value; Coulomb and
  viscous coefficients in [0, max]; constant torques in [-bias_max, bias_max]).
* RBFN bank, any law, when configured: ``sigma_min <= sigma <= sigma_max``, ``|c_jk| <=
  centre_bound`` and ``||W_i|| <= weight_bound`` (the bank's smooth projection).
* Otherwise the invariant set the law implies with no projection. Weights-only (kind
  ``rbfn_weights``): c and sigma do not move (checked: zero change). Gradient law with
  ``kappa_W > 0`` and regressor ``R`` in (0, 1] (weights only): ``W_dot = -G |r| (sign(r) R +
  kappa_W W)`` drives each weight towards a point of [-1/kappa_W, 1/kappa_W], so ``|W_ij| <=
  max(|W_ij(0)|, 1/kappa_W)``. The paper's law (30)-(32) (circle_full) is the same with
  kappa = 1: ``|W_ij| <= max(|W_ij(0)|, 1)`` N m; its centre and width laws only scale them
  down (``c_dot = -G2 |r| c``), so ``c_jk`` stays between 0 and ``c_jk(0)`` and ``0 < sigma_ij
  <= sigma_ij(0)``. These are the bounds checked for the cases without a configured
  projection; none of them is enforced by a projection.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass

import numpy as np

from drake_rbfn.diagram import build_diagram
from drake_rbfn.scenario import load_scenario
from drake_rbfn.simulate import run

CASES = ("circle_rbfn_tuned", "circle_slotine_li", "circle_full")


@dataclass
class Group:
    """One group of adapted parameters and the bound that applies to it."""

    name: str
    t: np.ndarray  # (M,) s
    values: np.ndarray  # (M, n): each parameter's samples (for a ball: the norm, (M, 1))
    lower: np.ndarray  # (n,) lower bound (may be -inf)
    upper: np.ndarray  # (n,) upper bound (may be inf)
    bound: str  # what the bound is and where it comes from
    unit: str
    layer: np.ndarray | None = None  # (n,) the projection's boundary layer (None: none)
    span: np.ndarray | None = None  # (n,) the bound's width for relative figures (None: the box)

    def width(self) -> np.ndarray:
        return self.upper - self.lower if self.span is None else self.span


def _box(n, lower, upper) -> tuple[np.ndarray, np.ndarray]:
    return np.broadcast_to(np.asarray(lower, float), (n,)).copy(), np.broadcast_to(
        np.asarray(upper, float), (n,)).copy()


def rbfn_groups(handles, result) -> list[Group]:
    """W per joint, c and sigma of an RBFN bank with the bound that applies (module doc)."""
    s = handles.scenario
    cfg = s.controller.rbfn
    tuned = s.controller.kind == "rbfn_full"
    (t, W), (_, c), (_, sigma) = (result.adapted_parameters()[k] for k in ("W", "c", "sigma"))
    M, na = t.size, W.shape[1]
    groups = []
    for i in range(na):
        w = W[:, i, :]
        w0 = np.abs(w[0])
        if math.isfinite(cfg.weight_bound):
            # a ball: the norm has an upper bound only (its width, for relative figures, is
            # the bound)
            norm = np.linalg.norm(w, axis=-1)[:, np.newaxis]
            lo, up = _box(1, -np.inf, cfg.weight_bound)
            layer = np.full(1, cfg.projection_layer * cfg.weight_bound)
            groups.append(Group(f"||W_{i + 1}||", t, norm, lo, up, "projection", "N m", layer,
                                span=up.copy()))
            continue
        if cfg.law == "paper":
            cap, bound = np.maximum(w0, 1.0), "law (30)"
        elif cfg.leakage_weights > 0 and not tuned:
            cap = np.maximum(w0, 1.0 / cfg.leakage_weights)
            bound = "leakage"
        else:
            cap, bound = np.full(w0.shape, np.inf), "none"
        groups.append(Group(f"W_{i + 1}", t, w, -cap, cap, bound, "N m"))
    cflat = c.reshape(M, -1)
    sflat = sigma.reshape(M, -1)
    if not tuned:
        groups.append(Group("c", t, cflat, cflat[0], cflat[0], "fixed", "-"))
        groups.append(Group("sigma", t, sflat, sflat[0], sflat[0], "fixed", "-"))
        return groups
    clayer = None
    if math.isfinite(cfg.centre_bound):
        lo, up = _box(cflat.shape[1], -cfg.centre_bound, cfg.centre_bound)
        cbound = "projection"
        clayer = np.full(cflat.shape[1], cfg.projection_layer * cfg.centre_bound)
    elif cfg.law == "paper":
        lo, up = np.minimum(cflat[0], 0.0), np.maximum(cflat[0], 0.0)
        cbound = "law (31)"
    else:
        lo, up = _box(cflat.shape[1], -np.inf, np.inf)
        cbound = "none"
    groups.append(Group("c", t, cflat, lo, up, cbound, "-", clayer))
    slayer = None
    if cfg.sigma_min > 0 or math.isfinite(cfg.sigma_max):
        lo, up = _box(sflat.shape[1], cfg.sigma_min, cfg.sigma_max)
        sbound = "projection"
        span = cfg.sigma_max - cfg.sigma_min if math.isfinite(cfg.sigma_max) else cfg.sigma_min
        slayer = np.full(sflat.shape[1], cfg.projection_layer * span)
    elif cfg.law == "paper":
        lo, up = np.zeros(sflat.shape[1]), sflat[0].copy()
        sbound = "law (32)"
    else:
        lo, up = _box(sflat.shape[1], 0.0, np.inf)
        sbound = "sigma > 0"
    groups.append(Group("sigma", t, sflat, lo, up, sbound, "-", slayer))
    return groups


def slotine_li_groups(handles, result) -> list[Group]:
    """One group per theta_hat component, bounded by the controller's projection box."""
    controller = handles.systems["slotine_li"]
    t, theta = result.adapted_parameters()["theta_hat"]
    return [
        Group(name, t, theta[:, [k]], controller.lower[[k]], controller.upper[[k]],
              "projection", "", controller.layer[[k]])
        for k, name in enumerate(controller.parameter_names)
    ]


BOUNDS = {
    "projection": "enforced by the controller's smooth projection (configured bounds)",
    "leakage": "invariant of the gradient weight law with leakage, no projection: "
               "|W_ij| <= max(|W_ij(0)|, 1 / kappa_W)",
    "law (30)": "invariant of the paper's weight law (30), no projection: "
                "|W_ij| <= max(|W_ij(0)|, 1) N m",
    "law (31)": "invariant of the paper's centre law (31), no projection: c_jk between 0 and "
                "c_jk(0)",
    "law (32)": "invariant of the paper's width law (32), no projection: 0 < sigma <= sigma(0)",
    "fixed": "not adapted (weights only): must not change",
    "sigma > 0": "no bound but positivity (the bank stops the run otherwise)",
    "none": "no bound applies",
}


def _finite(value) -> float | None:
    return float(value) if math.isfinite(value) else None


def group_summary(g: Group, drift_window_s: float) -> dict:
    """Range, closest approach to a bound, violation and end drift of one group."""
    x = g.values
    violation = max(0.0, float(np.max(g.lower - x)), float(np.max(x - g.upper)))
    width = g.width()
    finite = np.isfinite(width) & (width > 0)
    fixed = bool(np.all(width == 0))
    margin = None
    if finite.any():  # closest approach to a finite bound, as a fraction of the width
        gap = np.minimum(x[:, finite] - g.lower[finite], g.upper[finite] - x[:, finite])
        margin = float(np.min(gap / width[finite]))
    t_end = g.t[-1]
    k0 = int(np.argmin(np.abs(g.t - (t_end - drift_window_s))))
    drift = np.abs(x[-1] - x[k0])
    excursion = x.max(axis=0) - x.min(axis=0)
    moving = excursion > 0
    in_layer = None
    if g.layer is not None:  # samples where the projection can act on some component
        near = (x - g.lower < g.layer) | (g.upper - x < g.layer)
        in_layer = float(np.mean(np.any(near, axis=1)))
    return {
        "group": g.name, "count": int(x.shape[1]), "bound": g.bound, "unit": g.unit,
        # the bound's extremes over the group (None: infinite)
        "lower": _finite(g.lower.min()), "upper": _finite(g.upper.max()),
        "min": float(x.min()), "max": float(x.max()),
        "closest_to_bound_fraction": margin,
        "max_violation": violation, "inside": violation == 0.0,
        "fixed": fixed,
        "in_layer_fraction": in_layer,
        "drift_window_s": [float(g.t[k0]), float(t_end)],
        "drift_abs": float(np.max(drift)),
        # max_k drift_k / width_k over the parameters with a finite bound of non-zero width
        "drift_rel_bound": float(np.max(drift[finite] / width[finite])) if finite.any() else None,
        # max_k drift_k / excursion_k over [0, T] (1: the last window spans the whole range)
        "drift_rel_excursion": float(np.max(drift[moving] / excursion[moving]))
        if moving.any() else 0.0,
    }


def case_summary(s, drift_window_s: float) -> dict:
    """Run scenario ``s`` as it is and summarise every adapted parameter group."""
    handles = build_diagram(s)
    result = run(handles)
    if s.controller.kind == "slotine_li":
        groups = slotine_li_groups(handles, result)
    else:
        groups = rbfn_groups(handles, result)
    rms = result.metrics["ee_rms_error_m"]
    return {
        "controller": s.controller.kind,
        "law": s.controller.rbfn.law if s.controller.kind.startswith("rbfn") else None,
        "ee_rms_error_norm_m": math.hypot(rms["x"], rms["y"]),
        "wall_time_s": result.metrics["wall_time_s"],
        "groups": [group_summary(g, drift_window_s) for g in groups],
    }


def study(cases=CASES, duration_s: float = 60.0, drift_window_s: float = 10.0) -> dict:
    """Run each case on SAP (1 ms) for ``duration_s`` and summarise every parameter group."""
    out = {"duration_s": duration_s, "drift_window_s": drift_window_s, "cases": {}}
    for case in cases:
        s = load_scenario(case)
        s.plant.kind = "sap"
        s.duration_s = duration_s
        out["cases"][case] = case_summary(s, drift_window_s)
    return out


def _fmt(value, digits=3) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def table(summary: dict) -> str:
    """The printed table: one row per parameter group."""
    w = summary["drift_window_s"]
    lines = [
        f"adapted parameters over a {summary['duration_s']:g} s circle run (SAP, 1 ms); drift: "
        f"max_k |x_k(T) - x_k(T - {w:g} s)|",
        f"{'case':18s} {'group':56s} {'n':>3s} {'bound':10s} {'lower':>9s} {'upper':>9s} "
        f"{'min':>10s} {'max':>10s} {'closest':>8s} {'layer':>6s} {'inside':>6s} {'drift':>9s} "
        f"{'/width':>8s} {'/exc':>8s}",
    ]
    for case, entry in summary["cases"].items():
        for g in entry["groups"]:
            share = g["in_layer_fraction"]
            layer = "-" if share is None else f"{share:.1%}"
            lines.append(
                f"{case:18s} {g['group'][:56]:56s} {g['count']:3d} {g['bound']:10s} "
                f"{_fmt(g['lower'], 4):>9s} {_fmt(g['upper'], 4):>9s} "
                f"{g['min']:10.4g} {g['max']:10.4g} "
                f"{_fmt(g['closest_to_bound_fraction']):>8s} "
                f"{layer:>6s} "
                f"{'yes' if g['inside'] else 'NO':>6s} {g['drift_abs']:9.2e} "
                f"{_fmt(g['drift_rel_bound'], 2):>8s} {_fmt(g['drift_rel_excursion'], 2):>8s}"
            )
        lines.append(
            f"{'':18s} RMS end-effector error norm over [0.5 s, T] "
            f"{1e3 * entry['ee_rms_error_norm_m']:.4f} mm; wall {entry['wall_time_s']:.0f} s"
        )
    lines.append(
        "lower/upper: the bound's extremes over the group; closest: min over [0, T] and the "
        "group of the distance to the nearer finite bound / the bound's width (0: on it, < 0: "
        "outside); layer: share of the samples with a component inside the projection's "
        "boundary layer (where it can act); /width: max of drift / the bound's width; /exc: max "
        "of drift / the parameter's own excursion over [0, T]"
    )
    used = dict.fromkeys(g["bound"] for e in summary["cases"].values() for g in e["groups"])
    lines += [f"  {tag}: {BOUNDS[tag]}" for tag in used]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="s, each run's length")
    parser.add_argument("--drift-window", type=float, default=10.0, help="s, the end window")
    parser.add_argument("--cases", nargs="*", default=list(CASES))
    parser.add_argument("--json", default=None, help="write the summary to this JSON file")
    parser.add_argument("--table-from", default=None,
                        help="print the table of a JSON file written by --json; run nothing")
    args = parser.parse_args()
    if args.table_from:
        with open(args.table_from) as f:
            print(table(json.load(f)))
        return
    summary = study(args.cases, args.duration, min(args.drift_window, args.duration))
    print(table(summary))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=1)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()

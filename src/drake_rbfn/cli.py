"""The ``drake-rbfn`` command line."""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path


def _cmd_demo(args) -> int:
    import numpy as np
    from pydrake.systems.analysis import SimulatorConfig

    from .studies.demo import run_pd_demo

    print(
        f"PD-driven motion of the five-bar: plant={args.plant}, time step={args.time_step} s, "
        f"duration={args.duration} s ...",
        flush=True,
    )
    result = run_pd_demo(
        plant=args.plant,
        time_step_s=args.time_step,
        duration_s=args.duration,
        simulator_config=SimulatorConfig(),
    )
    q_a = result.q_active
    print(f"  samples: {result.t.size}, wall time: {result.wall_time_s:.2f} s")
    print(f"  final active angles: {np.degrees(q_a[-1]).round(3).tolist()} deg")
    print(f"  max loop-closure error: {result.loop_closure_error_m.max():.3e} m")
    return 0


def _cmd_reproduce(args) -> int:
    from .studies.reproduce import reproduce

    _check_jobs(args.jobs)
    start = time.perf_counter()
    try:
        summary = reproduce(args.out, plant=args.plant, jobs=args.jobs,
                            figures=not args.no_figures, animate=args.animate)
    except RuntimeError as error:  # failed cases; the others are written
        print(f"drake-rbfn reproduce: {error}", file=sys.stderr)
        return 1
    print(f"wall time: simulations {summary['total_wall_time_s']:.1f} s, "
          f"whole command {time.perf_counter() - start:.1f} s")
    print((args.out / "summary.md").read_text())
    return 0


def _check_jobs(jobs: int | None) -> None:
    if jobs is not None and jobs < 1:
        raise ValueError(f"--jobs {jobs}: expected at least 1")


def _cmd_compare(args) -> int:
    from .studies.compare import compare

    _check_jobs(args.jobs)

    start = time.perf_counter()
    try:
        cases = {} if args.cases is None else {"cases": [c for c in args.cases.split(",") if c]}
        compare(args.out, plant=args.plant, jobs=args.jobs, duration_s=args.duration,
                figures=not args.no_figures, profile=args.profile, tuned=args.tuned or (),
                **cases)
    except RuntimeError as error:  # failed cases; the others are written
        print(f"drake-rbfn compare: {error}", file=sys.stderr)
        return 1
    print(f"whole command {time.perf_counter() - start:.1f} s")
    print((args.out / "comparison.md").read_text())
    return 0


def _cmd_simulate(args) -> int:
    import json

    import numpy as np

    from .simulate import simulate

    scenario = _scenario_from_args(args)
    print(f"simulating {scenario.name} ({scenario.controller.kind} on the {scenario.plant.kind} "
          f"plant, {scenario.duration_s} s) ...", flush=True)
    result = simulate(scenario, progress=lambda f: print(f"  {100 * f:3.0f} %", flush=True))
    args.out.mkdir(parents=True, exist_ok=True)
    series = {
        name: getattr(result, name)
        for name in ("t", "q", "v", "q_a", "v_a", "q_d", "v_d", "p", "p_d", "tau",
                     "loop_closure_error_m")
    }
    series.update(result.tau_parts)
    if result.rbfn_parameters is not None:
        series["rbfn_t"] = result.rbfn_t
        series["rbfn_parameters"] = result.rbfn_parameters
    if result.theta_hat is not None:
        series["theta_t"] = result.theta_t
        series["theta_hat"] = result.theta_hat
    np.savez_compressed(args.out / f"{scenario.name}_timeseries.npz", **series)
    metrics = {**result.metrics, "simulator_stats": result.stats, "scenario": scenario.name}
    if result.loop_margins is not None:  # a sampled loop's margins (and their warning)
        metrics["loop_margins"] = result.loop_margins
    (args.out / f"{scenario.name}_metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    print(f"  {_error_line(result.metrics)}")
    print(f"wrote {args.out / (scenario.name + '_timeseries.npz')} and the metrics JSON")
    return 0


def _error_line(m: dict) -> str:
    """The RMS errors over the metric window, each task coordinate (mm; phi in mrad)."""
    parts = [f"{c} {1e3 * value:.3f} mm" for c, value in m["ee_rms_error_m"].items()]
    parts += [f"{c} {1e3 * value:.3f} mrad" for c, value in m.get("ee_rms_error_rad", {}).items()]
    return f"RMS e over window: {', '.join(parts)}; wall {m['wall_time_s']:.1f} s"


def _cmd_sweep(args) -> int:
    import json
    import os

    from .studies.sweep import MARKDOWN_FILE, PLOT_FILE, expand, load_sweep_spec, sweep

    spec = load_sweep_spec(args.spec)
    if args.profile:
        spec.profile = args.profile
        expand(spec)  # validated with the profile
    if args.dry_run:
        runs = expand(spec)
        print(f"sweep {spec.name}: {len(runs)} runs (validated)")
        for r in runs:
            print(f"  {r.run_id}  {r.base}  {json.dumps(r.params)}")
        return 0
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers {args.workers}: expected at least 1")
    workers = args.workers or os.cpu_count() or 1
    client, executor, where = _dask_executor(args.scheduler, workers)
    print(f"sweep {spec.name} on {where}, results in {args.out}", flush=True)

    table = _interruptible(
        lambda: sweep(spec, executor=executor, workers=workers, out_dir=args.out,
                      retry_failed=args.retry_failed, progress=True, plot=not args.no_plot,
                      log=print),
        client, executor,
        f"the finished runs are in {args.out}; run the same command again to resume")
    if table is None:
        return 130
    c = table.counts()
    plot = f" and {args.out / PLOT_FILE}" if not args.no_plot and len(table) else ""
    if plot and spec.one_at_a_time:
        plot += f", {args.out / MARKDOWN_FILE}"
    print(f"{len(table)}/{table.total} runs recorded: {c['ok']} ok, {c['diverged']} diverged, "
          f"{c['stalled']} stalled, {c['failed']} failed; wrote {table.path}{plot}")
    if table.lost:
        print(f"{len(table.lost)} runs got no outcome (worker failures); run the same command "
              "again to retry them", file=sys.stderr)
        return 1
    return 0


def _interruptible(run, client, executor, interrupted: str):
    """``run()``, ended by SIGTERM (a job scheduler, kill) as by Ctrl-C: then the line
    ``interrupted: ...`` on stderr and None. A Dask client is closed either way."""
    import signal

    def stop(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        return run()
    except KeyboardInterrupt:
        print(f"\ninterrupted: {interrupted}", file=sys.stderr)
        return None
    finally:
        signal.signal(signal.SIGTERM, previous)
        if client is not None:
            executor.shutdown(wait=False)
            client.close()


def _dask_executor(scheduler: str | None, workers: int):
    """``(client, executor, where)``: the Dask cluster at ``scheduler``'s executor, or
    ``(None, None, "N local processes")`` without one."""
    if not scheduler:
        return None, None, f"{workers} local process{'es' if workers > 1 else ''}"
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("--scheduler needs Dask: pip install 'drake_rbfn[dask]'") from None
    try:
        client = Client(scheduler)
    except OSError as error:
        raise ValueError(f"cannot reach the Dask scheduler {scheduler}: {error}") from None
    return client, client.get_executor(), f"the Dask cluster at {scheduler}"


def _cmd_tune(args) -> int:
    import os

    from .studies.tune import SUMMARY_FILE, load_tune_spec, tune

    spec = load_tune_spec(args.spec)
    for name in ("workers", "trials", "batch"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise ValueError(f"--{name} {value}: expected at least 1")
    workers = args.workers or min(spec.batch_size if args.batch is None else args.batch,
                                  os.cpu_count() or 1)
    client, executor, where = _dask_executor(args.scheduler, workers)
    print(f"tune {spec.name} on {where}, the study and its outputs in {args.out}", flush=True)

    result = _interruptible(
        lambda: tune(spec, out_dir=args.out, trials=args.trials, duration_s=args.duration,
                     profile=args.profile, batch_size=args.batch, workers=workers,
                     executor=executor, storage=args.storage, figures=not args.no_figures,
                     log=lambda line: print(line, flush=True)),
        client, executor,
        f"the finished trials are in the study ({args.out}); run the same command again to "
        "resume")
    if result is None:
        return 130
    print((args.out / SUMMARY_FILE).read_text(), end="")
    print("wrote " + ", ".join(str(p) for p in result.files))
    if result.lost:
        print(f"{len(result.lost)} trials got no outcome (worker failures); run the same command "
              "again to retry them", file=sys.stderr)
        return 1
    return 0


def _scenario_from_args(args):
    """The scenario named by ``args.scenario`` with the --plant/--time-step/--duration overrides."""
    from .scenario import load_scenario, shorten, validate_scenario

    scenario = load_scenario(args.scenario, profile=getattr(args, "profile", None))
    if args.plant:
        scenario.plant.kind = args.plant
    if args.time_step:
        scenario.plant.time_step_s = args.time_step
    if args.duration:
        shorten(scenario, args.duration)
    validate_scenario(scenario)
    return scenario


def _cmd_design(args) -> int:
    from .diagram import design_for_loop
    from .loop_design import report_lines
    from .scenario import load_scenario, scenario_to_yaml

    for flag, value, ok, expected in (
            ("--phase-margin", args.phase_margin, lambda x: 0 < x < 90, "in (0, 90) deg"),
            ("--gain-margin", args.gain_margin, lambda x: x >= 0, ">= 0 dB")):
        if value is not None and not ok(value):
            raise ValueError(f"{flag} {value:g}: expected a value {expected}")
    scenario = load_scenario(args.scenario, profile=args.profile)
    report = design_for_loop(scenario, phase_margin_deg=args.phase_margin,
                             gain_margin_db=args.gain_margin)
    print("\n".join(report_lines(report)))
    designed = report.designed
    designed.name = f"{scenario.name}_designed"
    out = args.out or Path("out") / f"{designed.name}.yaml"
    out.parent.mkdir(parents=True, exist_ok=True)
    target = report.designs[0].margins
    out.write_text(
        f"# {scenario.name}" + (f" under the {scenario.profile} profile" if scenario.profile
                                else "")
        + ", its gains designed for the sampled loop by drake-rbfn design (docs/hardware.md"
        f"#designed-for-the-loop); worst phase margin {target.phase_margin_deg:.1f} deg\n"
        + scenario_to_yaml(designed))
    print(f"wrote {out} (drake-rbfn simulate {out})")
    return 0


def _cmd_diagram(args) -> int:
    from .diagram import build_diagram
    from .viz.visualization import GRAPHVIZ_INSTALL_HINT, write_diagram

    scenario = _scenario_from_args(args)
    out = args.out or Path("out") / f"{scenario.name}_diagram.svg"
    diagram = build_diagram(scenario).diagram
    written = write_diagram(diagram, out, max_depth=args.max_depth)
    if written != out:
        print(f"drake-rbfn: Graphviz's dot was not found, so wrote the Graphviz source {written} "
              f"instead of {out}; {GRAPHVIZ_INSTALL_HINT}", file=sys.stderr)
        return 1
    print(f"wrote {written} (the diagram {diagram.get_name()})")
    return 0


def _cmd_animate(args) -> int:
    from .viz.visualization import animate

    scenario = _scenario_from_args(args)
    out = args.out or Path("out") / f"{scenario.name}.html"
    print(f"animating {scenario.name} ({scenario.controller.kind} on the {scenario.plant.kind} "
          f"plant, {scenario.duration_s} s) ...", flush=True)
    path, animation = animate(
        scenario, out, progress=lambda f: print(f"  {100 * f:3.0f} %", flush=True)
    )
    print(f"  {_error_line(animation.result.metrics)}")
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB): a self-contained page, open it "
          "in a browser (no server or network needed); Open Controls > Animations to replay")
    return 0


def _cmd_mechanism_check(args) -> int:
    from .mechanisms.check import check_mechanism

    if args.samples < 0:
        raise ValueError(f"--samples {args.samples}: expected 0 or more")
    report = check_mechanism(args.mechanism, samples=args.samples, radius_m=args.radius)
    if args.scenario:
        from .studies.mechanism_check import add_plant_comparison

        add_plant_comparison(report, args.scenario)
    print("\n".join(report.lines()))
    return report.exit_status


def _floats(text: str, what: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"{what} {text!r}: expected comma-separated numbers") from None


def _cmd_mechanism_init(args) -> int:
    import shlex

    from .mechanisms.check import check_mechanism
    from .mechanisms.draft import PLANES, draft_description

    body, _, point = args.task.partition(":")
    point_m = _floats(point, f"--task {args.task}: the point") if point else [0.0, 0.0, 0.0]
    if args.frame_rpy is not None:
        rpy = _floats(args.frame_rpy, "--frame-rpy")
        if len(rpy) != 3:
            raise ValueError(f"--frame-rpy {args.frame_rpy}: expected three angles R,P,Y (rad)")
    else:
        rpy = list(PLANES[args.plane or "xy"])
    guesses = {}
    for item in args.guess:
        joint, sep, value = item.partition("=")
        if not sep or not joint:
            raise ValueError(f"--guess {item!r}: expected JOINT=VALUE (rad or m; VALUE,VALUE for "
                             "a joint of several positions)")
        guesses[joint] = _floats(value, f"--guess {item}:")
    out = args.out or args.urdf.with_suffix(".yaml")
    if out.exists() and not args.force:
        raise ValueError(f"--out {out} exists: give another --out or --force to replace it")
    draft = draft_description(
        args.urdf,
        active_joints=[j for j in args.active.split(",") if j],
        task_body=body,
        point_m=point_m,
        coordinates=args.coordinates.split(",") if args.coordinates else None,
        frame_rpy_rad=rpy,
        guesses=guesses,
        yaml_path=out,
        command=shlex.join(["drake-rbfn", "mechanism", "init", *args.argv]),
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(draft.yaml_text)
    print(f"wrote {out}: the loops closed from the guess (gap {draft.gap_m:.2g} m), "
          f"singularity measures type I {draft.measures.type1:.3g}, type II "
          f"{draft.measures.type2:.3g}; its check:")
    report = check_mechanism(out, samples=args.samples)
    print("\n".join(report.lines()))
    return report.exit_status


def _wire_scenario(args):
    """The scenario of a wire command: ``_scenario_from_args`` and ``--sample-period``."""
    from .scenario import validate_scenario

    scenario = _scenario_from_args(args)
    if args.sample_period:
        scenario.controller.sample_period_s = args.sample_period
        validate_scenario(scenario)
    return scenario


def _open_lcm(url: str):
    """``lcm.LCM(url)``; a bad URL is a one-line ``ValueError``."""
    import lcm

    try:
        return lcm.LCM(url)
    except RuntimeError:
        raise ValueError(f"--lcm {url!r}: LCM cannot open it; expected e.g. memq:// or "
                         "udpm://239.255.76.67:7667?ttl=0") from None


def _terminate_as_interrupt() -> None:
    """SIGTERM (``kill``, ``drake-rbfn wire`` stopping a process) ends a wire process as
    Ctrl-C does: its outputs and log are written and closed on the way out."""
    import signal

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)


def _cmd_robot(args) -> int:
    from .wire.realtime import WireError, set_fifo_priority
    from .wire.robot import Robot, run_robot, summary_line, write_robot_outputs

    scenario = _wire_scenario(args)
    lc = _open_lcm(args.lcm)
    set_fifo_priority(args.rt_priority)
    robot = Robot(scenario, lc, watchdog_periods=args.watchdog_periods,
                  realtime_rate=args.realtime, say=lambda line: print(line, flush=True))
    print(f"robot: {scenario.name} ({scenario.plant.kind} plant, sensors at "
          f"{1 / robot.period_s:g} Hz, {scenario.duration_s:g} s at {args.realtime:g} x real "
          f"time) on {args.lcm}; waiting for the controller", flush=True)
    _terminate_as_interrupt()
    status = 0
    try:
        run_robot(robot, lc, startup_timeout_s=args.startup_timeout)
    except WireError as error:
        print(error, file=sys.stderr, flush=True)
        if not robot.log.rows:
            return 1
        status = 1  # the plant failed: what ran up to there is written
    except KeyboardInterrupt:
        print(f"robot: interrupted at t = {robot.k * robot.period_s:.6g} s", flush=True)
        status = 130
        if not robot.log.rows:
            return status
        robot.finish()
    paths = write_robot_outputs(robot, args.out)
    print(f"wrote {', '.join(map(str, paths))}")
    print(summary_line(robot), flush=True)
    return status


def _cmd_control(args) -> int:
    from .wire.control import WireController, run_controller, write_controller_outputs
    from .wire.realtime import WireError, set_fifo_priority

    scenario = _wire_scenario(args)
    lc = _open_lcm(args.lcm)
    set_fifo_priority(args.rt_priority)
    log = None
    if args.log:
        import lcm

        args.log.parent.mkdir(parents=True, exist_ok=True)
        log = lcm.EventLog(str(args.log), "w", overwrite=True)
    _terminate_as_interrupt()
    status, stop, controller = 0, "", None
    try:
        controller = WireController(scenario, lc, log=log, realtime_rate=args.realtime,
                                    say=lambda line: print(line, flush=True))
        print(f"control: {scenario.name} ({scenario.controller.kind}, every "
              f"{controller.period_s * 1e3:g} ms) on {args.lcm}"
              + (f", logging to {args.log}" if log else "") + "; waiting for status",
              flush=True)
        stop = run_controller(controller, lc, startup_timeout_s=args.startup_timeout,
                              stop_after_s=args.stop_after)
    except WireError as error:
        print(error, file=sys.stderr, flush=True)
        if controller is None or controller.last is None:
            return 1
        stop, status = str(error), 1  # a step failed: what ran up to there is written
    except KeyboardInterrupt:
        stop, status = "control: interrupted", 130
    finally:
        if log is not None:
            log.close()
    if status != 1:  # a failed step's line is said already
        print(stop, flush=True)
    paths = write_controller_outputs(controller, args.out, stop=stop)
    print(f"wrote {', '.join(map(str, paths))}")
    print(controller.summary_line(), flush=True)
    return status


def _cmd_replay(args) -> int:
    from .wire.replay import replay

    scenario = _wire_scenario(args)
    result = replay(args.log, scenario)
    for line in result.lines:
        print(f"  (the controller said) {line}")
    print(result.line())
    return 0 if result.identical else 1


def _cmd_wire(args) -> int:
    from .studies.wire import run_wire
    from .wire.realtime import WireError

    scenario = _wire_scenario(args)
    try:
        report = run_wire(scenario, args.out, lcm_url=args.lcm, realtime_rate=args.realtime,
                          rt_priority=args.rt_priority,
                          say=lambda line: print(line, flush=True))
    except WireError as error:
        print(error, file=sys.stderr, flush=True)
        return 1
    c, r = report["controller"], report["robot"]
    print(f"wire: {c['late_steps']} late steps ({100 * c['late_fraction']:.3g} %), "
          f"{r['stale_samples']} stale samples ({100 * r['stale_fraction']:.3g} %), wire delay "
          f"median {r.get('wire_delay_median_s', float('nan')) * 1e6:.0f} us; RMS error "
          f"{100 * report['comparison']['relative_difference']:+.3g} % against in process; "
          + ("replay bit for bit" if report["replay"]["identical"] else "replay differs"))
    failed = any(report["exit_status"].values())
    return 0 if report["replay"]["identical"] and not failed else 1


def _add_scenario_arguments(parser) -> None:
    parser.add_argument("scenario", help="scenario name (e.g. circle_full) or YAML file")
    parser.add_argument("--plant", choices=["sap", "reduced"], default=None)
    parser.add_argument("--time-step", type=_positive_float, default=None, help="SAP step, s")
    parser.add_argument("--duration", type=_positive_float, default=None,
                        help="simulated time, s")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a value > 0")
    return value


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-rbfn",
        description="Adaptive RBFN tracking control of parallel manipulators (Le & Kang 2014).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser(
        "demo", help="run a PD-driven motion of a plant and print the loop-closure error"
    )
    demo.add_argument("--plant", choices=["sap", "reduced"], default="sap")
    demo.add_argument("--time-step", type=_positive_float, default=1e-3, help="SAP step, s")
    demo.add_argument("--duration", type=_positive_float, default=2.0, help="simulated time, s")
    demo.set_defaults(func=_cmd_demo)

    rep = sub.add_parser(
        "reproduce",
        help="run the paper's six cases; write summary.json, summary.md and figures/",
    )
    rep.add_argument("--out", type=Path, default=Path("out/reproduction"), help="output folder")
    rep.add_argument("--plant", choices=["sap", "reduced"], default="sap")
    rep.add_argument("--jobs", type=int, default=None, help="worker processes (default: 2)")
    rep.add_argument("--no-figures", action="store_true", help="skip the figures")
    rep.add_argument("--animate", action="store_true",
                     help="also write animations/CASE.html, a Meshcat recording of each case")
    rep.set_defaults(func=_cmd_reproduce)

    cmp_ = sub.add_parser(
        "compare",
        help="run every controller on both paths; write comparison.json, comparison.md, figures/",
    )
    cmp_.add_argument("--out", type=Path, default=Path("out/comparison"), help="output folder")
    cmp_.add_argument("--plant", choices=["sap", "reduced"], default="sap")
    cmp_.add_argument("--jobs", type=int, default=None, help="worker processes (default: 2)")
    cmp_.add_argument("--duration", type=_positive_float, default=None,
                      help="simulated time of every case, s (default: each scenario's)")
    cmp_.add_argument("--no-figures", action="store_true", help="skip the figures")
    cmp_.add_argument("--profile", default=None,
                      help="apply a profile to every case (e.g. hardware: scenarios/profiles/)")
    cmp_.add_argument("--tuned", nargs="+", default=None, metavar="DIR",
                      help="tune output folders (drake-rbfn tune --out DIR): their best.yaml "
                      "beside the cases, recorded with the study and its trial count")
    cmp_.add_argument("--cases", default=None, metavar="A,B,...",
                      help="the scenarios to compare (names or YAML paths; default: every "
                      "controller on the paper's two paths); one computed-torque case per path "
                      "is the baseline of the ratios")
    cmp_.set_defaults(func=_cmd_compare)

    sim = sub.add_parser(
        "simulate", help="run one scenario (a name or a YAML path); write time series + metrics"
    )
    sim.add_argument("scenario", help="scenario name (e.g. circle_full) or YAML file")
    sim.add_argument("--plant", choices=["sap", "reduced"], default=None)
    sim.add_argument("--time-step", type=_positive_float, default=None, help="SAP step, s")
    sim.add_argument("--duration", type=_positive_float, default=None, help="simulated time, s")
    sim.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    sim.add_argument("--profile", default=None,
                     help="apply a profile (e.g. hardware: scenarios/profiles/)")
    sim.set_defaults(func=_cmd_simulate)

    swp = sub.add_parser(
        "sweep",
        help="run a parameter sweep (a name from scenarios/sweeps/ or a YAML spec); resumable",
    )
    swp.add_argument("spec", help="sweep spec: a name (mismatch, disturbance, robustness) or a "
                     "YAML file")
    swp.add_argument("--out", type=Path, required=True,
                     help="output folder: results.csv (one row a run), failures.log, summary.png "
                     "(and summary.md for a one-at-a-time sweep)")
    swp.add_argument("--workers", type=int, default=None,
                     help="local worker processes (default: the cores; 1 runs in this process)")
    swp.add_argument("--scheduler", default=None,
                     help="run on the Dask cluster at this address (e.g. tcp://host:8786)")
    swp.add_argument("--retry-failed", action="store_true",
                     help="run the failed, diverged and stalled runs again")
    swp.add_argument("--no-plot", action="store_true", help="skip summary.png")
    swp.add_argument("--profile", default=None,
                     help="apply a profile to every base (default: the spec's own profile)")
    swp.add_argument("--dry-run", action="store_true",
                     help="list the runs (validated) and exit")
    swp.set_defaults(func=_cmd_sweep)

    tun = sub.add_parser(
        "tune",
        help="tune a controller's gains on Optuna (a name from scenarios/tuning/ or a YAML "
             "spec); resumable",
    )
    tun.add_argument("spec", help="tuning spec: a name (e.g. circle_ctc) or a YAML file")
    tun.add_argument("--out", type=Path, required=True,
                     help="output folder: study.db (the study), trials.csv, best.yaml, "
                          "figures/, summary.md (a robust study: also conditions.csv, "
                          "held_out.csv, held_out.md)")
    tun.add_argument("--trials", type=int, default=None,
                     help="the budget instead of the spec's (trials with an outcome, in all)")
    tun.add_argument("--duration", type=_positive_float, default=None,
                     help="simulated time of every trial, s (default: the base scenario's)")
    place = tun.add_mutually_exclusive_group()
    place.add_argument("--workers", type=int, default=None,
                       help="local worker processes (default: the batch size, at most the "
                            "cores; 1 runs in this process)")
    place.add_argument("--scheduler", default=None,
                       help="run the trials on the Dask cluster at this address")
    tun.add_argument("--storage", default=None,
                     help="an Optuna storage URL instead of sqlite:///OUT/study.db")
    tun.add_argument("--profile", default=None,
                     help="apply a profile to the base (the constraint becomes the actuators' "
                          "limits)")
    tun.add_argument("--batch", type=int, default=None,
                     help="trials asked together instead of the spec's batch_size (the trials "
                          "depend on it, not on the workers)")
    tun.add_argument("--no-figures", action="store_true", help="skip figures/")
    tun.set_defaults(func=_cmd_tune)

    des = sub.add_parser(
        "design",
        help="design a sampled scenario's gains for its loop (a stated phase margin): print "
             "each joint's crossover and margins, scenario's and designed; write the scenario",
    )
    des.add_argument("scenario", help="scenario name (e.g. circle_slotine_li) or YAML file")
    des.add_argument("--profile", default=None,
                     help="apply a profile (e.g. hardware: scenarios/profiles/)")
    des.add_argument("--phase-margin", type=float, default=None, metavar="DEG",
                     help="the margin to keep (default: controller.design.phase_margin_deg, "
                          "or 45)")
    des.add_argument("--gain-margin", type=float, default=None, metavar="DB",
                     help="the gain margin to keep too (default: controller.design."
                          "gain_margin_db)")
    des.add_argument("--out", type=Path, default=None,
                     help="the designed scenario (default out/SCENARIO_designed.yaml)")
    des.set_defaults(func=_cmd_design)

    dia = sub.add_parser(
        "diagram", help="draw the closed-loop diagram of a scenario as SVG (Graphviz's dot)"
    )
    _add_scenario_arguments(dia)
    dia.add_argument("--out", type=Path, default=None,
                     help="SVG file (default out/SCENARIO_diagram.svg; a .dot name writes the "
                          "Graphviz source)")
    dia.add_argument("--max-depth", type=int, default=None,
                     help="levels of nested diagrams to expand (default: all)")
    dia.set_defaults(func=_cmd_diagram)

    ani = sub.add_parser(
        "animate", help="run a scenario and write a self-contained Meshcat recording (HTML)"
    )
    _add_scenario_arguments(ani)
    ani.add_argument("--out", type=Path, default=None,
                     help="HTML file (default out/SCENARIO.html)")
    ani.set_defaults(func=_cmd_animate)

    mech = sub.add_parser(
        "mechanism", help="check a mechanism's description, or start one from a URDF"
    )
    mech_sub = mech.add_subparsers(dest="mechanism_command", required=True)
    chk = mech_sub.add_parser(
        "check",
        help="report a mechanism's structure, mobility, limits and singularity measures, and "
             "every problem as one ERROR or WARNING line (exit status 2 with an ERROR)",
    )
    chk.add_argument("mechanism", help="mechanism name (e.g. fivebar) or description YAML")
    chk.add_argument("--scenario", default=None,
                     help="also run this scenario (name or YAML) for 0.2 s on both plants, on "
                          "this mechanism, and compare their RMS errors")
    chk.add_argument("--samples", type=int, default=50,
                     help="task points sampled around the reference for the singularity "
                          "measures (default 50)")
    chk.add_argument("--radius", type=_positive_float, default=None,
                     help="their radius, m (default a quarter of the reach)")
    chk.set_defaults(func=_cmd_mechanism_check)

    ini = mech_sub.add_parser(
        "init",
        help="write a first description of a URDF: close its loops from the zero pose (or "
             "guesses), then check it",
    )
    ini.add_argument("urdf", type=Path, help="the URDF (its loops as <drake:ball_constraint>)")
    ini.add_argument("--active", required=True, help="the actuated joints, J1,J2[,...], in "
                     "the order of the URDF's <transmission> elements")
    ini.add_argument("--task", required=True, metavar="BODY[:X,Y,Z]",
                     help="the controlled body and point in its frame (m; default its origin)")
    ini.add_argument("--coordinates", default=None, metavar="x,y|x,y,phi|x,y,z",
                     help="task coordinates (default x,y for two active joints)")
    frame = ini.add_mutually_exclusive_group()
    frame.add_argument("--plane", choices=["xy", "xz", "yz"], default=None,
                       help="the world plane of a planar task (default xy)")
    frame.add_argument("--frame-rpy", default=None, metavar="R,P,Y",
                       help="the task frame's roll, pitch, yaw in the world, rad")
    ini.add_argument("--guess", nargs="+", action="extend", default=[], metavar="J=VALUE",
                     help="a joint's start (rad or m; V1,V2 for several positions) instead of "
                          "0; the active joints are held at theirs")
    ini.add_argument("--out", type=Path, default=None,
                     help="the description to write (default the URDF's path with .yaml)")
    ini.add_argument("--force", action="store_true", help="replace an existing --out")
    ini.add_argument("--samples", type=int, default=50,
                     help="task points of the check's sampled workspace (default 50)")
    ini.set_defaults(func=_cmd_mechanism_init)

    def wire_scenario(parser, *, duration=True):
        parser.add_argument("scenario", help="scenario name (e.g. circle_ctc) or YAML file")
        parser.add_argument("--sample-period", type=_positive_float, default=None,
                            help="controller.sample_period_s, s: the controller's and the "
                            "sensors' period (the wire needs a sampled controller)")
        parser.add_argument("--profile", default=None,
                            help="apply a profile (e.g. hardware: scenarios/profiles/)")
        parser.add_argument("--plant", choices=["sap", "reduced"], default=None)
        parser.add_argument("--time-step", type=_positive_float, default=None,
                            help="SAP step, s")
        parser.add_argument("--duration", type=_positive_float, default=None,
                            help="simulated time, s" if duration else
                            "the scenario's duration, s (as the robot's: it sizes designed gains)")

    rob = sub.add_parser(
        "robot", help="run the station (plant, sensors, actuators) in real time on LCM: status "
        "out, commands in, a watchdog")
    wire_scenario(rob)
    rob.add_argument("--lcm", required=True, metavar="URL",
                     help="the LCM URL (e.g. udpm://239.255.76.67:7667?ttl=0; memq:// is one "
                     "process only)")
    rob.add_argument("--realtime", type=_positive_float, default=1.0,
                     help="simulated s per wall s (default 1: real time)")
    rob.add_argument("--watchdog-periods", type=int, default=10,
                     help="samples without a fresh command before zero torque (default 10)")
    rob.add_argument("--startup-timeout", type=_positive_float, default=60.0,
                     help="s to wait for the controller's first command (default 60)")
    rob.add_argument("--rt-priority", type=int, default=0, metavar="N",
                     help="run under SCHED_FIFO at priority N (1-99; needs root); default 0: "
                     "ordinary scheduling")
    rob.add_argument("--out", type=Path, default=Path("out"),
                     help="folder of NAME_robot_timeseries.npz and NAME_robot.json")
    rob.set_defaults(func=_cmd_robot)

    con = sub.add_parser(
        "control", help="run the controller alone on LCM: one step per status, its command "
        "out, a deadline monitor")
    wire_scenario(con, duration=False)
    con.add_argument("--lcm", required=True, metavar="URL", help="the LCM URL (as the robot's)")
    con.add_argument("--log", type=Path, default=None,
                     help="write an LCM log (lcm-logplayer's format) of every status and command")
    con.add_argument("--realtime", type=_positive_float, default=1.0,
                     help="the robot's real-time rate: the deadlines are periods / this")
    con.add_argument("--stop-after", type=_positive_float, default=0.5,
                     help="s without status after which the controller stops (default 0.5)")
    con.add_argument("--startup-timeout", type=_positive_float, default=60.0,
                     help="s to wait for the first status (default 60)")
    con.add_argument("--rt-priority", type=int, default=0, metavar="N",
                     help="run under SCHED_FIFO at priority N (1-99; needs root); default 0: "
                     "ordinary scheduling")
    con.add_argument("--out", type=Path, default=Path("out"),
                     help="folder of NAME_control.json and NAME_control_steps.npz")
    con.set_defaults(func=_cmd_control)

    rpl = sub.add_parser(
        "replay", help="drive the controller offline from a control --log and check that it "
        "gives the logged commands bit for bit")
    rpl.add_argument("log", type=Path, help="the LCM log of drake-rbfn control --log")
    wire_scenario(rpl, duration=False)
    rpl.set_defaults(func=_cmd_replay)

    wir = sub.add_parser(
        "wire", help="run the robot and the controller as two processes over LCM (in a private "
        "network namespace) and compare with the in-process sampled loop")
    wire_scenario(wir)
    wir.add_argument("--lcm", default=None, metavar="URL",
                     help="use this LCM URL instead of a private network namespace")
    wir.add_argument("--realtime", type=_positive_float, default=1.0,
                     help="simulated s per wall s (default 1: real time)")
    wir.add_argument("--rt-priority", type=int, default=50, metavar="N",
                     help="both processes under SCHED_FIFO at priority N (default 50; 0: "
                     "ordinary scheduling)")
    wir.add_argument("--out", type=Path, default=Path("out/wire"),
                     help="output folder: wire.json, wire_timing.png, control.lcmlog, both "
                     "processes' outputs")
    wir.set_defaults(func=_cmd_wire)
    return parser


class WarningLines:
    """Python warnings printed as the command line prints them: one line each on ``stream``
    (default stderr), ``warning: MESSAGE`` (``warning: CATEGORY: MESSAGE`` for a category
    other than ``UserWarning``), its whitespace collapsed; a warning already printed is not
    printed again (a mechanism loaded twice, as the true and the nominal model, or a run
    repeated, warns once).

    A context manager around a command: inside it every ``UserWarning`` reaches :meth:`show`
    (not only the first from each place in the code); the filters are restored after.
    """

    def __init__(self, stream=None):
        self.stream = stream
        self.printed: set[str] = set()

    def show(self, message, category, filename, lineno, file=None, line=None) -> None:
        text = " ".join(str(message).split())
        if category is not UserWarning:
            text = f"{category.__name__}: {text}"
        if text not in self.printed:
            self.printed.add(text)
            print(f"warning: {text}", file=self.stream or sys.stderr, flush=True)

    def __enter__(self):
        self._catcher = warnings.catch_warnings()
        self._catcher.__enter__()
        warnings.simplefilter("always", UserWarning)
        warnings.showwarning = self.show
        return self

    def __exit__(self, *exc) -> None:
        self._catcher.__exit__(*exc)


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)[2:]  # after "mechanism init"
    with WarningLines():
        return _run(args)


def _run(args) -> int:
    try:
        return args.func(args)
    except ValueError as error:  # bad input: one line, no traceback
        print(f"drake-rbfn: error: {error}", file=sys.stderr)
        return 2
    except RuntimeError as error:  # a run that blew up or stalled: where, not the traceback
        from .simulate import SimulationDivergedError, SimulationStalledError

        if not isinstance(error, SimulationDivergedError | SimulationStalledError):
            raise
        print(f"drake-rbfn: error: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

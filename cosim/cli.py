"""The ``robot3`` command line: build, example, run, list, plot, info, target check, export-c, export-ssp (and
sweep, envelope)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_build(args: argparse.Namespace) -> int:
    from cosim.build import build_all

    build_all(force=args.force, only=args.only)
    return 0


def _cmd_example(args: argparse.Namespace) -> int:
    from controller.codegen import run_example

    return run_example()


def _cmd_run(args: argparse.Namespace) -> int:
    from cosim.fmu import CosimError
    from cosim.live import LiveError, LiveOptions
    from cosim.run import EXIT_ERROR, format_summary, run_scenario
    from cosim.scenario import ScenarioError

    bar = None

    def progress(k: int, wall: float, n: int, h: float) -> None:
        nonlocal bar
        if bar is None:
            from tqdm import tqdm

            bar = tqdm(total=round(n * h, 3), unit="sim s", bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s "
                       "[{elapsed}<{remaining}{postfix}]", disable=args.quiet)
        bar.n = round(k * h, 3)
        bar.set_postfix_str(f"RTF {k * h / wall:.3g}" if wall > 0 else "", refresh=True)

    live = None
    try:
        if args.live:
            live = LiveOptions(host=args.host, port=8765 if args.port is None else args.port,
                               pace=args.pace or "realtime")
        elif args.pace or args.port is not None:
            raise LiveError("--pace and --port set up the live view: add --live")

        def on_live(url: str) -> None:
            print(f"live view: {url} (Foxglove: Open connection > Foxglove WebSocket; pace {live.pace})", flush=True)

        res = run_scenario(args.scenario, fmi=args.fmi, out_dir=args.out, duration=args.duration,
                           sets=list(args.set or []) + ([f"master.h={args.h}"] if args.h is not None else []),
                           progress=progress, live=live, on_live=on_live, controller=args.controller)
    except (CosimError, ScenarioError, LiveError) as exc:
        print(f"robot3 run: {exc}", file=sys.stderr)
        return EXIT_ERROR
    finally:
        if bar is not None:
            bar.close()
    print(format_summary(res.summary))
    print(f"  results: {res.out_dir}")
    problem = res.problem()
    if problem:
        print(f"robot3 run: {problem}", file=sys.stderr)
    return res.exit_code


def _cmd_list(args: argparse.Namespace) -> int:
    from cosim.scenario import list_scenarios

    for name, desc in list_scenarios().items():
        print(f"{name:<10} {desc}")
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    import orjson

    from controller.description import load_robot
    from cosim.mcap_read import RunFileError, read_run
    from cosim.plots import plot_run

    path = Path(args.mcap)
    try:
        run = read_run(path)
    except RunFileError as exc:
        print(f"robot3 plot: {exc}", file=sys.stderr)
        return 2
    meta = run.meta("scenario")
    summary_file = path.with_name("summary.json")
    metrics = orjson.loads(summary_file.read_bytes())["metrics"] if summary_file.exists() else []
    out = Path(args.out) if args.out else path.parent
    for p in plot_run(run, load_robot(), str(meta.get("kind", "")), out, f"{meta.get('name', path.stem)}", metrics):
        print(p)
    if not run.finished:
        print(f"note: {path} was not finished (killed run): plotted up to its last flushed chunk")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from cosim.run import fmu_paths, package_versions

    if args.mcap:
        from cosim.mcap_read import RunFileError, read_run

        try:
            run = read_run(args.mcap)
        except RunFileError as exc:
            print(f"robot3 info: {exc}", file=sys.stderr)
            return 2
        print(f"{args.mcap}: {'finished' if run.finished else 'NOT finished (truncated)'}")
        groups = run.signal_groups()
        for t in run.topics:
            print(f"  {t:<14} {run.schemas[t]:<26} {run.count(t):>8} messages")
            for g in (g for g, topic in groups.items() if topic == t):
                fields = [f for f in run.signal(g) if f != "t"]
                print(f"    group {g:<12} {len(fields):>3} fields: {', '.join(fields)}")
        for name in run.metadata:
            print(f"  metadata {name}: {run.meta(name)}")
        print(f"  attachments: {', '.join(run.attachments)}")
        return 0
    for k, v in package_versions().items():
        print(f"{k:<16} {v}")
    for fmi in (2, 3):
        for role, p in fmu_paths(fmi).items():
            print(f"FMI {fmi} {role:<11} {p} {'(built)' if p.exists() else '(missing: run robot3 build)'}")
    return 0


def _cmd_target_check(args: argparse.Namespace) -> int:
    from cosim.fmu import CosimError
    from cosim.target.check import report, run_check

    mcap = None if args.no_mcap else Path(args.mcap)
    try:
        res = run_check(n=args.n, seed=args.seed, mcap=mcap, mcap_steps=args.mcap_steps)
    except CosimError as exc:
        print(f"robot3 target check: {exc}", file=sys.stderr)
        return 2
    print(report(res))
    if args.json:
        Path(args.json).write_text(res.to_json())
    return 0 if res.ok else 1


def _cmd_export_c(args: argparse.Namespace) -> int:
    from controller.export import ExportError, export
    from cosim.target.check import cost_text

    try:
        cost = cost_text() if args.real == "float" and not args.no_measure else None
        out = export(Path(args.dir), args.real, cost)
    except (ExportError, RuntimeError) as exc:
        print(f"robot3 export-c: {exc}", file=sys.stderr)
        return 2
    print(f"exported the controller's C ({args.real}) to {out}; build it with CMake (see {out / 'README.md'})")
    return 0


def _cmd_export_ssp(args: argparse.Namespace) -> int:
    from cosim.fmu import CosimError
    from cosim.run import parse_sets
    from cosim.scenario import ScenarioError
    from cosim.ssp import SspExportError, export_ssp, validate_ssd

    try:
        res = export_ssp(args.scenario, args.out, fmi=int(args.fmi), sets=parse_sets(args.set or []),
                         duration=args.duration, build=not args.no_build)
    except (SspExportError, ScenarioError, CosimError) as exc:
        print(f"robot3 export-ssp: {exc}", file=sys.stderr)
        return 2
    problems = validate_ssd(res.path)
    if problems:
        print(f"robot3 export-ssp: {res.path} does not validate against SSP 1.0: {problems[0]}", file=sys.stderr)
        return 2
    print(f"wrote {res.path}: SSP 1.0, FMI {res.fmi}, components controller, actuators, plant, disturbance, "
          f"{len(res.connections)} connections, step {res.h:g} s, {res.n_steps} steps (docs/whole-system.md)")
    return 0


def make_parser() -> argparse.ArgumentParser:
    """The argument parser of ``robot3`` (one sub-parser per subcommand)."""
    p = argparse.ArgumentParser(prog="robot3", description="Robot III posture control: build, run, inspect")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="generate and compile the controller C, the pneumatics C and the FMUs")
    b.add_argument("--force", action="store_true", help="rebuild even if outputs are up to date")
    b.add_argument("--only", action="append", help="build only this step (repeatable)")
    b.set_defaults(func=_cmd_build)
    e = sub.add_parser("example", help="build the controller library and run its C example control loop")
    e.set_defaults(func=_cmd_example)
    r = sub.add_parser("run", help="co-simulate a scenario (FMUs + Exudyn plant), log MCAP, plot, summarise")
    r.add_argument("scenario", help="scenario name (see `robot3 list`) or path to a scenario .toml")
    r.add_argument("--fmi", choices=("2", "3"), default="3", help="FMI version of the FMUs (default 3)")
    r.add_argument("--out", help="output folder (default ./results/SCENARIO)")
    r.add_argument("--duration", type=float, help="simulated time (s); default the scenario's length")
    r.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="parameter override, e.g. controller.Kp[1]=3000, plant.mu=0.6, scenario.shove.force=30")
    r.add_argument("--h", type=float, help="macro step (s), default 1e-3 (the same as --set master.h=...)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--live", action="store_true",
                   help="serve the run to Foxglove while it runs (foxglove-sdk WebSocket server), MCAP as usual")
    r.add_argument("--pace", choices=("realtime", "fast"),
                   help="with --live: hold the run to real time (default) or run as fast as possible")
    r.add_argument("--port", type=int, help="with --live: WebSocket port (default 8765; 0 = any free port)")
    r.add_argument("--host", default="127.0.0.1", help="with --live: address to listen on (default 127.0.0.1)")
    r.add_argument("--controller", choices=("fmu", "target"), default="fmu",
                   help="the PostureController FMU (default), or the controller's C as the Cortex-M4F program in "
                        "qemu-system-arm (processor in the loop, docs/target.md)")
    r.set_defaults(func=_cmd_run)
    ls = sub.add_parser("list", help="list the scenarios")
    ls.set_defaults(func=_cmd_list)
    pl = sub.add_parser("plot", help="plot a run's MCAP log (Figs. 4-6 and the summary figure)")
    pl.add_argument("mcap")
    pl.add_argument("--out", help="folder for the PNGs (default: next to the MCAP)")
    pl.set_defaults(func=_cmd_plot)
    inf = sub.add_parser("info", help="versions and FMU paths, or the contents of a run's MCAP log")
    inf.add_argument("mcap", nargs="?")
    inf.set_defaults(func=_cmd_info)
    tg = sub.add_parser("target", help="the controller's C on its target: the Cortex-M4F program in qemu-system-arm")
    tsub = tg.add_subparsers(dest="target_command", required=True)
    tc = tsub.add_parser("check", help="run the Cortex-M4F program in qemu (mps2-an386) on generated and recorded "
                         "inputs, compare with the host float build, count instructions and cycles; exit 0 only "
                         "if the outputs agree")
    tc.add_argument("--n", type=int, default=2000, help="generated inputs (every kind, degraded modes included)")
    tc.add_argument("--seed", type=int, default=1, help="seed of the generated inputs")
    tc.add_argument("--mcap", default="results/shove/run.mcap",
                    help="co-simulation log whose controller inputs are replayed (default: that of `robot3 run shove`; "
                         "if absent, a 2 s shove run is recorded once under results/target_check/)")
    tc.add_argument("--no-mcap", action="store_true", help="generated inputs only")
    tc.add_argument("--mcap-steps", type=int, default=None, help="replay only the first steps of the log")
    tc.add_argument("--json", help="also write the figures as JSON to this file")
    tc.set_defaults(func=_cmd_target_check)
    ex = sub.add_parser("export-c", help="write the controller's C as a self-contained CMake folder for an embedded "
                        "project (generated step, interface structs, API, host and Cortex-M4F builds, README)")
    ex.add_argument("dir", help="folder to create")
    ex.add_argument("--real", choices=("float", "double"), default="float",
                    help="precision of the generated step (float: the Cortex-M4F's single-precision FPU)")
    ex.add_argument("--no-measure", action="store_true",
                    help="do not run the target check for the README's cost figures")
    ex.set_defaults(func=_cmd_export_c)
    sp = sub.add_parser("export-ssp", help="write the whole robot (controller, actuators, plant, the scenario's "
                        "disturbance) as an SSP 1.0 archive for ecos, libcosim, OMSimulator or fmpy")
    sp.add_argument("scenario", help="scenario name (see `robot3 list`) or path to a scenario .toml")
    sp.add_argument("out", help="the .ssp file to write")
    sp.add_argument("--fmi", choices=("2", "3"), default="3",
                    help="FMI version of the FMUs (default 3; libcosim and fmpy.ssp need 2)")
    sp.add_argument("--duration", type=float, help="simulated time (s); default the scenario's length")
    sp.add_argument("--set", action="append", metavar="NAME=VALUE", help="parameter override, as for `robot3 run`")
    sp.add_argument("--no-build", action="store_true", help="use the FMUs as built (skip `robot3 build`)")
    sp.set_defaults(func=_cmd_export_ssp)
    from cosim.sweep.cli import add_parser as _add_sweep_parser  # robot3 sweep (docs/cosimulation.md)

    _add_sweep_parser(sub)
    from cosim.envelope.cli import add_parser as _add_envelope_parser  # robot3 envelope (docs/cosimulation.md)

    _add_envelope_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``robot3`` console script."""
    args = make_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())

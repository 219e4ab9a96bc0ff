"""The command line: parse, call, print (docs/running.md; docs/outputs.md, "Exit status").

    python -m lbcs_mujoco run paper [--backend mujoco|ode] [--no-video] ...
        [--fps 30] [--speed S] [--size 1280x720] [--camera top|chase|free] [--quality low]
    python -m lbcs_mujoco validate scenarios/*.yaml [--strict]
    python -m lbcs_mujoco list
    python -m lbcs_mujoco docs                # where the documentation pages are
    python -m lbcs_mujoco model scenarios/paper.yaml -o paper.xml [--mapping ackermann]
    python -m lbcs_mujoco --version

A scenario is a YAML file or the name of a bundled one (`paper`, `challenge/head_on`: see
`list`; lbcs_mujoco.resources). Progress bars go to stderr only when it is a terminal
(`run --progress` forces them, `--quiet` drops them).

Exit status: 0 every check passed, 1 a check failed (collision, target missed, bound broken,
run diverged) or, with `run --strict`, one of the paper's claims was violated, 2 bad input
(one line naming the file and key path, no traceback) or no offscreen OpenGL for the video
(one line naming EGL, OSMesa and MUJOCO_GL, checked before the simulation starts; `--no-video`
needs no OpenGL),
130 / 143 interrupted by SIGINT / SIGTERM (what was computed is saved, `complete: false`).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, EXIT_SIGNAL, ScenarioError
from .outputs import OutputDir, OutputDirError
from .physics.gl import RenderUnavailable
from .policies import check_available
from .progress import add_progress_options, progress_choice, progress_enabled
from .report.numerics import add_convergence_option
from .resources import (
    PackageDataError,
    bundled_scenario_folder,
    bundled_scenarios,
    default_output_root,
    docs_folder,
    package_version,
    resolve_scenario,
    scenario_files,
)
from .scenario.kinds import KINDS
from .scenario.spec import MAPPINGS, MODES, Scenario, load_scenario
from .scenario.warnings import scenario_warnings
from .signals import SignalFlag
from .study.compare import add_compare_parser
from .study.robustness import add_study_parser
from .study.sweep import add_sweep_parser
from .viewer import add_view_parser

if TYPE_CHECKING:
    from .report.video import VideoOptions

# The benchmark scripts of a source checkout (they do not ship in the package).
BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
BENCHMARKS_PRESENT = (BENCHMARKS / "run_all.py").exists()
LONG_RUN_WARNING_S = 3600.0
SCENARIO_HELP = "scenario YAML file, or the name of a bundled one (paper; see list)"


class UsageError(Exception):
    """Bad input that is not a scenario key (output folder, option value): exit 2."""


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["bench"] and not BENCHMARKS_PRESENT:
        print(f"error: {BENCHMARKS}: the benchmark scripts are not here (`bench` needs a source "
              "checkout)", file=sys.stderr)
        return EXIT_BAD_INPUT
    args = parser.parse_args(argv)
    args.argv = argv  # report.html's rerun command
    if not args.version and not hasattr(args, "handler"):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        if args.version:
            print(f"lbcs_mujoco {package_version()}")
            return EXIT_OK
        return args.handler(args)
    except (ScenarioError, OutputDirError, UsageError, RenderUnavailable,
            PackageDataError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT


# ---------------------------------------------------------------------------------------------
# Commands


def cmd_validate(args: argparse.Namespace) -> int:
    status = EXIT_OK
    for name_or_path in args.scenarios:
        try:
            path = resolve_scenario(name_or_path)
            scenario = load_scenario(path)
        except ScenarioError as err:
            print(f"error: {err}", file=sys.stderr)
            status = EXIT_BAD_INPUT
            continue
        print(f"{path}: ok ({scenario.cars.count} cars, {scenario.boids.count} boids in "
              f"{len(scenario.boids.swarm_names)} swarms, {scenario.steps} steps)")
        for line in scenario_warnings(scenario):
            print(f"warning: {line}", file=sys.stderr)
            if args.strict:
                status = EXIT_BAD_INPUT
    return status


def cmd_list(args: argparse.Namespace) -> int:
    if args.folder:  # paths, to run as given
        found = scenario_files(Path(args.folder))
        if not found:
            raise UsageError(f"{args.folder}: no scenarios (*.yaml) found")
        labels = {str(path): path for path in found.values()}
    else:  # the bundled ones by name (`challenge/head_on.yaml`: `run challenge/head_on`)
        found = bundled_scenarios()
        print(f"{bundled_scenario_folder()}: the bundled scenarios, each runnable by name "
              "(run NAME, with or without .yaml):")
        labels = {f"{name}.yaml": path for name, path in found.items()}
    width = max(map(len, labels))
    for label, path in labels.items():
        try:
            scenario = load_scenario(path)
            text = scenario.description.splitlines()[0] if scenario.description else "-"
        except ScenarioError as err:
            text = f"INVALID: {err.key_path}: {err.message}"
        print(f"{label:<{width}}  {text}")
    return EXIT_OK


def cmd_docs(args: argparse.Namespace) -> int:
    folder = docs_folder()
    pages = sorted(folder.rglob("*.md"))
    if not pages:
        raise PackageDataError(f"{folder}: no documentation pages found (reinstall lbcs_mujoco)")
    print(f"{folder}: the documentation of lbcs_mujoco {package_version()}, Markdown pages:")
    width = max(len(str(page.relative_to(folder))) for page in pages)
    for page in pages:
        title = next((line.lstrip("# ").strip() for line in
                      page.read_text(encoding="utf-8").splitlines() if line.startswith("#")), "")
        print(f"  {page.relative_to(folder)!s:<{width}}  {title}")
    return EXIT_OK


def cmd_model(args: argparse.Namespace) -> int:
    from .physics.scene import build_scene, export_xml

    scenario = load_scenario(resolve_scenario(args.scenario))
    if args.mapping:
        scenario = scenario.with_mapping(args.mapping)
    export_xml(build_scene(scenario), args.output)
    print(f"wrote {args.output}")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    from .pipeline import RunOptions, estimate_wall_seconds, run_scenario

    path = resolve_scenario(args.scenario)
    scenario = _scenario_with_overrides(path, args)
    out_dir = Path(args.out) if args.out else default_output_root() / scenario.name
    progress = progress_enabled(progress_choice(args))
    video = None
    if not args.no_video:
        video = _video_options(args, progress)
        from .physics.gl import check_rendering

        check_rendering(*video.size)  # before the simulation: fail in seconds, write nothing
    options = RunOptions(backend=args.backend, video=not args.no_video, plots=not args.no_plots,
                         progress=progress, video_options=video, convergence=args.convergence,
                         html=not args.no_html)
    estimate = estimate_wall_seconds(scenario, args.backend)
    if estimate > LONG_RUN_WARNING_S:
        print(f"warning: {scenario.name}: {scenario.steps} steps with {scenario.boids.count} "
              f"boids are estimated to take ~{estimate / 3600:.1f} h on this kind of machine "
              "(raise time.dt, shorten time.duration or set controller.interaction_radius)",
              file=sys.stderr)
    # The page's modules load before the output folder appears: from there to the end a
    # signal is the run's (SignalFlag), not a traceback in an import.
    from .report.pages.run_page import RunPage, rerun_command

    page = RunPage.for_file(scenario, rerun_command(args.argv))
    out = OutputDir.prepare(out_dir, force=args.force)
    earlier = out.earlier_source()
    if earlier is not None and not args.overwrite and not _same_file(earlier, scenario.source):
        raise UsageError(f"{out_dir}: holds the outputs of another scenario file named "
                         f"{scenario.name!r} ({earlier}); choose another --out or pass "
                         "--overwrite")
    print(f"scenario: {path}", flush=True)
    with SignalFlag() as stop_flag:
        report = run_scenario(scenario, out, options, should_stop=stop_flag.reason, page=page)
    from .report.summary import format_summary

    print(format_summary(report))
    rendered = report["outputs"]["video"]
    if rendered and rendered.get("file"):
        print(f"video: {rendered['file']} ({rendered['frames']} frames, "
              f"{rendered['video_s']:.1f} s at {rendered['speed']:.3g}x, rendered in "
              f"{rendered['wall_s']:.1f} s = {1000 * rendered['per_frame_s']:.0f} ms/frame)")
    elif rendered:
        print(f"video: not written ({rendered['stopped']})")
    if report["outputs"]["html"]:
        print(f"page: {out.path / report['outputs']['html']}")
    print(f"outputs: {out.path}")
    if stop_flag.signal_name:
        return EXIT_SIGNAL[stop_flag.signal_name]
    if args.strict and any(claim["held"] is False for claim in report["claims"]):
        return EXIT_FAILED
    return EXIT_OK if report["passed"] else EXIT_FAILED


def _same_file(a: str, b: str) -> bool:
    """Whether two scenario sources name one file (a bundled name and its path included)."""
    return a == b or os.path.realpath(a) == os.path.realpath(b)


def _video_options(args: argparse.Namespace, progress: bool) -> VideoOptions:
    from .report.video import VideoOptions

    try:
        width, height = (int(part) for part in args.size.lower().split("x"))
    except ValueError:
        message = f"--size: expected WIDTHxHEIGHT such as 1280x720, got {args.size!r}"
        raise UsageError(message) from None
    try:
        return VideoOptions(fps=args.fps, speed=args.speed, size=(width, height),
                            camera=args.camera, quality=args.quality, progress=progress)
    except ValueError as err:
        raise UsageError(f"video option: {err}") from None


def cmd_bench(args: argparse.Namespace) -> int:
    sys.path.insert(0, str(BENCHMARKS))
    from run_all import run_all

    run_all(Path(args.output), quick=args.quick)
    return EXIT_OK


def _scenario_with_overrides(path: Path, args: argparse.Namespace) -> Scenario:
    scenario = load_scenario(path)
    if args.mode:
        scenario = scenario.with_mode(args.mode)
    if args.mapping:
        scenario = scenario.with_mapping(args.mapping)
    if getattr(args, "controller", None):
        scenario = scenario.with_controller(args.controller)
    check_available(scenario.controller.kind, scenario.source)  # a missing extra: exit 2
    return scenario


# ---------------------------------------------------------------------------------------------
# Parser


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m lbcs_mujoco",
        description="Put the LbCS car-and-swarm controller (Raj et al.) to the test in MuJoCo.")
    parser.add_argument("--version", action="store_true",
                        help="print the installed version and exit")
    commands = parser.add_subparsers(title="commands", metavar="COMMAND")

    run = commands.add_parser("run", help="run a scenario and write video, plots and report",
                              description="Run one scenario; writes DIR/trajectory.npz, "
                              "DIR/report.json, DIR/report.html, plots and DIR/<name>.mp4 "
                              "(DIR defaults to "
                              "renders/<name>/). Exit 0 passed, 1 a check failed, 2 bad input.")
    run.add_argument("scenario", help=SCENARIO_HELP)
    run.add_argument("--backend", choices=("mujoco", "ode"), default="mujoco",
                     help="physics (mujoco, default) or the ideal ODE reference (ode)")
    run.add_argument("--out", metavar="DIR", help="output folder (default renders/<name>/)")
    run.add_argument("--mode", choices=MODES, help="controller mode (overrides the scenario)")
    run.add_argument("--mapping", choices=MAPPINGS,
                     help="sigma-to-force mapping for mujoco (overrides the scenario)")
    run.add_argument("--controller", metavar="KIND",
                     help=f"controller of the cars ({', '.join(KINDS)}) with its default "
                     "parameters (overrides the scenario's controller.kind); cbf and orca need "
                     "pip install 'lbcs_mujoco[baselines]'")
    run.add_argument("--no-video", action="store_true",
                     help="do not render the MP4 (needs no OpenGL)")
    run.add_argument("--fps", type=float, default=30.0, help="video frames per second (30)")
    run.add_argument("--speed", type=float, metavar="S",
                     help="simulated seconds per video second (default: duration / 15, at "
                     "least 1, so a video lasts about 15 s)")
    run.add_argument("--size", default="1280x720", metavar="WxH",
                     help="video size in pixels, even numbers (1280x720)")
    run.add_argument("--camera", choices=("top", "chase", "free"), default="top",
                     help="top: the whole workspace from above (default); chase: follows the "
                     "first car; free: an oblique overview")
    run.add_argument("--quality", choices=("low", "medium", "high"), default="low",
                     help="low: no MSAA, shadows or reflections (default, fast on CPU); "
                     "medium: 4x MSAA; high: 4x MSAA, shadows and reflections")
    run.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    run.add_argument("--no-html", action="store_true",
                     help="do not write report.html (the run's page: verdict, claims, video, "
                     "plots, scenario and the command that reruns it)")
    run.add_argument("--strict", action="store_true",
                     help="exit 1 when one of the paper's claims (report.json `claims`) is "
                     "violated, even if every check passed")
    add_convergence_option(run, " and say whether the outcome and the claims moved "
                           "(report.json numerics.convergence)")
    run.add_argument("--force", action="store_true",
                     help="write into --out even if it holds files this tool did not write "
                     "(files with the output names, e.g. report.json, are overwritten)")
    run.add_argument("--overwrite", action="store_true",
                     help="replace the outputs of another scenario file with the same name "
                     "(without it such a folder is refused); a rerun of the same file always "
                     "replaces its earlier outputs, leaving none of them behind")
    add_progress_options(run, "no progress bar")
    run.set_defaults(handler=cmd_run)

    validate = commands.add_parser("validate", help="check scenario files without running",
                                   description="Validate scenario files; exit 2 if any is "
                                   "invalid (one line per problem). Warnings (one line each on "
                                   "stderr) exit 0 unless --strict.")
    validate.add_argument("scenarios", nargs="+",
                          help="scenario YAML files or names of bundled scenarios")
    validate.add_argument("--strict", action="store_true",
                          help="exit 2 on a warning too (a car that will ride its speed "
                          "barrier, a heading outside [-2 pi, 2 pi], a swarm reaching a car's "
                          "start disk; docs/scenarios.md)")
    validate.set_defaults(handler=cmd_validate)

    listing = commands.add_parser("list", help="list the bundled scenarios",
                                  description="List the bundled scenarios with a one-line "
                                  "description each.")
    listing.add_argument("--folder", help="list this folder instead of the bundled scenarios/")
    listing.set_defaults(handler=cmd_list)

    model = commands.add_parser("model", help="write the composed MuJoCo model (MJCF)",
                                description="Write the scenario's composed MJCF so it can be "
                                "opened in MuJoCo's viewer.")
    model.add_argument("scenario", help=SCENARIO_HELP)
    model.add_argument("-o", "--output", required=True, help="output .xml path")
    model.add_argument("--mapping", choices=MAPPINGS,
                       help="the cars of this mapping (ackermann: wheel-driven, Ackermann-"
                       "steered; overrides the scenario)")
    model.set_defaults(handler=cmd_model)
    docs = commands.add_parser("docs", help="print where the documentation pages are",
                               description="Print the folder of the Markdown documentation "
                               "that ships with the package, and its pages.")
    docs.set_defaults(handler=cmd_docs)
    # `bench` runs the scripts of a source checkout's benchmarks/: an installed package has
    # none, so there the command is not registered (main says why when it is called).
    if BENCHMARKS_PRESENT:
        bench = commands.add_parser("bench", help="run the benchmark suite, write one JSON",
                                    description="Run benchmarks/ (controller, physics, "
                                    "scenarios, render) in one process; medians over repeats.")
        bench.add_argument("-o", "--output", default=str(BENCHMARKS / "results" / "bench.json"),
                           help="JSON file to write")
        bench.add_argument("--quick", action="store_true", help="fewer sizes and repeats")
        bench.set_defaults(handler=cmd_bench)
    add_sweep_parser(commands)
    add_compare_parser(commands)
    add_study_parser(commands)
    add_view_parser(commands)
    return parser

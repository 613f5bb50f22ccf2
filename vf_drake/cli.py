"""The ``vf-drake`` command line: simulate scenarios, list them, benchmark, stand in for a robot.

Errors the user can fix (a bad scenario file, an unknown model frame, a bad option) print one
line and exit with status 2; they never print a traceback.
"""

import argparse
import difflib
import json
import signal
import sys
import time
from pathlib import Path

from vf_drake.errors import ScenarioError, VfDrakeError, format_choices
from vf_drake.inputs.config import INPUT_SOURCES
from vf_drake.outputs import CheckWritable

#: Where the shipped scenarios live.
DIAGRAMS_DIR = Path(__file__).resolve().parents[1] / "diagrams"

#: How long ``--meshcat`` waits for a browser to connect before it runs anyway (s).
MESHCAT_WAIT = 60.0

#: How often the wait looks for a browser (s).
MESHCAT_POLL = 0.1


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help()
        return 2

    def stop(signum, frame):
        raise KeyboardInterrupt  # SIGTERM (kill, timeout) stops a command as Ctrl-C does

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        return args.run(args)
    except VfDrakeError as e:
        print(f"vf-drake: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vf-drake: interrupted", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)


def _parser():
    parser = argparse.ArgumentParser(
        prog="vf-drake", description=__doc__.splitlines()[0].replace("``", "")
    )
    sub = parser.add_subparsers(title="commands")

    simulate = sub.add_parser("simulate", help="simulate a scenario and report its metrics")
    simulate.add_argument("scenario", help="a scenario YAML file, or the name of a shipped one")
    simulate.add_argument(
        "--duration",
        type=float,
        help="simulated seconds per trial (default: the scenario's duration)",
    )
    _AddSetArgument(simulate)
    simulate.add_argument(
        "--trials",
        type=int,
        help="number of trials, seeds seed, seed+1, ... (default: the scenario's trials)",
    )
    simulate.add_argument(
        "--seed", type=int, help="random seed of the first trial (default: the scenario's seed)"
    )
    simulate.add_argument(
        "--jobs",
        type=_positive_int,
        default=1,
        help="trials run at once, one process each (default 1; the same logs either way)",
    )
    simulate.add_argument("--input", choices=INPUT_SOURCES, help="swap the input source")
    simulate.add_argument(
        "--plant",
        choices=("kinematic", "dynamic", "lcm"),  # scenario.PLANT_MODES (a test checks)
        help="the plant mode (lcm: a real robot over LCM, at real time; see vf_drake.robot_lcm)",
    )
    simulate.add_argument(
        "--lcm-url", help="with --plant lcm, the robot's LCM URL (default: plant.lcm_url)"
    )
    simulate.add_argument(
        "--control-period",
        type=float,
        help="control period (s) (default: the scenario's control_period)",
    )
    simulate.add_argument(
        "--meshcat",
        action="store_true",
        help="show the run in Meshcat, at real time: print its URL, wait for a browser to "
        "connect, and after the run keep it up until Enter (if stdin is a terminal)",
    )
    simulate.add_argument(
        "--meshcat-wait",
        type=_non_negative_float,
        metavar="S",
        help=f"with --meshcat, the longest wait for a browser before running anyway (default "
        f"{MESHCAT_WAIT:g} s; 0 runs at once)",
    )
    simulate.add_argument(
        "--meshcat-host",
        default="localhost",
        help="where Meshcat listens (default localhost; 0.0.0.0 exposes it to the network)",
    )
    simulate.add_argument("--record", metavar="FILE.html", help="write a Meshcat replay")
    simulate.add_argument("--log", metavar="FILE.npz", help="write every tick's log")
    simulate.add_argument("--metrics", metavar="FILE.json", help="write the metrics JSON")
    simulate.add_argument("--plot", metavar="FILE.png", help="write the error-profile figure")
    simulate.add_argument("--quiet", action="store_true", help="print no table")
    simulate.set_defaults(run=_simulate)

    driver = sub.add_parser(
        "robot-driver",
        help="run a scenario's simulated robot behind LCM, for `simulate --plant lcm` to drive",
    )
    driver.add_argument("scenario", help="a scenario YAML file, or the name of a shipped one")
    driver.add_argument(
        "--plant",
        choices=("dynamic", "kinematic"),  # robot_driver.DRIVER_PLANT_MODES (a test checks)
        default="dynamic",
        help="the simulated robot (default dynamic: the PD-servoed MultibodyPlant)",
    )
    driver.add_argument("--lcm-url", help="the LCM URL (default: the scenario's plant.lcm_url)")
    driver.add_argument("--duration", type=float, help="seconds to run (default: until Ctrl-C)")
    _AddSetArgument(driver)
    driver.set_defaults(run=_robot_driver)

    listing = sub.add_parser("list", help="list the shipped scenarios")
    listing.set_defaults(run=_list)

    bench = sub.add_parser("bench", help="measure solve and tick times against peers")
    bench.add_argument("--json", metavar="FILE", help="write the results as JSON")
    bench.add_argument("--quick", action="store_true", help="few repetitions (for tests)")
    bench.set_defaults(run=_bench)
    return parser


def _AddSetArgument(parser) -> None:
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="change a scenario field, its dotted name and a YAML value "
        "(task.approach_time=0.02, plant.pd.revolute_kp=1e4); a list is set whole, not an "
        "item of it ('task.fixtures=[{...}, ...]'); repeatable",
    )


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number ≥ 0; got {text!r}") from None
    if not 0.0 <= value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number ≥ 0; got {text}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer ≥ 1; got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer ≥ 1; got {value}")
    return value


def ScenarioPath(name: str) -> Path:
    """A scenario file from a path or a shipped scenario's name (``virtual_rcm``).

    Raises:
        ScenarioError: Neither exists; the message names the shipped scenarios closest to
            ``name`` (a typo such as ``virtual-rcm``).
    """
    path = Path(name)
    if path.is_file():
        return path
    shipped = DIAGRAMS_DIR / (name if name.endswith(".yaml") else f"{name}.yaml")
    if shipped.is_file():
        return shipped
    names = sorted(p.stem for p in DIAGRAMS_DIR.glob("*.yaml"))
    close = difflib.get_close_matches(path.stem.replace("-", "_"), names, n=3, cutoff=0.6)
    hint = f"did you mean {format_choices(close)}?" if close else "`vf-drake list` shows them"
    raise ScenarioError(f"{name}: no such scenario file, nor a shipped scenario; {hint}")


def _simulate(args) -> int:
    from vf_drake.metrics import FormatMetrics
    from vf_drake.scenario import LoadScenario
    from vf_drake.simulation import Kinematics, RunScenario

    path = ScenarioPath(args.scenario)
    plant = [f"plant.mode={args.plant}"] if args.plant else []  # after --set, checked with it
    scenario = LoadScenario(
        path,
        settings=[*args.set, *plant],
        duration=args.duration,
        control_period=args.control_period,
        trials=args.trials,
        seed=args.seed,
    )
    _CheckOutputs(args)  # once the scenario loads: a bad file makes no output folder
    if args.lcm_url is not None and scenario.plant.mode != "lcm":
        raise ScenarioError(
            f"argument --lcm-url: the robot's LCM URL, for a run with --plant lcm; this run's "
            f"plant is {scenario.plant.mode!r}"
        )
    _SetLcmUrl(scenario, args.lcm_url, to_another_process=scenario.plant.mode == "lcm")
    if args.input:
        scenario.input.source = args.input
    meshcat = _StartMeshcat(args)
    try:
        result = RunScenario(
            scenario,
            meshcat=meshcat,
            record=args.record,
            log_path=args.log,
            realtime_rate=1.0 if args.meshcat else 0.0,
            jobs=args.jobs,
        )
    except VfDrakeError as e:  # found while building (a model, a frame, a fixture): name the file
        if str(path) in str(e) or scenario.source_path in str(e):
            raise
        raise type(e)(f"{path}: {e}") from None
    if args.metrics:
        Path(args.metrics).write_text(json.dumps(result.metrics, indent=2) + "\n")
    if args.plot:
        sim = result.simulations[0]
        read = [log.robot_read() for log in result.logs]  # a real robot's unread ticks: NaN
        sim.task.plot(read, Kinematics(sim.model.plant), args.plot)
    if not args.quiet:
        print(FormatMetrics(result.metrics))
    if args.meshcat:
        KeepMeshcatUp(meshcat)
    return 0


def _StartMeshcat(args):
    """The Meshcat that ``--meshcat`` shows the run in (once a browser connects, or after
    ``--meshcat-wait`` s) or ``--record`` records it with, its URL printed; None without."""
    if args.meshcat_wait is not None and not args.meshcat:
        raise ScenarioError(
            "argument --meshcat-wait: the wait for a browser, for a run with --meshcat"
        )
    if not (args.meshcat or args.record):
        return None
    from vf_drake.visualization import StartMeshcat

    meshcat = StartMeshcat(args.meshcat_host)
    print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr)
    if args.meshcat:
        WaitForBrowser(meshcat, MESHCAT_WAIT if args.meshcat_wait is None else args.meshcat_wait)
    return meshcat


def WaitForBrowser(meshcat, timeout: float) -> bool:
    """Waits up to ``timeout`` s (wall time) for a browser to connect to ``meshcat``, saying
    so on stderr; returns whether one did (if not, the run goes on without one)."""
    if meshcat.GetNumActiveConnections() or timeout <= 0:
        return bool(meshcat.GetNumActiveConnections())
    print(
        f"Meshcat: open {meshcat.web_url()} in a browser; the run starts when it connects "
        f"(at most {timeout:g} s from now)",
        file=sys.stderr,
        flush=True,
    )
    deadline = time.monotonic() + timeout
    while not meshcat.GetNumActiveConnections():
        if time.monotonic() >= deadline:
            print(f"Meshcat: no browser connected in {timeout:g} s; running", file=sys.stderr)
            return False
        time.sleep(MESHCAT_POLL)
    return True


def KeepMeshcatUp(meshcat) -> None:
    """After the run, when stdin is a terminal, keeps ``meshcat``'s server (and the scene a
    browser shows) up until the user presses Enter or Ctrl-C; otherwise returns at once (a
    batch run, a test)."""
    if not sys.stdin.isatty():
        return
    print(
        f"Meshcat: the run is over; {meshcat.web_url()} stays up until you press Enter",
        file=sys.stderr,
        flush=True,
    )
    try:
        sys.stdin.readline()
    except KeyboardInterrupt:
        pass  # Ctrl-C closes it as Enter does: the run itself finished


def _CheckOutputs(args) -> None:
    """Every output file can be written and a plot's format is known, before the run: a bad
    name must not cost a long run's results."""
    for option, value in (
        ("--metrics", args.metrics),
        ("--log", args.log),
        ("--plot", args.plot),
        ("--record", args.record),
    ):
        CheckWritable(f"argument {option}", value)
    if args.plot:
        from matplotlib.figure import Figure

        formats = Figure().canvas.get_supported_filetypes()
        suffix = Path(args.plot).suffix.lstrip(".").lower()
        if suffix not in formats:
            raise ScenarioError(
                f"argument --plot: the file's extension must be "
                f"{format_choices(sorted(formats))}; got {args.plot!r}"
            )


def _SetLcmUrl(scenario, url, *, to_another_process: bool) -> None:
    """``--lcm-url``, checked as the scenario's own is, into the scenario; either URL refused
    if it is in-process and ``to_another_process`` (the robot's side and the controller's are
    two commands)."""
    from vf_drake.lcm_bus import in_process, lcm_url

    def fail(name, message):
        raise ScenarioError(f"{name}: {message}")

    if url is not None:
        lcm_url(fail, "--lcm-url", url)
        scenario.plant.lcm_url = url
    if to_another_process and in_process(scenario.plant.lcm_url):
        fail(
            "--lcm-url" if url is not None else "field 'plant.lcm_url'",
            f"{scenario.plant.lcm_url!r} is LCM's in-process queue, which no other process "
            "reaches (the robot, or robot-driver's controller); use udpm://, say "
            "udpm://239.255.76.67:7667",
        )


def _robot_driver(args) -> int:
    from vf_drake.robot_driver import RunRobotDriver
    from vf_drake.scenario import LoadScenario

    scenario = LoadScenario(ScenarioPath(args.scenario), settings=args.set)
    _SetLcmUrl(scenario, args.lcm_url, to_another_process=True)
    if args.duration is not None and not args.duration > 0:
        raise ScenarioError(f"--duration must be > 0 s; got {args.duration:g}")
    RunRobotDriver(scenario, plant_mode=args.plant, duration=args.duration)
    return 0


def _list(args) -> int:
    from vf_drake.scenario import LoadScenario

    for path in sorted(DIAGRAMS_DIR.glob("*.yaml")):
        try:
            scenario = LoadScenario(path)
            line = scenario.description or type(scenario.task).__name__
        except VfDrakeError as e:
            line = f"(does not load: {e})"
        print(f"{path.stem:<32} {line}")
    return 0


def _bench(args) -> int:
    from vf_drake.bench import RunBench

    CheckWritable("argument --json", args.json)
    return RunBench(json_path=args.json, quick=args.quick)


if __name__ == "__main__":
    sys.exit(main())

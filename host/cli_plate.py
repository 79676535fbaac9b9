"""`swarm-emu plate`: inspect the plate model (modes, energy shares, figures).

``swarm-emu plate modes [--scenario FILE] [--modes K] [--json]`` prints per mode the frequency,
participation factor, effective-mass share and share of the acceleration energy under the
default excitation; ``swarm-emu plate show [--scenario FILE] --out DIR`` writes PNG figures of
the dominant mode shapes with their nodal lines and of the damage map. The solve (seconds for
the paper's plate) reports on stderr and is cached (``--cache-dir``, default
``$SWARM_EMU_CACHE`` or ``~/.cache/swarm-emu``).

Everything that can be checked is checked before the solve: the scenario, ``--modes`` (1..100,
the bound of ``plate.modes`` in the configuration) and ``--out`` (a directory, or a path where
one can be made; an existing file is an error). ``plate show`` writes each figure whole and
then removes the figures of an earlier ``plate show`` in that directory that it did not write
again (only ``mode_NN.png`` and ``damage_map.png``; other files are left alone).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from importlib import resources
from pathlib import Path

from host.config import ConfigError, PlateConfig
from host.progress import print_warning
from host.sim.plate.excitation import ExcitationConfig
from host.sim.plate.modes import CacheWarning, PlateModes, energy_shares, solve_modes
from host.sim.plate.scenario import Scenario, ScenarioError, load_scenario


def _error(message: str) -> int:
    print(f"swarm-emu: error: {message}", file=sys.stderr)
    return 2


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def resolve_scenario(spec: str | None) -> Scenario:
    """The scenario named on the command line: a file, a shipped case (``case03``), or none.

    Raises
    ------
    ScenarioError
    """
    if spec is None:
        return Scenario.default()
    path = Path(spec)
    if not path.exists() and path.suffix == "" and path.parent == Path("."):
        shipped = resources.files("host").joinpath("scenarios", f"{spec}.json")
        if shipped.is_file():
            with resources.as_file(shipped) as shipped_path:
                return load_scenario(shipped_path)
        cases = sorted(p.name[:-5] for p in resources.files("host").joinpath("scenarios").iterdir()
                       if p.name.endswith(".json"))
        raise ScenarioError(f"{spec}: no such scenario file, nor a shipped case ({', '.join(cases)})")
    return load_scenario(path)


def _check_modes(n_modes: int) -> None:
    """``--modes`` takes what the configuration's ``plate.modes`` takes (host/config.py)."""
    try:
        PlateConfig(modes=n_modes)
    except ConfigError as exc:
        raise ScenarioError(f"--modes: {str(exc).split(': ', 1)[-1]}") from exc


def check_output_dir(out: Path) -> None:
    """Refuses an ``--out`` that cannot become a directory of figures, before any work.

    Raises
    ------
    ScenarioError
        ``out`` is an existing file (or other non-directory), or the nearest existing parent
        is not a directory.
    """
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"--out: {out} exists and is not a directory")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ScenarioError(f"--out: cannot make {out}: {parent} is not a directory")


def _solve(args: argparse.Namespace) -> tuple[Scenario, PlateModes]:
    scenario = resolve_scenario(args.scenario)
    _check_modes(args.modes)
    if getattr(args, "out", None) is not None:
        check_output_dir(args.out)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("always", CacheWarning)
        warnings.showwarning = print_warning
        modes = solve_modes(scenario, args.modes, cache_dir=args.cache_dir, progress=_progress)
    _progress(f"plate modes: ready in {time.perf_counter() - start:.2f} s")
    return scenario, modes


def cmd_plate_modes(args: argparse.Namespace) -> int:
    """Print the modes table (or JSON)."""
    try:
        _, modes = _solve(args)
        shares = energy_shares(modes, ExcitationConfig())
    except (ScenarioError, ValueError) as exc:
        return _error(str(exc))
    zeta = ExcitationConfig().damping.ratios(modes)
    if args.json:
        print(json.dumps({
            "frequencies_hz": [round(float(f), 6) for f in modes.frequencies_hz],
            "effective_mass_share": [float(s) for s in modes.effective_mass_share],
            "energy_share": [float(s) for s in shares],
            "participation_sqrt_kg": [float(g) for g in modes.participation],
            "damping_ratio": [None if z != z else float(z) for z in zeta],
        }))
        return 0
    print(f"{'mode':>4}  {'f (Hz)':>9}  {'Gamma (kg^0.5)':>14}  {'eff. mass':>9}  "
          f"{'energy':>7}  {'zeta':>6}")
    for k in range(modes.n_modes):
        zeta_text = "rigid" if modes.rigid[k] else f"{100 * zeta[k]:5.2f}%"
        print(f"{k + 1:>4}  {modes.frequencies_hz[k]:9.3f}  {modes.participation[k]:14.4g}  "
              f"{100 * modes.effective_mass_share[k]:8.3f}%  {100 * shares[k]:6.2f}%  "
              f"{zeta_text:>6}")
    print(f"effective mass of {modes.n_modes} modes: "
          f"{100 * modes.effective_mass_share.sum():.1f} % of the movable "
          f"{modes.movable_mass_kg:.3f} kg; energy: mean square normal acceleration over the "
          "plate under uniform white-noise excitation (default damping)")
    return 0


def cmd_plate_show(args: argparse.Namespace) -> int:
    """Write the mode-shape and damage-map figures."""
    try:
        scenario, modes = _solve(args)
        shares = energy_shares(modes, ExcitationConfig())
    except (ScenarioError, ValueError) as exc:
        return _error(str(exc))
    from host.sim.plate.figures import write_figures

    try:
        paths = write_figures(modes, scenario, shares, args.out)
    except OSError as exc:
        return _error(f"--out: cannot write figures to {args.out}: {exc.strerror or exc}")
    for path in paths:
        print(path)
    return 0


def add_parser(subparsers) -> None:
    """Add the ``plate`` command (``modes``, ``show``) to the top-level subparsers."""
    plate = subparsers.add_parser(
        "plate", help="inspect the plate model: modes, energy shares, figures",
        description="Thin-plate finite-element model of the inspected surface (the paper's "
        "1 m x 1 m x 3 mm steel plate unless --scenario says otherwise).")
    commands = plate.add_subparsers(dest="plate_command", metavar="ACTION", required=True)

    def common(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--scenario", metavar="FILE",
                            help="scenario JSON file, or a shipped case name such as case03 "
                            "(default: the paper's intact plate)")
        parser.add_argument("--modes", type=int, default=12, metavar="K",
                            help="number of modes to solve, 1..100 (default 12)")
        parser.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                            help="mode cache (default $SWARM_EMU_CACHE or ~/.cache/swarm-emu)")

    modes = commands.add_parser(
        "modes", help="print frequencies, participation, effective mass and energy shares",
        description="Print, per mode, the natural frequency, the participation factor and "
        "effective-mass share for spatially uniform excitation, and the share of the "
        "acceleration energy under the default excitation and damping.")
    common(modes)
    modes.add_argument("--json", action="store_true",
                       help="print one JSON object with the lists frequencies_hz, "
                       "effective_mass_share, energy_share, participation_sqrt_kg and "
                       "damping_ratio")
    modes.set_defaults(func=cmd_plate_modes)

    show = commands.add_parser(
        "show", help="write PNG figures of the dominant mode shapes and the damage map",
        description="Write mode_NN.png for each mode carrying at least 1 % of the energy "
        "(nodal lines in blue) and damage_map.png into DIR, each file whole (a temporary name, "
        "then a rename); figures of an earlier plate show in DIR that are not written again "
        "are removed (only mode_NN.png and damage_map.png).")
    common(show)
    show.add_argument("--out", type=Path, required=True, metavar="DIR",
                      help="directory for the PNG files (created if missing; an existing file "
                      "is an error, found before the solve)")
    show.set_defaults(func=cmd_plate_show)

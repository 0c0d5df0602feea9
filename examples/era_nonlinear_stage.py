"""The nonlinear design stage for ERA on the paper's example (docs/design.md).

Tunes K1, K2 of Eq. (12) from the damper's current controller (the paper's gains) on the
free-vibration boundary at Table 1's amplitudes and J9 (300 s, 35 m/s, Tu = 5 %), with J9
at most 0.9 times the start's, writes ``examples/era_tuned_controller.toml`` (a
``[controller]`` table for ``--controller``) and prints the exact figures:

    python examples/era_nonlinear_stage.py [--evaluations 90] [--search-tol 0.05]
                                           [--budget 0.9] [--out FILE.toml]

The command does the same: ``ersa design examples/great_belt_erection.toml --damper era
--method boundary --start current --out FILE.toml`` (docs/design.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import ersa
from ersa.design.nonlinear import NonlinearSettings, nonlinear_stage
from ersa.io import atomic_write_text, toml_dumps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ersa.example_path()))
    parser.add_argument("--evaluations", type=int,
                        default=NonlinearSettings.max_evaluations)
    parser.add_argument("--budget", type=float, default=NonlinearSettings.energy_budget)
    parser.add_argument("--search-tol", type=float, default=NonlinearSettings.search_tol)
    parser.add_argument("--out", default=str(Path(__file__).with_name(
        "era_tuned_controller.toml")))
    args = parser.parse_args()
    config = ersa.load_config(args.config)
    settings = NonlinearSettings(max_evaluations=args.evaluations,
                                 energy_budget=args.budget, search_tol=args.search_tol)
    result = nonlinear_stage(config, "era", settings, workers=2,
                             progress=lambda text: print(text, file=sys.stderr))
    comment = (f"# ERA gains from the nonlinear stage (examples/era_nonlinear_stage.py):\n"
               f"# boundary {[round(v, 2) for v in result.v_crit]} m/s at alpha0 = "
               f"{list(result.alpha0)} rad\n# (start: "
               f"{[round(v, 2) for v in result.reference_v_crit]}), J9 ratio "
               f"{result.energy_ratio:.3f}\n")
    atomic_write_text(args.out, comment + toml_dumps({"controller":
                                                      result.controller.to_table()}))
    print(json.dumps(result.summary(), indent=1))


if __name__ == "__main__":
    main()

"""Soft-wing morphing under chamber pressure: the paper's pressure sweep (Table II).

Inflates the soft-wing section through 0, 8.80 (the paper's fit for 15 mL), 18.8, 35.5, 44.3 and
51.2 kPa by continuation and writes, in OUT:

- ``sweep.csv`` / ``sweep.json``: TE displacement, maximum camber and its position, chamber area
  change and Newton iterations per pressure;
- ``profile.png``: undeformed and deformed sections; ``sweep.png``: TE deflection, camber and
  chamber area change against pressure;
- ``table.md``: the same numbers next to the paper's inflation volumes. The paper gives volume,
  not area: ``implied_span_m`` = volume / area change would be one constant if our assumed
  internal geometry were as compliant as the real wing at every pressure;
- ``displacement.bp``: VTX displacement (time = pressure in Pa) for ParaView.

Run: ``python demos/soft_wing_morphing.py --out results/soft_wing_morphing [--mesh coarse]``
"""

import argparse
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fsi.logs import setup_logging
from fsi.solid.study import CASE_TABLES, paper_data, paper_pressures_Pa, run_inflation


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/soft_wing_morphing")
    ap.add_argument("--mesh", default="default", help="coarse|default|fine")
    ap.add_argument("-q", "--quiet", action="store_true")
    args = ap.parse_args()
    setup_logging(-1 if args.quiet else 0)

    parts = {name: cls() for name, cls in CASE_TABLES.items()}
    parts["solid"].mesh = args.mesh
    pressures = [p for p in paper_pressures_Pa() if p > 0]
    records = run_inflation(parts, args.out, pressures)

    wing = paper_data()["soft_wing"]
    volume_mL = dict(zip(wing["inflation_table"]["pressure_kPa"],
                         wing["inflation_table"]["inflation_mL"], strict=True))
    volume_mL[wing["pressure_fit"]["interpolated_15mL_kPa_from_fit"]] = 15
    lines = ["| p [kPa] | paper inflation [mL] | TE dx [mm] | TE dy [mm] | max camber [mm] "
             "| x/c | chamber dA [mm^2] | implied span [m] | Newton its |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        p_kPa = round(r["pressure_Pa"] / 1e3, 2)
        v = volume_mL.get(p_kPa)
        span = v * 1e-6 / r["chamber_area_change_m2"] if v else float("nan")
        dx, dy = 1e3 * np.array(r["te_displacement_m"])
        lines.append(f"| {p_kPa:.2f} | {v} | {dx:.2f} | {dy:.2f} | {1e3 * r['max_camber_m']:.2f} "
                     f"| {r['max_camber_x_over_c']:.3f} | {1e6 * r['chamber_area_change_m2']:.1f} "
                     f"| {span:.3f} | {sum(r['newton_iterations'])} |")
    if MPI.COMM_WORLD.rank == 0:
        Path(args.out, "table.md").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
    return 0 if all(r["converged"] for r in records) else 3


if __name__ == "__main__":
    sys.exit(main())

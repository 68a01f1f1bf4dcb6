"""Write, or check, the golden trajectories of the DEM (tests/golden.py) in tests/golden/:
one .npz a scene, and machine.json, the compiler they were made with.

    python tools/make_golden.py            # write them
    python tools/make_golden.py --check    # compare; exit 1 and list what differs

Either way the kernels are compiled for Numba's portable target (tests/golden.py), so the
bits do not depend on this machine's CPU. Write them only for a change that is meant to
move the engine's results, and say why in its commit; a refactoring must pass --check.
"""

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import golden  # noqa: E402
import numpy as np  # noqa: E402

FOLDER = ROOT / "tests" / "golden"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the stored files")
    args = parser.parse_args()
    if not golden.portable():
        # numba reads its target when first imported: start again with it set
        os.execve(sys.executable, [sys.executable, *sys.argv], {**os.environ, **golden.PORTABLE})
    if args.check:
        failed = False
        for name in golden.SCENES:
            differing = golden.differences(name, FOLDER)
            failed = failed or bool(differing)
            print(f"{name}: " + ("identical" if not differing else ", ".join(
                f"{field} ({how})" for field, how in differing.items())))
        sys.exit(1 if failed else 0)
    FOLDER.mkdir(exist_ok=True)
    for name in golden.SCENES:
        state = golden.run(name)
        np.savez_compressed(FOLDER / f"{name}.npz", **state)
        print(f"{name}: {int(state['counters'][0])} steps, t = {state['time'][0]:.6g} s, "
              f"{len(state['episodes'])} contact episodes")
    (FOLDER / "machine.json").write_text(json.dumps(golden.machine(), indent=1) + "\n")


if __name__ == "__main__":
    main()

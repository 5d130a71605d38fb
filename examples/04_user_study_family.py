"""A study of your own system: a dynamic unicycle family run by `hocbf study --plugin`.

The family lives in examples/unicycle_family.py (63 lines of code: system, barriers,
filters, nominal controller and x0 from one input set). This script runs the spec
studies/unicycle.toml through the command line with `--plugin unicycle_family`, writes the
study summary (tables, rates.png, min_b.png), and plots the paths of three rollouts
rebuilt from the inputs stored in the database.

    python examples/04_user_study_family.py [--out DIR]
"""

import argparse
import os
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import hocbf
from hocbf.studies.store import StudyStore

HERE = Path(__file__).resolve().parent
SPEC = HERE.parent / "studies" / "unicycle.toml"


def hocbf_cli(*args: str) -> None:
    """`hocbf ...` in a fresh process that can import the plugin module from examples/."""
    path = os.pathsep.join(p for p in (str(HERE), os.environ.get("PYTHONPATH")) if p)
    env = dict(os.environ, PYTHONPATH=path, MPLBACKEND="Agg")
    subprocess.run([sys.executable, "-m", "hocbf.cli", *args], env=env, check=True)


def plot_paths(db: Path, out: Path) -> Path:
    """Paths of the first three rollouts, each with the hocbf filter and without."""
    sys.path.insert(0, str(HERE))
    import unicycle_family  # registers "unicycle" in this process too

    family = hocbf.studies.get_family("unicycle")
    with StudyStore.open(db) as store:
        rows = [r for r in store.rows() if r["method"] == "hocbf"][:3]
    fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
    for row in rows:
        setup = family.build(row["inputs"])
        for method, style in (("hocbf", "-"), ("unfiltered", ":")):
            traj = hocbf.simulate(
                setup.system,
                setup.controller(),
                setup.safety_filter(method),
                x0=setup.x0,
                dt=setup.dt,
                duration=setup.duration,
            )
            ax.plot(traj.x[:, 0], traj.x[:, 1], style, label=f"#{row['rollout_index']} {method}")
        for centre in unicycle_family.disc_centres(row["inputs"]):  # this rollout's discs
            ax.add_patch(plt.Circle(centre, row["inputs"]["radius"], color="tab:red", alpha=0.15))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7, ncol=2)
    path = out / "unicycle_paths.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    db = out / "unicycle.sqlite"
    hocbf_cli("study", str(SPEC), "--plugin", "unicycle_family", "--db", str(db), "--workers", "1")
    hocbf_cli("study", "--summary", str(db), "--out", str(out / "unicycle-summary"))
    print(f"wrote {plot_paths(db, out)}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("examples-out"), help="output folder")
    main(parser.parse_args().out)

"""The chain builders of the literature, drawn to scale from the chains themselves.

Builds one example of each builder (:func:`chainode.tapered_chain` forward and backward,
:func:`chainode.dimer_chain`, :func:`chainode.decorated_chain`, :func:`chainode.impurity_chain`,
:func:`chainode.random_chain`), writes each chain's full description (``Chain.to_dict``:
radii, masses, contact constants, walls) to ``chains.json`` and draws every picture from
that file with :func:`chainode.plot_chain`.

Files (``--out``, default ``out/chains``): ``chains.json`` and ``chain_<name>.png``.
``--quick`` draws the same chains (they cost nothing); it exists for the common interface.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from _shared import add_docs_option, check_docs_option, docs_copy

import chainode as cn
from chainode.files import write_json
from chainode.plotting import save_figure

GLASS = cn.Material(youngs_modulus=63e9, poisson_ratio=0.23, density=2500.0, name="glass")


def examples() -> dict[str, tuple[cn.Chain, str]]:
    """The example chains and a caption for each."""
    return {
        "tapered_forward": (cn.tapered_chain(20, radius=4e-3, taper=0.08),
                            "tapered_chain(20, taper=0.08): struck at the large end"),
        "tapered_backward": (cn.tapered_chain(20, radius=4e-3, taper=0.08, direction="backward"),
                             "tapered_chain(20, taper=0.08, direction='backward'): struck at the small end"),
        "dimer": (cn.dimer_chain(10, 4e-3, 2e-3), "dimer_chain(10, 4e-3, 2e-3)"),
        "decorated": (cn.decorated_chain(6, 4e-3, 1.5e-3, n_small=2),
                      "decorated_chain(6, 4e-3, 1.5e-3, n_small=2)"),
        "impurity": (cn.impurity_chain(20, 3e-3, impurities={6: (3e-3, GLASS), 14: 1.5e-3}, right_wall="same"),
                     "impurity_chain(20, 3e-3, impurities={6: (3e-3, glass), 14: 1.5e-3}, right_wall='same')"),
        "random": (cn.random_chain(20, 3e-3, 0.3, seed=2026), "random_chain(20, 3e-3, spread=0.3, seed=2026)"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the same chains (drawing them is quick anyway)")
    ap.add_argument("--out", default="out/chains", help="output folder (default out/chains)")
    add_docs_option(ap, "")
    args = ap.parse_args(argv)
    check_docs_option(ap, args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = {name: {"caption": cap, "chain": chain.to_dict()} for name, (chain, cap) in examples().items()}
    write_json(out / "chains.json", data)
    figures = []
    for name, entry in json.loads((out / "chains.json").read_text()).items():
        chain = cn.Chain.from_dict(entry["chain"])
        fig = cn.plot_chain(chain, title=entry["caption"])
        figures.append(save_figure(fig, out / f"chain_{name}.png", dpi=110))
        print(f"{name:18s} {chain!r}")
    print(f"wrote {out / 'chains.json'} and {len(data)} figures")
    docs_copy(args, figures, "")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

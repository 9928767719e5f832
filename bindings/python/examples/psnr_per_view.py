"""Load a capture, encode it with two backends, plot PSNR per held-out view, export for
Gaussian-splatting viewers: the README's notebook-style example, as a script.

    python bindings/python/examples/psnr_per_view.py [DATASET] [-o OUT_DIR]

DATASET defaults to the development capture, data/mitsuba-teapot (path-traced photographs,
no manifest). matplotlib is optional: without it the table is printed and no plot is drawn.
"""

import argparse
from pathlib import Path

import numpy as np

import plf

BACKENDS = {"sh:3:2560": {}, "sg:2 q8": {"quantize": "q8"}}


def psnr_per_view(field, test):
    """Display-value PSNR of `field` against each held-out view's photographed colours."""
    # The point of every held-out sample, and the views in order.
    point = np.repeat(np.arange(len(field)), np.diff(test["offsets"]).astype(np.int64))
    scores = []
    for view, eye in enumerate(test["eyes"]):
        rows = np.flatnonzero(test["views"] == view)
        if rows.size:
            colours = field.reconstruct(eye)  # every point, one batch call
            scores.append(plf.psnr(colours[point[rows]], test["colours"][rows]))
    return np.array(scores)


def main(argv=None):
    a = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("dataset", nargs="?", default="data/mitsuba-teapot")
    a.add_argument("-o", "--output", type=Path, default=Path("out/python-example"))
    args = a.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    manifest = (Path(args.dataset) / "plf-manifest.json").exists()

    train = plf.capture(args.dataset, no_manifest=not manifest)  # the samples to fit
    test = plf.capture(args.dataset, "test", truth=True, no_manifest=not manifest)  # held out
    print(f"{len(train['positions'])} points, {len(train['directions'])} training samples")

    results = {}
    for name, options in BACKENDS.items():
        field, report = plf.encode(train, backend=name.split()[0], **options)
        field.write(args.output / f"{name.replace(':', '_').replace(' ', '_')}.plf")
        results[name] = (field, psnr_per_view(field, test))
        print(
            f"{name:>10}: {field.nbytes / len(field):6.1f} B/point, encoded in {report['seconds']:.1f} s, "
            f"PSNR per view {results[name][1].mean():.2f} dB (min {results[name][1].min():.2f})"
        )

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)")
    else:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for name, (field, scores) in results.items():
            ax.plot(scores, marker="o", ms=3, label=f"{name} ({field.nbytes / len(field):.0f} B/point)")
        ax.set_xlabel("held-out view")
        ax.set_ylabel("PSNR, display values (dB)")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.output / "psnr_per_view.png", dpi=120)
        print(f"wrote {args.output / 'psnr_per_view.png'}")

    best = max(results, key=lambda k: results[k][1].mean())
    r = results[best][0].export_3dgs(args.output / "best_3dgs.ply")
    print(f"exported {best} as {r['gaussians']} Gaussians ({r['method']}) to {args.output / 'best_3dgs.ply'}")


if __name__ == "__main__":
    main()

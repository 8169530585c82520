"""`affcli query`: condition on any subset of object / effect / agent actions, generate the rest."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

HELP = "Generate channels (object image, effect, agent actions) from any subset of given ones."


def _pairs(items: list[str], what: str, flag: str) -> dict[str, str]:
    from affcli.errors import InputError

    out = {}
    for item in items:
        for part in item.split(","):
            if not part.strip():
                continue
            name, sep, value = part.partition("=")
            if not sep or not name.strip() or not value.strip():
                raise InputError(f"{flag} expects NAME={what}, got {part!r}")
            out[name.strip()] = value.strip()
    return out


def parse_weights(text: str | None) -> dict[str, float] | None:
    """--weights NAME=NUMBER,... (query, imitate) as a dict; None when not given."""
    from affcli.errors import InputError

    if not text:
        return None
    try:
        return {k: float(v) for k, v in _pairs([text], "NUMBER", "--weights").items()}
    except ValueError:
        raise InputError(f"--weights expects NAME=NUMBER pairs, got {text!r}") from None


def query(
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", "-c", help="Checkpoint or run folder (default: the newest under checkpoints/)."),
    object_: Optional[Path] = typer.Option(None, "--object", help="Object depth image: 16-bit PNG in mm or .npy (H, W) in m, of the model's size (a camera's image of another size: see --object-crop)."),
    effect: Optional[Path] = typer.Option(None, "--effect", help="Effect: .npy (T, d) full trajectory, .npz with t and y, or .csv with a t column."),
    agent: Optional[list[str]] = typer.Option(None, "--agent", help="AGENT=FILE joint trajectory (same formats as --effect); repeatable."),
    want: list[str] = typer.Option(..., "--want", "-w", help="Channel to generate: object, effect, an agent name, or all; repeatable."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Folder for NAME.npy, NAME_std.npy, object.png and query.json."),
    as_json: bool = typer.Option(False, "--json", help="Print the query summary as JSON on stdout."),
    weights: Optional[str] = typer.Option(None, "--weights", help="Blending weights of the given channels, e.g. object=0.5,effect=0.5."),
    T: Optional[int] = typer.Option(None, "--T", min=1, max=10_000, help="Time points of generated trajectories (default: the dataset's own, 100)."),
    # a camera's depth image of another size: any of these turns the depth-safe method on (docs/datasets-import.md)
    object_crop: Optional[str] = typer.Option(None, "--object-crop", help="--object is a camera image: keep center (the largest centred "
                                              "window of the model's aspect ratio; the default), object (a window centred on the object, "
                                              "found as the pixels nearer than the fitted table plane) or the box x0,y0,x1,y1 (pixels)."),
    object_window: Optional[str] = typer.Option(None, "--object-window", help="With --object-crop object: the window's size HxW in camera "
                                                "pixels, e.g. 96x96 (default: the model's image size)."),
    object_resize: Optional[str] = typer.Option(None, "--object-resize", help="The crop to the model's size: nearest (the pixel under each "
                                                "output pixel's centre; default) or minpool (the nearest surface of each cell); never interpolated."),
    object_margin: Optional[float] = typer.Option(None, "--object-margin", help="With --object-crop object: metres nearer than the table "
                                                  "plane that count as the object (default 0.01)."),
    depth_scale: Optional[float] = typer.Option(None, "--depth-scale", help="Metres per unit of a 16-bit --object PNG (default 0.001: "
                                                "millimetres; a camera's own depth scale otherwise)."),
) -> None:
    import json
    import sys

    from affcli import query as q
    from affcli.errors import InputError

    from affcli.data.depth_image import DepthMethod

    agents = {k: Path(v) for k, v in _pairs(agent or [], "FILE", "--agent").items()}
    camera = DepthMethod.from_options(object_crop, object_window, object_resize, object_margin, depth_scale)
    if camera is not None and object_ is None:
        raise InputError("--object-crop, --object-window, --object-resize, --object-margin and --depth-scale prepare --object; give --object")
    w = parse_weights(weights)
    if object_ is None and effect is None and not agents:
        raise InputError("give at least one of --object, --effect, --agent NAME=FILE to condition on")
    if out is not None:
        from affcli.io import output_dir

        output_dir(out, create=False)  # refuse a bad --out before loading anything
    if checkpoint is None:
        from affcli.checkpoint import newest_run

        checkpoint = newest_run()
        print(f"affcli: using checkpoint {checkpoint}", file=sys.stderr)
    predictor = q.load(checkpoint)
    given = q.given_from_files(predictor, object_, effect, agents, camera)
    pred = predictor.predict(given, want, w, T)
    if "object" in given:  # for every wanted agent: can it cause the effect asked for (its action's predicted effect)?
        for a in [c for c in pred.outputs if c in dict(predictor.channels.agents)]:
            pred.feasibility[a] = predictor.feasibility_many([given], a, [pred.outputs[a].mean], weights=w)[0]
    if out is not None:
        pred.save(out)
    summary = pred.summary()
    if as_json:
        print(json.dumps(summary, indent=1))
        return
    from rich.table import Table

    from affcli.cli.console import stdout_console

    table = Table(title=f"given {'+'.join(summary['given'])} (weights {', '.join(f'{k}={v:.2f}' for k, v in summary['weights'].items())})")
    timed = any("duration_s" in r for r in summary["outputs"].values())  # a model trained on real durations
    for col in ("channel", "shape", "mean std", *(("duration (s)",) if timed else ()), "ambiguous", "can cause the effect"):
        table.add_column(col)
    feasible = summary.get("feasibility", {})
    for c, r in summary["outputs"].items():
        f = feasible.get(c, {}).get("feasible")
        dur = (f"{r['duration_s']:.3g} ± {r['duration_std_s']:.2g}" if "duration_s" in r else "–",) if timed else ()
        table.add_row(c, "x".join(map(str, r["shape"])), f"{r['mean_std']:.4g}", *dur, "yes" if r["ambiguous"] else "no",
                      "–" if f is None else ("yes" if f else "NO: its action is predicted not to cause it"))
    stdout_console().print(table)
    if out is not None:
        print(f"wrote {out}/")
    elif not as_json:
        print("(use --out DIR to save the generated arrays)")

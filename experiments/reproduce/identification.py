"""The ``identification`` part of ``softrigid reproduce`` (paper Fig. 5, the R^2 ranking): ``collect``
of 90 trials on a simulated testbed, ``identify`` of the four coupling models, R^2 beside the paper's.
See ``docs/reproduce.md``."""

from __future__ import annotations

import pathlib
import tempfile
from typing import Any

import numpy as np

from .common import Progress, pyplot, save_figure, write_json
from .settings import (
    Settings,
    identification_settings,
)


def _coupling_r2(data: Any, fit: Any, link_lengths: tuple[float, float]) -> float:
    """R^2 of the coupling torque alone: ``tau - k_d1 q1`` against ``k phi'(q1 - q2)``."""
    from softrigid.envs.coupling import make_coupling

    law = make_coupling(fit.model, *link_lengths)
    y = data.tau - fit.k_d1 * data.q1
    resid = y - fit.k * law.dphi(data.q1 - data.q2)
    return float(1.0 - np.sum(resid**2) / np.sum((y - y.mean()) ** 2))


def _static(data: Any, static_velocity: float) -> Any:
    """The samples ``identify`` fits: both links slower than ``static_velocity`` (rad/s)."""
    return data.select((np.abs(data.dq1) < static_velocity) & (np.abs(data.dq2) < static_velocity))


def collect_trials(c: dict[str, Any], out: pathlib.Path, **overrides: Any) -> Any:
    """``collect`` with the settings ``c`` (``identification_settings(s)["collect"]`` or
    ``["ideal"]``), no progress bar, into the trial log ``out``; ``overrides``: other ``collect``
    arguments (``force``, ``argv``, a narrower ``angle_range``, ...). Returns its report."""
    from ..collect import collect

    options = {k: v for k, v in c.items() if k != "env_id"} | overrides
    return collect(c["env_id"], out=out, progress=False, **options)


def _ideal(kw: dict[str, Any], s: Settings) -> dict[str, Any]:
    """The consistency check: the same protocol on the ideal plant, R^2 of every model."""
    from ..identify import identify

    c = kw["ideal"]
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "ideal.csv"
        collect_trials(c, path, argv=list(s.argv))
        fits, _ = identify(path, **kw["identify"])
    return {
        "plant": c["env_kwargs"]["coupling"],
        "noise_q": c["noise_q"],
        "noise_tau": c["noise_tau"],
        "r2": {m: f.r2 for m, f in fits.items()},
    }


def part_identification(out: pathlib.Path, s: Settings, bar: Progress) -> dict[str, Any]:
    """Fig. 5 and the R^2 ranking: ``collect`` then ``identify`` on a neo-Hookean testbed."""
    from ..identify import identify, load_trials

    kw = identification_settings(s)
    c, fit_kw = kw["collect"], kw["identify"]
    trials_csv = out / "trials.csv"
    report = collect_trials(c, trials_csv, force=True, argv=list(s.argv))
    bar.update("collect")
    fits, summary = identify(
        trials_csv, out=out / "identify", force=True, argv=list(s.argv), **fit_kw
    )
    small, _ = identify(trials_csv, delta_max=kw["delta_max"], **fit_kw)
    data = _static(load_trials(trials_csv), fit_kw["static_velocity"])
    bar.update("identify")
    result: dict[str, Any] = {
        "trials": c["trials"],
        "samples": report.samples,
        "static_samples": summary["static"],
        "noise_q": c["noise_q"],
        "noise_tau": c["noise_tau"],
        "plant": c["env_kwargs"]["coupling"],
        "effects": c["env_kwargs"].get("effects"),
        "angle_range": list(c["angle_range"]),
        "torque_limit": kw["reach"]["torque_limit"],
        "range_note": (
            f"set points within +-{c['angle_range'][1]:g} rad: a held trial's static torque "
            f"reaches {kw['reach']['torque_limit']:.3g} N m there, the end of the XM430's "
            "torque-current graph"
        ),
        "ideal": _ideal(kw, s),
        "fits": {
            m: f.as_dict() | {"r2_coupling": _coupling_r2(data, f, fit_kw["link_lengths"])}
            for m, f in fits.items()
        },
        "small_angle": {"delta_max": kw["delta_max"], "r2": {m: f.r2 for m, f in small.items()}},
    }
    bar.update("ideal plant")

    from ..claims import PAPER_R2

    plt = pyplot()
    models = list(PAPER_R2)
    x = np.arange(len(models))
    fig, ax = plt.subplots(figsize=(8, 3.8))
    ax.bar(
        x - 0.27, [PAPER_R2[m] for m in models], 0.26, label="paper (hardware, N = 90)", color="0.6"
    )
    ours = np.array([result["fits"][m]["r2"] for m in models])
    ax.bar(
        x,
        ours,
        0.26,
        label=r"ours: $R^2$ of $\tau$ ($k_{d1}$ fitted)",
    )
    ax.bar(
        x + 0.27,
        [result["fits"][m]["r2_coupling"] for m in models],
        0.26,
        label=r"ours: $R^2$ of the coupling torque $\tau - k_{d1} q_1$",
    )
    ax.set_xticks(x, models)
    ax.set_ylabel("$R^2$")
    ax.set_ylim(min(0.0, ax.get_ylim()[0]), 1.4)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("Identification on the twin with effects (Fig. 5: identify/identify.png)")
    fig.tight_layout()
    save_figure(fig, out / "identification-r2.png")
    write_json(out / "identification.json", result)
    bar.update("plots")
    return result

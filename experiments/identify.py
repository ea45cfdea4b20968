"""Identification of coupling models from trial logs (paper section "Model Validation").

Every model is ``U = k phi(delta)``, so each static sample of link 1 gives one linear equation, the
static torque balance (``g = 0`` on the testbed, as the paper neglects gravity):

    tau = k_d1 q1 + k phi'(delta),   delta = q1 - q2

fitted by ordinary least squares for every model. By default the joint spring ``k_d1`` is a second
unknown regressor, as on a real testbed; ``joint_stiffness=`` fixes it (zero included). Reported per
model: ``k`` (the model's own stiffness) and its standard error ``k_se``, ``coupling_stiffness = k
phi''(0)`` (N m/rad), ``r2``, ``r2_cv`` (k-fold by trial), ``rmse`` (N m), ``k_d1`` (fitted or fixed),
and ``k_d2`` from the free samples' balance of link 2 (``k_d2 q2 = k phi'(delta)``) when there are any.

A sample is static when ``|dq1|`` and ``|dq2|`` are below ``static_velocity``; the others are counted
and left out, never silently dropped. Trial logs are read by ``softrigid.hardware.trial_log``
(:func:`load_trials`, re-exported here); a log it cannot read is an :class:`IdentificationError`
naming the file.

Nothing silently wrong. Data that cannot determine any fit is refused
(:class:`IdentificationError`, no file written), with the cause and the data that would fix it:
a row repeated exactly (a log appended to itself), fewer than 2 trials (one set point), no more
samples than parameters, ``tau`` constant; with
``k_d1`` fitted, no trial with link 2 held, or ``delta`` and ``q1`` (nearly) proportional over
the samples (the condition number of ``[delta, q1]`` with unit-length columns, Belsley's scaling,
above :data:`COND_ERROR`): the coupling cannot be told from the joint spring.

Every model is then reported, one row each (:class:`ModelFit`), and the physical ones ranked by
``R^2`` (:func:`rank_fits`). A model is *not physical* (a row with its statistics and
``problems``, no parameter file, a warning) when its fitted ``k <= 0`` or a joint spring
(``k_d1`` fitted, or ``k_d2``) comes out negative: the model compensating its own mismatch, not a
physical robot. It is *not fitted* (NaN numbers, ``fitted=False``, why in ``problems``) when its
own design is ill-conditioned (condition number above :data:`COND_ERROR`), the fit is not finite,
or samples lie outside its valid range. A model's condition number above :data:`COND_WARN` gives
the fit with an :class:`IdentificationWarning`. See docs/identification.md.
"""

from __future__ import annotations

import codecs
import csv
import json
import math
import pathlib
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Any

import numpy as np
from numpy.typing import NDArray
from softrigid.envs.coupling import coupling_names, make_coupling
from softrigid.envs.robot_params import BOUNDS
from softrigid.hardware.trial_log import TrialData, TrialLogError, load_trials

from .checks import atomic_write_text, check_number, check_output_dir
from .run_record import json_safe, read_run_record, record_path, write_run_record

# TrialData and load_trials live with the trial-log writer (softrigid.hardware.trial_log) and are
# re-exported here, where identification's users have imported them from.
__all__ = [
    "TrialData",
    "ModelFit",
    "load_trials",
    "fit_model",
    "identify",
    "rank_fits",
    "format_fits",
    "IdentificationError",
    "IdentificationWarning",
    "condition_number",
    "check_identifiable",
    "COND_WARN",
    "COND_ERROR",
]

CV_SEED = 0  # the cross-validation fold split is fixed, so a fit is reproducible
#: rad/s: the largest ``static_velocity`` taken. A sample moving faster is not static (a link at
#: 0.5 rad/s is ~21 of the XM430's 0.229 rpm velocity units, and crosses collect's 2.4 rad range of
#: set points in 5 s): with 1e9, every transient was fitted as a torque balance
MAX_STATIC_VELOCITY = 0.5
#: condition number (unit-length columns) above which a fit comes with a warning
COND_WARN = 10.0
#: ... and above which it is refused: the standard errors are inflated about this many times
COND_ERROR = 100.0


class IdentificationError(ValueError):
    """Input that identification cannot use, and why."""


class IdentificationWarning(UserWarning):
    """A fit that is given, but on near-collinear data or with a part that is not physical."""


@dataclass(frozen=True)
class ModelFit:
    """One model's fit (see the module docstring for the fields).

    ``condition_number``: of the model's design with unit-length columns; ``warnings``: what the
    fit should be read with; ``problems``: why it is not physical and gets no parameter file
    (empty when it is physical); ``fitted``: False when the model could not be fitted at all on
    these samples (its numbers are NaN, ``problems`` says why)."""

    model: str
    k: float
    k_se: float
    coupling_stiffness: float
    r2: float
    r2_cv: float
    rmse: float
    k_d1: float
    k_d1_se: float | None
    k_d2: float | None
    n: int
    condition_number: float = math.nan
    warnings: tuple[str, ...] = ()
    problems: tuple[str, ...] = ()
    fitted: bool = True

    @property
    def physical(self) -> bool:
        """Fitted with a positive stiffness and springs >= 0: it gets a parameter file and a rank."""
        return self.fitted and not self.problems

    def as_dict(self) -> dict[str, Any]:
        out = {
            k: getattr(self, k)
            for k in (
                "k",
                "k_se",
                "coupling_stiffness",
                "r2",
                "r2_cv",
                "rmse",
                "k_d1",
                "k_d1_se",
                "k_d2",
                "n",
                "condition_number",
            )
        }
        return out | {
            "fitted": self.fitted,
            "physical": self.physical,
            "warnings": list(self.warnings),
            "problems": list(self.problems),
        }


def _not_fitted(name: str, n: int, why: str, condition_number: float = math.nan) -> ModelFit:
    """The row of a model that these samples cannot fit (``why``): NaN numbers, not physical."""
    nan = math.nan
    return ModelFit(
        model=name, k=nan, k_se=nan, coupling_stiffness=nan, r2=nan, r2_cv=nan, rmse=nan,
        k_d1=nan, k_d1_se=None, k_d2=None, n=n, condition_number=condition_number,
        warnings=(f"{name}: not fitted: {why}",), problems=(why,), fitted=False,
    )  # fmt: skip


def rank_fits(fits: dict[str, ModelFit]) -> list[str]:
    """The models in the order of the comparison: the physical ones by ``r2``, best first, then
    the others (by ``r2``, those not fitted last)."""

    def key(name: str) -> tuple[int, float]:
        f = fits[name]
        return (0 if f.physical else 1 if f.fitted else 2, -f.r2 if math.isfinite(f.r2) else 0.0)

    return sorted(fits, key=key)


def condition_number(X: NDArray) -> float:
    """The 2-norm condition number of ``X`` (N, p) with its columns scaled to unit length (the
    scaling of Belsley, Kuh and Welsch): 1 for orthogonal columns, ``inf`` for a zero column or
    exactly dependent ones."""
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[0] < X.shape[1] or not np.all(np.isfinite(X)):
        return math.inf
    norms = np.linalg.norm(X, axis=0)
    if np.any(norms == 0):
        return math.inf
    s = np.linalg.svd(X / norms, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > s[0] * 1e-15 else math.inf


def _design(law, q1: NDArray, q2: NDArray, fixed_kd1: float | None) -> NDArray:
    dphi = law.dphi(q1 - q2)
    return dphi[:, None] if fixed_kd1 is not None else np.column_stack([dphi, q1])


def _ols(X: NDArray, y: NDArray) -> tuple[NDArray, NDArray, float]:
    # data of absurd magnitude (tau ~ 1e200) overflows the sums of squares: that is not a
    # warning with numpy's source line but a fit that is not finite, which fit_model reports
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        beta, *_ = np.linalg.lstsq(X, y, rcond=None)
        resid = y - X @ beta
        dof = max(1, len(y) - X.shape[1])
        rss = float(resid @ resid)
        sigma2 = rss / dof
        cov = sigma2 * np.linalg.pinv(X.T @ X)
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return beta, se, rss


def _fmt_cond(c: float) -> str:
    return "inf (exactly dependent)" if math.isinf(c) else f"{c:.3g}"


def check_identifiable(
    data: TrialData, joint_stiffness: float | None = None
) -> tuple[float | None, list[str]]:
    """Whether the static samples ``data`` can determine the fit at all, before any model.

    Returns ``(condition number of [delta, q1] or None when k_d1 is fixed, warnings)``; raises
    :class:`IdentificationError` naming the cause and the data that would fix it (module
    docstring)."""
    n = len(data)
    where = data.path
    if n == 0:
        raise IdentificationError(
            f"{where}: no static sample to fit; collect trials that settle, or loosen "
            "--static-velocity (or --delta-max)"
        )
    p = 1 if joint_stiffness is not None else 2
    if n <= p:
        raise IdentificationError(
            f"{where}: {n} static sample(s) for {p} parameter(s) "
            f"({'k' if p == 1 else 'k and k_d1'}); collect more trials (or loosen "
            "--static-velocity)"
        )
    trials = np.unique(data.trial)
    held = data.held == 1
    if len(trials) < 2:
        raise IdentificationError(
            f"{where}: the {n} static sample(s) come from a single trial (one set point), which "
            "cannot separate the coupling from the joint spring nor be cross-validated; add "
            "trials at other set points, with link 2 free and held (softrigid collect --trials N)"
        )
    if float(np.ptp(data.tau)) == 0.0:
        raise IdentificationError(
            f"{where}: tau is {data.tau[0]:g} N m in every static sample: there is nothing to fit; "
            "add trials at other set points"
        )
    if joint_stiffness is not None:
        return None, []
    if not held.any():
        raise IdentificationError(
            f"{where}: all {n} static samples are from trials with link 2 free, where link 2 "
            "follows link 1 and delta = q1 - q2 is a function of q1: the coupling cannot be told "
            "from link 1's joint spring k_d1; add trials with link 2 held (collect runs half of "
            "each), or fix k_d1 with --joint-stiffness"
        )
    cond = condition_number(np.column_stack([data.q1 - data.q2, data.q1]))
    if cond > COND_WARN:
        if not (~held).any():
            q2 = data.q2[held]
            fix = (
                f"all {n} static samples are from trials with link 2 held (q2 from {q2.min():.3g} "
                f"to {q2.max():.3g} rad), so delta = q1 - q2 moves with q1 and the coupling "
                "cannot be told from link 1's joint spring k_d1; add trials with link 2 free (or "
                "hold link 2 at different angles), or fix k_d1 with --joint-stiffness"
            )
        else:
            fix = (
                "delta = q1 - q2 and q1 are nearly proportional over these samples, so the "
                "coupling can hardly be told from link 1's joint spring k_d1; add trials with "
                "link 2 free and held over a wider range of set points, or fix k_d1 with "
                "--joint-stiffness"
            )
        if cond > COND_ERROR:
            raise IdentificationError(
                f"{where}: the data cannot determine k and k_d1 (condition number of [delta, q1] "
                f"{_fmt_cond(cond)} > {COND_ERROR:g}): {fix}"
            )
        return cond, [
            f"near-collinear data (condition number of [delta, q1] {_fmt_cond(cond)} > "
            f"{COND_WARN:g}): the estimates are uncertain; {fix}"
        ]
    return cond, []


def fit_model(
    data: TrialData,
    name: str,
    *,
    joint_stiffness: float | None = None,
    link_lengths: tuple[float, float] = (0.08, 0.08),
    folds: int = 5,
    check_data: bool = True,
) -> ModelFit:
    """OLS fit of coupling model ``name`` on static samples ``data``.

    Raises :class:`IdentificationError` when the data cannot determine it (module docstring;
    ``check_data=False`` skips :func:`check_identifiable`, for a caller that has run it)."""
    folds = check_number("folds", folds, low=2, integer=True)
    if joint_stiffness is not None:
        joint_stiffness = check_number("joint_stiffness", joint_stiffness, low=0)
    if check_data:
        check_identifiable(data, joint_stiffness)
    law = make_coupling(name, *link_lengths)
    lo, hi = law.valid_range
    delta = data.q1 - data.q2
    outside = int(np.sum((delta <= lo) | (delta >= hi)))
    if outside:
        return _not_fitted(
            name,
            len(data),
            f"{outside} sample(s) with delta = q1 - q2 outside its valid range ({lo:.4g}, "
            f"{hi:.4g}) rad, where it is not defined; restrict the fit (--delta-max)",
        )
    y = data.tau - (joint_stiffness * data.q1 if joint_stiffness is not None else 0.0)
    X = _design(law, data.q1, data.q2, joint_stiffness)
    p = X.shape[1]
    if len(y) <= p:
        raise IdentificationError(
            f"{data.path}: {len(y)} static sample(s) for {p} parameter(s) of {name!r}; "
            "collect more trials (or loosen static_velocity)"
        )
    cond = condition_number(X)
    regressors = "phi'(delta) and q1" if p == 2 else "phi'(delta)"
    if cond > COND_ERROR:
        fix = (
            "phi'(delta) is 0 in every sample (delta = q1 - q2 = 0): add trials with link 2 held"
            if p == 1
            else f"its regressors {regressors} are nearly proportional over these samples: "
            "add held trials at larger set points (a wider delta range), or fix k_d1 with "
            "--joint-stiffness"
        )
        return _not_fitted(
            name,
            len(y),
            f"ill-conditioned design (condition number {_fmt_cond(cond)} > {COND_ERROR:g}): {fix}",
            condition_number=cond,
        )
    fit_warnings: list[str] = []
    if cond > COND_WARN:
        fit_warnings.append(
            f"{name}: near-collinear design (condition number {_fmt_cond(cond)} > {COND_WARN:g}); "
            "k and k_d1 are uncertain (see k_se): add trials with link 2 free and held over a "
            "wider range"
        )
    beta, se, rss = _ols(X, y)
    k = float(beta[0])
    k_d1 = float(beta[1]) if joint_stiffness is None else float(joint_stiffness)
    infinite = [
        what
        for what, value in (
            ("k", k),
            ("k_d1", k_d1),
            ("the standard error of k", se[0]),
            ("the standard error of k_d1", se[-1] if p == 2 else 0.0),
            ("the residual sum of squares", rss),
        )
        if not math.isfinite(value)
    ]
    if infinite:
        scale = float(np.max(np.abs(y)))
        return _not_fitted(
            name,
            len(y),
            f"the fit is not finite: {', '.join(infinite)} overflow(s) (k = {k:.4g}, k_d1 = "
            f"{k_d1:.4g}, |tau| up to {scale:.3g} N m); check the units of the tau column",
            condition_number=cond,
        )
    problems = []
    if k <= 0:
        # reported with its statistics (how badly this model fits is part of the comparison)
        problems.append(
            f"fitted k = {k:.4g} <= 0 (coupling_stiffness {k * law.ddphi0:.4g} N m/rad), but a "
            "stiffness must be positive: this model does not describe these samples"
        )
    tss = float(np.sum((data.tau - data.tau.mean()) ** 2))
    r2 = 1.0 - rss / tss
    # cross-validation, k-fold by trial; every fold must be fitted, or there is no r2_cv
    trials = np.unique(data.trial)
    n_folds = min(folds, len(trials))
    if n_folds < folds:
        fit_warnings.append(
            f"{name}: cross-validation by trial with {n_folds} folds (one trial each): there are "
            f"fewer trials than folds={folds}"
        )
    order = np.random.default_rng(CV_SEED).permutation(trials)
    press, failed = 0.0, ""
    for f in range(n_folds):
        test = np.isin(data.trial, order[f::n_folds])
        train = ~test
        held_train = (data.held[train] == 1).any()
        c = condition_number(X[train])
        if train.sum() <= p or c > COND_ERROR or (joint_stiffness is None and not held_train):
            failed = (
                f"fold {f + 1}/{n_folds} leaves {int(train.sum())} training sample(s) "
                + ("without a held trial" if joint_stiffness is None and not held_train else "")
                + (f" with condition number {_fmt_cond(c)}" if c > COND_ERROR else "")
            ).rstrip()
            break
        b, *_ = np.linalg.lstsq(X[train], y[train], rcond=None)
        press += float(np.sum((y[test] - X[test] @ b) ** 2))
    if failed:
        r2_cv = math.nan
        fit_warnings.append(
            f"{name}: no cross-validated R^2: {failed}, which cannot be fitted; add trials "
            "(free and held), or use fewer folds"
        )
    else:
        r2_cv = 1.0 - press / tss
    free = data.held == 0
    k_d2 = None
    if free.sum() >= 2 and np.sum(data.q2[free] ** 2) > 0:
        coupling_on_2 = k * law.dphi(delta[free])
        k_d2 = float(np.sum(coupling_on_2 * data.q2[free]) / np.sum(data.q2[free] ** 2))
    if k_d2 is None:
        fit_warnings.append(
            f"{name}: k_d2 is not identified (no static sample with link 2 free); its parameter "
            "file keeps the default joint spring of link 2"
        )
    if joint_stiffness is None and k_d1 < 0:
        problems.append(f"fitted k_d1 = {k_d1:.4g} N m/rad < 0")
    if k_d2 is not None and k_d2 < 0:
        problems.append(f"k_d2 = {k_d2:.4g} N m/rad < 0 from the free samples")
    if problems:
        why = (
            "the model makes up for its mismatch with a negative spring"
            if k > 0
            else "restrict the fit (--delta-max) or add trials with link 2 free and held over "
            "the range"
        )
        fit_warnings.append(
            f"{name}: {' and '.join(problems)}: {why}; its fit is reported, not physical, and no "
            "parameter file is written"
        )
    return ModelFit(
        model=name,
        k=k,
        k_se=float(se[0]),
        coupling_stiffness=k * law.ddphi0,
        r2=float(r2),
        r2_cv=float(r2_cv),
        rmse=math.sqrt(rss / len(y)),
        k_d1=k_d1,
        k_d1_se=float(se[1]) if joint_stiffness is None else None,
        k_d2=k_d2,
        n=len(y),
        condition_number=cond,
        warnings=tuple(fit_warnings),
        problems=tuple(problems),
    )


def _read_log(path: str | pathlib.Path) -> TrialData:
    """:func:`load_trials`, with every failure an :class:`IdentificationError` naming the file."""
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError:
        head = b""  # load_trials says why it cannot read it
    if head.startswith(codecs.BOM_UTF8):
        raise IdentificationError(
            f'{path} starts with a UTF-8 byte-order mark (BOM, as a spreadsheet\'s "CSV UTF-8" '
            "writes it): save the trial log as plain CSV, UTF-8 without BOM, or remove its first "
            "3 bytes"
        )
    if head.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise IdentificationError(
            f"{path} is UTF-16 text; a trial log is a UTF-8 (or ASCII) CSV file: save it as UTF-8"
        )
    try:
        data = load_trials(path)
    except TrialLogError as err:
        raise IdentificationError(str(err)) from err
    except UnicodeDecodeError as err:
        # the reader decodes in chunks: find the first bad byte's offset in the file itself
        at, value = err.start, err.object[err.start]
        try:
            pathlib.Path(path).read_bytes().decode(err.encoding)
        except UnicodeDecodeError as whole:
            at, value = whole.start, whole.object[whole.start]
        except (OSError, LookupError):
            pass
        raise IdentificationError(
            f"{path} is not a text CSV file: byte {at} (0x{value:02x}) is not {err.encoding} "
            f"({err.reason}); a trial log is a UTF-8 CSV with the header "
            "t,q1,q2,dq1,dq2,tau,held,trial"
        ) from err
    except csv.Error as err:
        raise IdentificationError(
            f"{path} is not a CSV text file ({err}); a trial log is a UTF-8 CSV with the header "
            "t,q1,q2,dq1,dq2,tau,held,trial"
        ) from err
    if len(data) == 0:  # said as what the file is, not as "no static sample" (none to select)
        raise IdentificationError(
            f"{path} holds no rows, only its header; a trial log has one row per control step "
            "(softrigid collect writes one)"
        )
    return data


def _check_no_repeats(data: TrialData) -> None:
    """An :class:`IdentificationError` when a row is repeated, every standard column equal
    (``trial`` and ``t`` included): a log appended to itself, or a trial pasted twice, is not new
    data, yet each copy would count as a sample and shrink every standard error by sqrt(2)."""
    if len(data) < 2:
        return
    floats = [getattr(data, c) for c in ("t", "q1", "q2", "dq1", "dq2", "tau", "held")]
    order = np.lexsort([*floats, data.trial])
    rows = np.column_stack([c[order] for c in floats])
    trial = data.trial[order]  # int64, compared as such (ids beyond 2**53 stay apart)
    same = np.all(rows[1:] == rows[:-1], axis=1) & (trial[1:] == trial[:-1])
    if not same.any():
        return
    first = order[int(np.flatnonzero(same)[0]) + 1]
    raise IdentificationError(
        f"{data.path}: {int(same.sum())} row(s) repeat another row exactly (the first: trial "
        f"{int(data.trial[first])} at t = {float(data.t[first]):g} s): a log appended to itself, "
        "or a trial pasted twice, is not new data and would shrink every standard error; "
        "remove the repeated rows (each sample once)"
    )


def _check_trials(data: TrialData) -> None:
    """An :class:`IdentificationError` for a log no collect run writes, each named with its row's
    trial: a negative ``t`` or trial id, ``t`` going back within a trial (rows out of order, or two
    trials under one id) or never advancing over it, a ``set_point`` that changes within a trial,
    or a trial with rows held and free (link 2 is held or free for a whole trial: mixed, its
    samples would be split between the two balances)."""
    where = data.path
    if np.any(data.t < 0):
        i = int(np.flatnonzero(data.t < 0)[0])
        raise IdentificationError(
            f"{where}: t = {float(data.t[i]):g} s (trial {int(data.trial[i])}) is negative; "
            "expected the time since the trial began, s >= 0"
        )
    if np.any(data.trial < 0):
        i = int(np.flatnonzero(data.trial < 0)[0])
        raise IdentificationError(
            f"{where}: trial id {int(data.trial[i])} is negative; expected an integer >= 0 "
            "(collect numbers the trials 0, 1, ...)"
        )
    # each trial's rows in file order (a stable sort by id), compared with their neighbours: one
    # pass, however many trials
    order = np.argsort(data.trial, kind="stable")
    trial, held, t = data.trial[order], data.held[order], data.t[order]
    same = trial[1:] == trial[:-1]
    mixed = np.flatnonzero(same & (held[1:] != held[:-1]))
    if mixed.size:
        raise IdentificationError(
            f"{where}: trial {int(trial[mixed[0]])} has rows with held=0 and held=1; a trial is "
            "free or held throughout (give the held and the free runs their own trial ids)"
        )
    # a coarse clock may repeat a t, but a trial whose t never moves has no clock at all (every
    # row at t = 0.01 was accepted and fitted); np.unique over (trial, t) pairs, one pass
    ids, rows = np.unique(trial, return_counts=True)
    first = np.searchsorted(trial, ids)
    spans = np.maximum.reduceat(t, first) - np.minimum.reduceat(t, first)
    frozen = np.flatnonzero((rows > 1) & (spans == 0))
    if frozen.size:
        k = int(frozen[0])
        raise IdentificationError(
            f"{where}: all {int(rows[k])} rows of trial {int(ids[k])} have t = "
            f"{float(t[first[k]]):g} s; expected the time since the trial began, advancing over "
            "the trial (collect writes one row per control step)"
        )
    if data.set_point is not None:
        sp = data.set_point[order]
        moved = np.flatnonzero(same & (sp[1:] != sp[:-1]))
        if moved.size:
            j = int(moved[0])
            raise IdentificationError(
                f"{where}: in trial {int(trial[j])}, set_point changes from {float(sp[j]):g} to "
                f"{float(sp[j + 1]):g} rad at t = {float(t[j + 1]):g} s; a trial holds one set "
                "point (collect writes one per trial): give each set point its own trial id"
            )
    back = np.flatnonzero(same & (t[1:] < t[:-1]))
    if back.size:
        j = int(back[0])
        raise IdentificationError(
            f"{where}: in trial {int(trial[j])}, t goes back from {float(t[j]):g} s to "
            f"{float(t[j + 1]):g} s; expected each trial's rows in time order (two trials under "
            "one id, or rows sorted by another column?)"
        )


def _partial_log_warnings(path: str | pathlib.Path) -> list[str]:
    """A warning when ``path`` is the partial log of a ``softrigid collect`` run that did not
    finish (its record, written as the run started, has no ``duration_s``; or, without a record,
    it is named ``<stem>.partial-<hex>.csv``): whole rows, but not every trial of the protocol."""
    problem = _unreadable_record(path)
    if problem is not None:
        return [problem]
    record = _source_record(path)
    if record:
        unfinished = record.get("command") == "collect" and record.get("duration_s") is None
    else:
        unfinished = re.search(r"\.partial-[0-9a-f]{6}$", pathlib.Path(path).stem) is not None
    if unfinished:
        return [
            f"{path} is the partial log of a collect run that did not finish: its rows are whole "
            "but not every trial of the protocol ran; fit it knowingly, or collect again"
        ]
    return []


def identify(
    path: str | pathlib.Path,
    models: Sequence[str] | None = None,
    *,
    joint_stiffness: float | None = None,
    static_velocity: float = 0.01,
    link_lengths: tuple[float, float] = (0.08, 0.08),
    folds: int = 5,
    delta_max: float | None = None,
    out: str | pathlib.Path | None = None,
    force: bool = False,
    argv: Sequence[str] | None = None,
) -> tuple[dict[str, ModelFit], dict[str, Any]]:
    """Fit every model to the static samples of the trial log ``path``.

    ``delta_max`` (rad) restricts the fit to ``|q1 - q2| <= delta_max``. Returns ``({model: fit},
    summary)``; with ``out``, writes ``identify.json``, ``identify-summary.json``, ``identify.png``,
    a parameter file per model with a physical fit (``fitted-<model>.toml``, for
    ``gym.make(..., model=...)``) and the run record ``run.yml`` (``experiments.run_record``;
    ``argv`` is the command line it records, default ``sys.argv``). The record's ``env_id`` and
    ``env_kwargs`` are those of the run that wrote the trial log, from that log's own record
    (``<log>.run.yml``) when it has one; its own key ``inputs`` names the log and that record.

    Every option is checked, and ``out`` (a new or empty folder, or any with ``force``:
    ``experiments.checks.check_output_dir``), before the log is read; data that cannot determine
    any fit is an :class:`IdentificationError` and nothing is written (module docstring). Every
    model has its row in the result; ``summary["ranking"]`` lists the physical ones by ``R^2``,
    best first (empty when none is: the files are written, without parameter files, and the
    command exits 1), ``summary["not_physical"]`` the others with their problems. Warnings go to
    ``summary["warnings"]``, each fit's ``warnings``, and are issued as
    :class:`IdentificationWarning`.
    """
    started = datetime.now(timezone.utc)
    models = list(models or coupling_names()[:4])
    twice = sorted({m for m in models if models.count(m) > 1})
    if twice:
        # one row per model: a model named twice is a typo for another one, not a second fit
        raise IdentificationError(
            f"models: {', '.join(map(repr, twice))} given twice; give each coupling model once "
            f"(of: {', '.join(coupling_names())})"
        )
    for m in models:
        if m not in coupling_names():
            raise IdentificationError(
                f"model {m!r} is not a coupling model; choose from: {', '.join(coupling_names())}"
            )
    static_velocity = check_number(
        "static_velocity", static_velocity, low=0, high=MAX_STATIC_VELOCITY, low_open=True
    )
    # the fitted parameters go into a TestbedParams file: the same plausible ranges as its fields
    if joint_stiffness is not None:
        joint_stiffness = check_number(
            "joint_stiffness", joint_stiffness, low=0, high=BOUNDS["joint_stiffness"][1]
        )
    try:
        l1, l2 = link_lengths
    except (TypeError, ValueError):
        raise IdentificationError(
            f"link_lengths={link_lengths!r}: expected two lengths in m > 0"
        ) from None
    lo, hi = BOUNDS["link_length"]
    link_lengths = (
        check_number("link length 1", l1, low=lo, high=hi),
        check_number("link length 2", l2, low=lo, high=hi),
    )
    folds = check_number("folds", folds, low=2, integer=True)
    if delta_max is not None:
        delta_max = check_number("delta_max", delta_max, low=0, low_open=True)
    if out is not None:
        names = ["identify.json", "identify-summary.json", "identify.png", "run.yml"]
        out = check_output_dir(
            out, force=force, names=[*names, *(f"fitted-{m}.toml" for m in models)]
        )
    data = _read_log(path)
    _check_no_repeats(data)
    _check_trials(data)
    log_warnings = _partial_log_warnings(path)
    static = (np.abs(data.dq1) < static_velocity) & (np.abs(data.dq2) < static_velocity)
    in_range = (
        np.ones(len(data), bool) if delta_max is None else np.abs(data.q1 - data.q2) <= delta_max
    )
    use = static & in_range
    subset = data.select(use)
    data_cond, data_warnings = check_identifiable(subset, joint_stiffness)
    # every model is a row: one that is not physical (or cannot be fitted) is marked so, with
    # why, and the others are ranked; the comparison is the point
    fits = {
        m: fit_model(
            subset,
            m,
            joint_stiffness=joint_stiffness,
            link_lengths=link_lengths,
            folds=folds,
            check_data=False,
        )
        for m in models
    }
    ranking = [m for m in rank_fits(fits) if fits[m].physical]
    n_trials = int(len(np.unique(subset.trial)))
    summary = {
        "file": str(path),
        "samples": len(data),
        "static": int(static.sum()),
        "excluded_non_static": int((~static).sum()),
        "excluded_delta_range": int((static & ~in_range).sum()),
        "trials": n_trials,
        "held_samples": int((use & (data.held == 1)).sum()),
        "free_samples": int((use & (data.held == 0)).sum()),
        "delta_range": [
            float(np.min(data.q1[use] - data.q2[use])),
            float(np.max(data.q1[use] - data.q2[use])),
        ],
        "joint_stiffness": "fitted" if joint_stiffness is None else joint_stiffness,
        "condition_number": data_cond,
        "folds": min(folds, n_trials),
        "ranking": ranking,
        "not_physical": {m: list(fits[m].problems) for m in rank_fits(fits) if m not in ranking},
        "warnings": [*log_warnings, *data_warnings],
    }
    if not ranking:
        summary["warnings"].append(
            "no model gives physical parameters (see each model's problems), so no parameter file "
            "is written; add trials with link 2 free and held over the range, restrict the fit "
            "(--delta-max), or fix k_d1 with --joint-stiffness"
        )
    for text in [*summary["warnings"], *(w for f in fits.values() for w in f.warnings)]:
        warnings.warn(text, IdentificationWarning, stacklevel=2)
    if out is not None:
        call_args = {
            "trials": str(path),
            "models": models,
            "joint_stiffness": joint_stiffness,
            "static_velocity": static_velocity,
            "link_lengths": list(link_lengths),
            "folds": folds,
            "delta_max": delta_max,
            "out": str(out),
            "force": bool(force),
        }
        _write_outputs(out, path, subset, fits, summary, link_lengths, argv, started, call_args)
    return fits, summary


def _write_outputs(
    out: pathlib.Path,
    path: str | pathlib.Path,
    subset: TrialData,
    fits: dict[str, ModelFit],
    summary: dict[str, Any],
    link_lengths: tuple[float, float],
    argv: Sequence[str] | None,
    started: datetime,
    call_args: dict[str, Any],
) -> None:
    """The files of :func:`identify` in ``out``, each whole or not at all, ``run.yml`` last; a
    failed write (a full disk) is an ``OutputWriteError`` naming what is complete and what is
    not (``experiments.output_folder``)."""
    from .output_folder import OutputFolder

    ranking = summary["ranking"]
    files = {m: f"fitted-{m}.toml" for m in ranking}
    doc = {
        m: json_safe(fits[m].as_dict())
        | {"rank": ranking.index(m) + 1 if m in ranking else None, "parameter_file": files.get(m)}
        for m in rank_fits(fits)
    }
    expected = ["identify.json", "identify-summary.json", *files.values(), "identify.png"]
    with OutputFolder(out, "identify", [*expected, "run.yml"]) as folder:
        for m in fits:
            if m not in files:  # an earlier run's (--force) would contradict identify.json
                (out / f"fitted-{m}.toml").unlink(missing_ok=True)
        folder.text("identify.json", json.dumps(doc, indent=2) + "\n")
        folder.text("identify-summary.json", json.dumps(json_safe(summary), indent=2) + "\n")
        for m, name in files.items():
            folder.whole(name, lambda m=m, name=name: write_model_file(fits[m], out / name))
        folder.file("identify.png", lambda tmp: plot_fits(subset, fits, tmp, link_lengths))
        source = _source_record(path)
        folder.record(
            lambda: write_run_record(
                out,
                "identify",
                argv=argv,
                env_id=source.get("env_id"),
                env_kwargs=source.get("env_kwargs"),
                gains=None,
                seed=CV_SEED,
                seeds=[],
                args=call_args,
                inputs={"trials": str(path), "trials_record": source.get("_path")},
                outputs=[out / name for name in expected],
                started=started,
            )
        )


def _unreadable_record(path: str | pathlib.Path) -> str | None:
    """A warning when a run record lies beside the trial log ``path`` but cannot be read (bad
    YAML, not a record, a newer format): it was skipped without a word, so neither whether the
    collect run finished nor the log's provenance was known."""
    where = record_path(path)
    if not where.exists():
        return None
    try:
        read_run_record(path)
    except (OSError, ValueError) as err:  # RunRecordError is a ValueError
        why = " ".join(str(err).split())  # a YAML error's lines, on one
        return (
            f"the run record beside {path} cannot be read ({why}); fitted without it: whether "
            f"the collect run finished is not known and identify's run.yml does not name it; "
            f"fix or remove {where}"
        )
    return None


def _source_record(path: str | pathlib.Path) -> dict[str, Any]:
    """The run record beside the trial log ``path`` (``softrigid collect`` writes one), with its
    own location under ``_path``; empty when there is none or it cannot be read."""
    try:
        record = read_run_record(path)
    except (OSError, ValueError):  # none, or not a run record (RunRecordError is a ValueError)
        return {}
    return record | {"_path": str(record_path(path))}


def write_model_file(
    fit: ModelFit, path: pathlib.Path, k_d2_default: float | None = None
) -> pathlib.Path:
    """A ``TestbedParams`` override file: ``gym.make(id, coupling=<model>, model=path)``.

    Writes the fitted values as they are, never clipped: a fit with ``problems`` (a negative
    spring) or a non-positive or non-finite ``coupling_stiffness`` is an
    :class:`IdentificationError`. A ``k_d2`` the data did not give (no free samples) is
    ``k_d2_default`` (default: ``TestbedParams``' own), and the file says so."""
    if fit.problems:
        raise IdentificationError(
            f"{path}: the {fit.model} fit is not physical ({' and '.join(fit.problems)})"
        )
    if not (math.isfinite(fit.coupling_stiffness) and fit.coupling_stiffness > 0):
        raise IdentificationError(
            f"{path}: coupling_stiffness = {fit.coupling_stiffness!r}: expected N m/rad > 0"
        )
    if not (math.isfinite(fit.k_d1) and fit.k_d1 >= 0):
        raise IdentificationError(f"{path}: k_d1 = {fit.k_d1!r}: expected N m/rad >= 0")
    lines = [
        f"# softrigid identify: fitted {fit.model} coupling (R^2 = {fit.r2:.4f}, N = {fit.n})",
        f'# use: gym.make("softrigid/Testbed-v0", coupling="{fit.model}", model="{path.name}")',
    ]
    if fit.k_d2 is None:
        if k_d2_default is None:
            from softrigid.envs import TestbedParams

            k_d2_default = float(TestbedParams().joint_stiffness[1])
        k_d2 = float(k_d2_default)
        lines.append(
            f"# k_d2 was not identified (no static sample with link 2 free): {k_d2!r} is the default"
        )
    elif math.isfinite(fit.k_d2) and fit.k_d2 >= 0:
        k_d2 = fit.k_d2
    else:
        raise IdentificationError(f"{path}: k_d2 = {fit.k_d2!r}: expected N m/rad >= 0")
    lines += [
        f"coupling_stiffness = {float(fit.coupling_stiffness)!r}",
        f"joint_stiffness = [{float(fit.k_d1)!r}, {float(k_d2)!r}]",
    ]
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def plot_fits(
    data: TrialData,
    fits: dict[str, ModelFit],
    path: pathlib.Path,
    link_lengths: tuple[float, float],
) -> None:
    """Measured against predicted coupling torque over delta, one panel per model (paper Fig. 5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    delta = data.q1 - data.q2
    grid = np.linspace(delta.min(), delta.max(), 300)
    fig, axes = plt.subplots(
        1, len(fits), figsize=(3.4 * len(fits), 3.2), sharey=True, squeeze=False
    )
    for ax, (name, fit) in zip(axes[0], fits.items()):
        law = make_coupling(name, *link_lengths)
        measured = data.tau - (fit.k_d1 if fit.fitted else 0.0) * data.q1
        held = data.held == 1
        ax.scatter(delta[held], measured[held], s=6, color="#e07a5f", alpha=0.6, label="held")
        ax.scatter(delta[~held], measured[~held], s=6, color="#3d405b", alpha=0.6, label="free")
        if fit.fitted:
            ax.plot(grid, fit.k * law.dphi(grid), color="#81b29a", lw=2, label="model")
            mark = "" if fit.physical else " (not physical)"
            ax.set_title(f"{name}{mark}\n$R^2$ = {fit.r2:.3f}", fontsize=10)
        else:
            ax.set_title(f"{name}\nnot fitted", fontsize=10)
        ax.set_xlabel(r"$\delta = q_1 - q_2$ (rad)")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel(r"coupling torque $\tau - k_{d1} q_1$ (N m)")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def format_fits(fits: dict[str, ModelFit], summary: dict[str, Any]) -> str:
    """The table ``softrigid identify`` prints: the sample counts, one row per model in the order
    of :func:`rank_fits` (the physical ones by R^2, then those marked not physical)."""
    lines = [
        f"{summary['file']}: {summary['samples']} samples, {summary['static']} static "
        f"({summary['excluded_non_static']} excluded as non-static"
        + (
            f", {summary['excluded_delta_range']} outside the delta range"
            if summary["excluded_delta_range"]
            else ""
        )
        + f"), {summary['trials']} trials ({summary['held_samples']} held, {summary['free_samples']} free samples)",
        "",
        f"{'model':12s} {'k':>11s} {'k_se':>10s} {'coupling_stiffness':>19s} {'r2':>8s} {'r2_cv':>8s} {'rmse':>10s} {'k_d1':>9s} {'cond':>7s}",
    ]
    for name in rank_fits(fits):
        f = fits[name]
        if not f.fitted:
            cond = f"{f.condition_number:7.3g}" if math.isfinite(f.condition_number) else ""
            lines.append(f"{name:12s} {'not fitted (see the warnings)':>79s} {cond:>7s} -")
            continue
        r2_cv = f"{f.r2_cv:8.4f}" if math.isfinite(f.r2_cv) else f"{'-':>8s}"
        mark = "" if f.physical else " *"
        lines.append(
            f"{name:12s} {f.k:11.5g} {f.k_se:10.3g} {f.coupling_stiffness:19.5g} {f.r2:8.4f} {r2_cv} {f.rmse:10.3g} {f.k_d1:9.4g} {f.condition_number:7.3g}{mark}"
        )
    lines.append("")
    lines.append(
        "(k: the model's own stiffness in U = k phi; coupling_stiffness = k phi''(0) in N m/rad; "
        "rmse in N m; cond: condition number of the design, unit-length columns)"
    )
    if any(f.fitted and not f.physical for f in fits.values()):
        lines.append("(*: not physical, no parameter file: see the warnings)")
    if any(not f.fitted for f in fits.values()):
        lines.append("(-: these samples cannot fit the model, no parameter file: see the warnings)")
    if not any(f.physical for f in fits.values()):
        lines.append("no model gives physical parameters: no parameter file was written")
    return "\n".join(lines)

"""The sweep on Ray: a cluster's address tried before Ray is (:func:`check_address`), the
resources each trial asks for (:func:`trial_resources`), checked against the cluster, and
:func:`run_sweep` (a local instance or a cluster by address, the trials as Ray tasks, results
written as each finishes, Ctrl-C and ``--resume``). Ray is imported here
only, and only when a sweep runs. Why tasks and not Ray Tune, resources, attempts:
``docs/sweeps.md``."""

from __future__ import annotations

import functools
import json
import os
import pathlib
import socket
import sys
import time
import warnings
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from typing import Any

import yaml

from ..checks import UsageError, check_number, check_output_dir
from ..run_record import json_safe
from ..strict_yaml import load_unique
from .plots import plot_sweep
from .results import _record, _write_csv, _write_result, read_results, repair_results
from .spec import SweepError, _describe, expand_trials, load_sweep, recheck_sweep
from .trial import _DELAY_ENV, _PID_DIR_ENV, _trial_cpus, run_trial


def trial_resources(kind: str, job: Mapping[str, Any], gpus_available: float) -> dict[str, Any]:
    """What the trial of ``job`` asks Ray for on a cluster with ``gpus_available`` GPUs:
    ``{"num_cpus"}`` (:func:`_trial_cpus`), and ``"num_gpus": 1`` for training with ``device:
    cuda``, or ``auto`` when the cluster has a GPU. A :class:`SweepError` for ``cuda`` on a
    cluster without one."""
    res: dict[str, Any] = {"num_cpus": _trial_cpus(kind, job)}
    if kind == "evaluate":
        return res
    if job["device"] == "cuda":
        if gpus_available < 1:
            raise SweepError(
                f"job.train.device=cuda, but the Ray cluster has {gpus_available:g} GPUs; use "
                "device: cpu (or auto: a GPU when there is one), or run on a cluster with a GPU "
                "(--address)"
            )
        res["num_gpus"] = 1
    elif job["device"] == "auto" and gpus_available >= 1:
        res["num_gpus"] = 1
    return res


def _plan_resources(
    sweep: Mapping[str, Any], todo: Sequence[Mapping[str, Any]], ray: Any, local: bool
) -> dict[str, dict[str, Any]]:
    """Each trial's Ray options (:func:`trial_resources`), checked against the cluster before
    anything runs. A training trial whose CPUs differ from the workers' numba thread count gets
    its own ``NUMBA_NUM_THREADS`` (a task-level ``runtime_env``, merged with the sweep's)."""
    total = ray.cluster_resources()
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    biggest = max((n["Resources"].get("CPU", 0) for n in nodes), default=total.get("CPU", 0))
    job_env = (ray.get_runtime_context().runtime_env or {}).get("env_vars") or {}
    numba_threads = job_env.get("NUMBA_NUM_THREADS")  # None: the workers' own default
    plan = {}
    for trial in todo:
        where = f"trial {trial['id']} ({_describe(trial)})"
        try:
            res = trial_resources(sweep["kind"], trial["job"], total.get("GPU", 0))
        except SweepError as err:
            raise SweepError(f"{where}: {err}") from None
        if res["num_cpus"] > biggest:
            text = (
                f"{where}: job.train.torch_threads={res['num_cpus']} asks Ray for "
                f"{res['num_cpus']} CPUs a trial, but the largest node of the cluster has "
                f"{biggest:g}"
            )
            if local:  # a local instance does not grow: the trial would wait forever
                raise SweepError(f"{text}; lower torch_threads or raise --num-cpus")
            warnings.warn(f"{text}: it waits until a node that big joins", stacklevel=2)
        if sweep["kind"] == "train" and str(res["num_cpus"]) != numba_threads:
            res["runtime_env"] = {"env_vars": {"NUMBA_NUM_THREADS": str(res["num_cpus"])}}
        plan[trial["id"]] = res
    return plan


CONNECT_TIMEOUT_S = 5.0  # a head on a LAN answers in milliseconds; a dropped SYN waits this


def check_address(address: str, timeout: float = CONNECT_TIMEOUT_S) -> str:
    """``HOST:PORT`` of the Ray head that ``address`` names (``auto``: the cluster ``ray start``
    recorded on this machine, or ``RAY_ADDRESS``; ``ray://HOST:PORT``: Ray Client), once
    something accepts a TCP connection there within ``timeout`` seconds; a
    :class:`~..checks.UsageError` saying what was wrong otherwise. Without it ``ray.init``
    retries an address where nothing listens for minutes with only warnings."""
    option = f"--address {address}"
    target = address
    if address == "auto":
        try:
            from ray._private.services import canonicalize_bootstrap_address

            target = canonicalize_bootstrap_address("auto")
        except ImportError:
            return address  # ray.init says what is missing
        except (ConnectionError, ValueError) as err:
            raise UsageError(
                f"{option}: no Ray cluster found on this machine ({' '.join(str(err).split())}); "
                "start one with `ray start --head`, give its HOST:PORT, or leave out --address "
                "to run on a local Ray instance"
            ) from None
        if target is None:
            return address
    host, sep, port_text = target.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise UsageError(
            f"{option}: expected auto or HOST:PORT (a port 1-65535), e.g. 10.0.0.5:6379"
        )
    port = int(port_text)
    try:
        with socket.create_connection((host.strip("[]"), port), timeout=timeout) as conn:
            answer = _http2_answer(conn)
    except socket.gaierror as err:
        raise UsageError(f"{option}: the host {host!r} is not known ({err.strerror})") from None
    except OSError as err:
        if isinstance(err, TimeoutError):
            reason = f"no answer within {timeout:g} s"
        else:
            reason = err.strerror or str(err)
        raise UsageError(
            f"{option}: no Ray head at {host}:{port} ({reason}); start one "
            f"there with `ray start --head --port={port}`, or leave out --address to run on a "
            "local Ray instance"
        ) from None
    if not answer:
        raise UsageError(
            f"{option}: {host}:{port} accepts a connection but does not answer as a Ray head (a "
            f"gRPC server) within {timeout:g} s; give the port the head was started with "
            "(`ray start --head --port=PORT`, 6379 by default)"
        )
    return f"{host}:{port}"


# HTTP/2's client preface and an empty SETTINGS frame: a gRPC server (Ray's GCS, Ray Client)
# answers with its own SETTINGS frame (frame type 4); anything else does not
_HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])


def _http2_answer(conn: socket.socket) -> bool:
    """Whether the server on ``conn`` answers HTTP/2's preface as a gRPC server does (within the
    socket's timeout): the first frame it sends is a SETTINGS frame."""
    try:
        conn.sendall(_HTTP2_PREFACE)
        head = b""
        while len(head) < 9:
            chunk = conn.recv(9 - len(head))
            if not chunk:
                return False
            head += chunk
    except OSError:  # a timeout, a reset: no answer
        return False
    return head[3] == 4


def _recorded_sweep(folder: pathlib.Path) -> dict[str, Any]:
    """The sweep recorded in ``folder/sweep.yml``, checked as a new sweep file is
    (:func:`~.spec.recheck_sweep`); a :class:`~.spec.SweepError` naming the file otherwise."""
    path = folder / "sweep.yml"
    where = f"--resume {folder}: {path.name}"
    try:
        state = load_unique(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise SweepError(
            f"{where} is not a text file (byte {err.start}); expected the sweep.yml softrigid "
            "sweep writes"
        ) from None
    except yaml.YAMLError as err:
        raise SweepError(f"{where} is not valid YAML: {' '.join(str(err).split())}") from None
    if not isinstance(state, dict) or "sweep" not in state:
        raise SweepError(
            f"{where}: expected the record softrigid sweep writes (a mapping with a 'sweep' key), "
            f"got {type(state).__name__}"
        )
    return recheck_sweep(state["sweep"], where=f"{where}: sweep")


#: ``--num-cpus``: at most this many times the machine's cores (a local Ray instance starts a
#: worker process per CPU it runs trials on: 1e6 started one per trial, on 2 cores)
MAX_CPUS_PER_CORE = 4


def check_num_cpus(num_cpus: Any, cores: int | None = None) -> int:
    """``num_cpus`` (the local Ray instance's CPUs) if it is an integer 1 to
    :data:`MAX_CPUS_PER_CORE` x ``cores`` (default: this machine's); a warning on stderr above
    ``cores`` (the trials then share the cores, each slower); a
    :class:`~..checks.UsageError` otherwise."""
    cores = cores or os.cpu_count() or 1
    high = MAX_CPUS_PER_CORE * cores
    try:
        value = check_number("--num-cpus", num_cpus, low=1, high=high, integer=True)
    except UsageError as err:
        raise UsageError(
            f"{err} ({MAX_CPUS_PER_CORE} x this machine's {cores} cores: a local Ray instance "
            "starts a worker process for each CPU it runs trials on)"
        ) from None
    if value > cores:
        print(
            f"softrigid sweep: --num-cpus {value} is more than this machine's {cores} cores: "
            f"up to {value} trials run at once and share them (each runs slower)",
            file=sys.stderr,
            flush=True,
        )
    return value


def run_sweep(
    sweep_file: str | os.PathLike[str] | None = None,
    *,
    out: str | os.PathLike[str] | None = None,
    resume: str | os.PathLike[str] | None = None,
    address: str | None = None,
    num_cpus: int | None = None,
    force: bool = False,
    argv: Sequence[str] | None = None,
    quiet: bool = False,
) -> pathlib.Path:
    """Run a sweep (module docstring); returns its folder. ``address``: a Ray cluster
    (``auto``, ``HOST:PORT``); none: a local Ray instance on ``num_cpus`` (default all) cores,
    started and stopped here (an instance this process already holds is used as it is).
    ``resume``: a sweep folder to continue. Ctrl-C: the finished trials stay, the running ones
    are cancelled, ``sweep.yml`` says ``interrupted``, and ``KeyboardInterrupt`` is raised again."""
    started = datetime.now(timezone.utc)
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, flush=True))
    if resume is not None:
        folder = pathlib.Path(resume)
        if not (folder / "sweep.yml").is_file():
            raise UsageError(f"--resume {folder}: no sweep.yml there; expected a sweep folder")
        recorded = _recorded_sweep(folder)
        if sweep_file is not None:
            given = load_sweep(sweep_file)
            if json.dumps(json_safe(given), sort_keys=True) != json.dumps(
                json_safe(recorded), sort_keys=True
            ):
                raise UsageError(
                    f"--resume {folder}: {sweep_file} differs from the sweep recorded there "
                    "(sweep.yml); resume without the file, or start a new sweep"
                )
        sweep = recorded
        out_dir = folder
    else:
        if sweep_file is None:
            raise UsageError("give a sweep file, or --resume DIR")
        sweep = load_sweep(sweep_file)
        if out is None:
            out_dir = check_output_dir(
                pathlib.Path("runs") / f"sweep-{sweep['name']}", numbered=True, force=force
            )
        else:
            out_dir = check_output_dir(out, force=force)
    if num_cpus is not None:
        check_num_cpus(num_cpus)
    trials = expand_trials(sweep)
    if address is not None:
        check_address(address)  # seconds, not Ray's minutes of retries, when nothing answers
    # before a line is appended to a torn one; records of other trials dropped
    for text in repair_results(out_dir, [t["id"] for t in trials]):
        print(f"sweep {sweep['name']}: {text}", file=sys.stderr, flush=True)
    done = {k: v for k, v in read_results(out_dir).items() if v["status"] == "ok"}
    todo = [t for t in trials if t["id"] not in done]
    if resume is not None:
        say(f"sweep {sweep['name']}: resuming {out_dir}: {len(done)} done, {len(todo)} to run")
        # rows of failed trials are dropped: they run again
        all_rows = read_results(out_dir)
        done = {k: v for k, v in all_rows.items() if v["status"] == "ok"}
    try:
        import ray
    except ImportError:
        raise UsageError(
            "softrigid sweep needs Ray: pip install 'softrigid[cluster]' (ray[default])"
        ) from None
    ours = False
    t_init = time.perf_counter()
    if not ray.is_initialized():
        env_vars = {k: os.environ[k] for k in (_PID_DIR_ENV, _DELAY_ENV) if k in os.environ}
        # one numba thread per worker: a trial asks Ray for one CPU, and numba's threaded kernels
        # in every worker at once would fight over the cores (measured: 3x slower trials)
        env_vars.setdefault("NUMBA_NUM_THREADS", os.environ.get("NUMBA_NUM_THREADS", "1"))
        kwargs: dict[str, Any] = {"log_to_driver": False, "configure_logging": False}
        kwargs["runtime_env"] = {"env_vars": env_vars}
        if address is None:
            # "local": a new instance even when RAY_ADDRESS is set or a `ray start` cluster runs
            # on this machine (ray.init() would join it, and refuse num_cpus)
            kwargs |= {"address": "local", "include_dashboard": False}
            kwargs["num_cpus"] = num_cpus or os.cpu_count() or 1
        else:
            kwargs["address"] = address
        try:
            ray.init(**kwargs)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise UsageError(
                f"--address {address}: cannot join the Ray cluster: {' '.join(str(err).split())}"
            ) from None
        ours = True
    init_s = time.perf_counter() - t_init
    info = {
        "address": address or "local",
        "init_s": round(init_s, 3),
        "cluster_cpus": ray.cluster_resources().get("CPU", 0),
        "cluster_gpus": ray.cluster_resources().get("GPU", 0),
        "ray_version": ray.__version__,
    }
    try:  # before the folder is made: a trial the cluster cannot run stops the sweep here
        plan = _plan_resources(sweep, todo, ray, local=address is None)
    except SweepError:
        if ours:
            ray.shutdown()
        raise
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "trials").mkdir(exist_ok=True)
    status = "running"
    # sweep.yml, written now and again at the end (done and info are filled in between)
    record = functools.partial(
        _record,
        out_dir,
        sweep,
        trials,
        done,
        argv=argv,
        started=started,
        address=address,
        extra=info,
    )
    record(status=status)
    say(
        f"sweep {sweep['name']}: {len(todo)} of {len(trials)} trials on Ray "
        f"({info['address']}, {info['cluster_cpus']:g} CPUs) -> {out_dir}"
    )
    try:
        task = ray.remote(max_retries=sweep["retries"], retry_exceptions=False)(run_trial)
        pending = {
            task.options(**plan[t["id"]]).remote(sweep["kind"], t, sweep["name"], True): t
            for t in todo
        }
        t0 = time.perf_counter()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in ready:
                trial = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayError as err:
                    text = " ".join(f"{type(err).__name__}: {err}".split())[:2000]
                    # a worker that died on every attempt: Ray gave up after its retries;
                    # another error (a runtime env that failed to set up, ...): not known
                    crashed = isinstance(err, ray.exceptions.WorkerCrashedError)
                    result = {
                        "id": trial["id"],
                        "status": "failed",
                        "metrics": {},
                        "error": text,
                        "attempts": sweep["retries"] + 1 if crashed else None,
                        "wall_time_s": time.perf_counter() - t0,
                    }
                line = _write_result(out_dir, result)
                done[trial["id"]] = line
                _write_csv(out_dir, sweep, trials, done)
                say(
                    f"  {trial['id']} {_describe(trial)}: {line['status']} "
                    f"({line['wall_time_s']:.1f} s){' ' + line['error'] if line['error'] else ''}"
                )
        info["trials_s"] = round(time.perf_counter() - t0, 3)
        status = "finished"
    except KeyboardInterrupt:
        status = "interrupted"
        # the running trials end with the job: ray.shutdown() below disconnects the driver and
        # Ray kills the job's workers (ray.cancel(force=True) races a finishing task there)
        raise
    finally:
        _write_csv(out_dir, sweep, trials, done)
        plots: list[pathlib.Path] = []
        if status == "finished" and sweep.get("plots", True):
            try:
                plots = plot_sweep(out_dir, sweep)
            except Exception as err:  # noqa: BLE001 - a plot must not lose the results
                say(f"sweep {sweep['name']}: no plots: {err}")
        if status != "finished" and status != "interrupted":
            status = "failed"
        outputs = [out_dir / "results.csv", out_dir / "results.jsonl", *plots]
        record(status=status, outputs=outputs)
        if ours:
            ray.shutdown()
        if status == "interrupted":
            say(f"sweep {sweep['name']}: interrupted; continue with --resume {out_dir}")
    return out_dir

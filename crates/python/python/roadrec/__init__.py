"""roadrec: road profile recovery from vertical body and wheel accelerations.

Every command of the ``roadrec`` command line is a function of the same name (``road
generate`` is ``roadrec.road.generate``, ``gains-check`` is ``roadrec.gains_check``), its
options keyword arguments with underscores (``--h-per-s 8.998e6,1.075e6`` is
``h_per_s=[8.998e6, 1.075e6]``; a flag is ``True``). Files are passed as dicts of numpy arrays
keyed by column name (``{"time_s": t, "body_acc_mps2": a, ...}``) or as paths; results are
dicts: the command's ``--json`` keys plus, for commands that write a table, its columns as
numpy arrays, and the data behind every plot a command draws (``gains_check(...)["trace"]``,
``tune(...)["history"]``, ``study()["tables"]`` by file name and ``study()["plots"]``, the
series of each figure no table holds), so a figure can be redrawn with matplotlib. The command runs in this process (the GIL released), through exactly the code
the command line runs, so results equal the CLI's to the bit.

Bad input raises ``ValueError`` with the command line's message; a failed computation raises
``RuntimeError``. ``help(roadrec.simulate)`` shows the command's full option list.

>>> import roadrec
>>> road = roadrec.road.generate(road_class="C", length_m=50, seed=1)
>>> accel = roadrec.simulate(road, model="quarter-car")
>>> rec = roadrec.recover(accel, model="quarter-car", truth=road)
>>> rec["max_error_m"] < 1e-4
True
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Union

import numpy as np

from . import _roadrec

__all__ = [
    "road",
    "filter",
    "simulate",
    "recover",
    "cosim",
    "modal",
    "poles",
    "bode",
    "equivalent",
    "fit_eigen",
    "equilibrium",
    "kinematics",
    "tune",
    "gains_check",
    "identify",
    "study",
    "sweep",
    "run",
    "problem",
    "Problem",
]

Table = Dict[str, np.ndarray]
FileLike = Union[str, os.PathLike, Mapping[str, Any]]


def run(*words: str) -> Dict[str, Any]:
    """Runs ``roadrec WORDS... --json`` in this process and returns its JSON as a dict."""
    return _call(list(words), {}, {}, {})


def _provide(table: Mapping[str, Any], path: str) -> None:
    """The table's columns (its numpy arrays; failing those, its lists), provided in memory under
    ``path`` for the next command: it reads exactly these numbers, as it would a CSV file there
    holding them. Other entries (a result's --json keys) are left out, so a result can be passed
    on as it is."""
    names = [n for n, v in table.items() if isinstance(v, np.ndarray) and v.ndim == 1]
    if not names:
        names = [n for n, v in table.items() if isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v)]
    if not names:
        raise ValueError("a table needs at least one column: a dict of numpy arrays by column name, e.g. {'time_s': t, 'elevation_m': z}")
    arrays = [np.ascontiguousarray(np.asarray(table[n], dtype="<f8")).ravel() for n in names]
    rows = len(arrays[0])
    for name, array in zip(names, arrays):
        if len(array) != rows:
            raise ValueError(f"column {name!r} has {len(array)} values, {names[0]!r} has {rows}: give columns of equal length")
    _roadrec.provide(path, names, b"".join(a.tobytes() for a in arrays), rows)


def _read(path: str) -> Table:
    names, columns = _roadrec.read_csv(str(path))
    return {name: np.frombuffer(column, dtype="<f8").copy() for name, column in zip(names, columns)}


def _value(value: Any) -> str:
    if isinstance(value, (list, tuple, np.ndarray)):
        return ",".join(_value(v) for v in np.asarray(value, dtype=object).ravel())
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


def _arguments(words: List[str], options: Mapping[str, Any], inputs: Mapping[str, str], outputs: Mapping[str, str], tmp: str) -> tuple:
    """The command line of ``words`` with ``options``, and what to read back after it ran.
    ``inputs``: option -> how it is passed (``"--flag"`` or ``""`` for positional); a dict value
    is provided in memory under a path in ``tmp``. ``outputs``: option -> how its file comes
    back: ``"file"`` (the command's table: its columns join the result), ``"dir"`` (every table
    in it joins the result), ``"tables"`` (a directory of many tables: ``result["tables"]`` by
    file name), ``"table"`` (the data behind a plot: ``result[option without _out]``), each
    written to ``tmp`` unless given; ``"given"``: as ``"table"``, only when the caller names a
    file (an option only some modes take)."""
    args = list(words)
    read_back: List[tuple] = []
    for key, value in options.items():
        if value is None or value is False:
            continue
        flag = inputs.get(key, "--" + key.replace("_", "-"))
        if key in inputs and isinstance(value, Mapping):
            path = os.path.join(tmp, f"{key}.csv")
            _provide(value, path)
            value = path
        elif isinstance(value, os.PathLike):
            value = os.fspath(value)
        if key in outputs:
            read_back.append((outputs[key], str(value), key))
            if outputs[key] in ("file", "table", "given"):
                # the file is written, and its table kept in memory as well
                _roadrec.capture(str(value), False)
        if value is True:
            args.append(flag)
        elif flag == "":
            args.append(_value(value))
        else:
            args.append(f"{flag}={_value(value)}")
    temporary = []
    for key, kind in outputs.items():
        if options.get(key) is None and kind != "given":
            path = os.path.join(tmp, key if kind in ("dir", "tables") else f"{key}.csv")
            args.append(f"--{key.replace('_', '-')}={path}")
            read_back.append((kind, path, key))
            temporary.append(key)
            if kind in ("file", "table"):
                # nobody asked for the file: the table is kept in memory only
                _roadrec.capture(path, True)
    return args, read_back, temporary


def _call(words: List[str], options: Mapping[str, Any], inputs: Mapping[str, str], outputs: Mapping[str, str]) -> Dict[str, Any]:
    """Runs a command (see ``_arguments``) and returns its --json keys and the tables it wrote."""
    with tempfile.TemporaryDirectory(prefix="roadrec-") as tmp:
        try:
            return _run(words, options, inputs, outputs, tmp)
        finally:
            _roadrec.release_captures()


def _table(path: str) -> Optional[Table]:
    """The table the command wrote to ``path``: kept in memory when it was captured, else read
    from the file (a table written on another thread is not captured), else ``None``."""
    captured = _roadrec.take_captured(path)
    if captured is not None:
        names, columns = captured
        return {name: np.frombuffer(column, dtype="<f8").copy() for name, column in zip(names, columns)}
    return _read(path) if os.path.isfile(path) else None


def _run(words: List[str], options: Mapping[str, Any], inputs: Mapping[str, str], outputs: Mapping[str, str], tmp: str) -> Dict[str, Any]:
    """Runs the command line of ``words`` and ``options`` (``_arguments``); returns its --json
    keys and the tables it wrote."""
    args, read_back, temporary = _arguments(words, options, inputs, outputs, tmp)
    args.append("--json")
    code, stdout, message = _roadrec.run(args)
    if code == 2:
        raise ValueError(message)
    if code != 0:
        raise RuntimeError(message)
    result: Dict[str, Any] = json.loads(stdout) if stdout.strip() else {}
    for key in temporary:
        # a temporary file the caller never named and that is gone on return
        result.pop(key, None)
    for kind, path, key in read_back:
        table = _table(path) if kind in ("file", "table", "given") else None
        if kind == "file" and table is not None:
            result.update(table)
        elif kind in ("table", "given") and table is not None:
            result[key[: -len("_out")] if key.endswith("_out") else key] = table
        elif kind in ("dir", "tables") and os.path.isdir(path):
            tables = {}
            for name in sorted(os.listdir(path)):
                if name.endswith(".csv") and not name.endswith(".incomplete.csv"):
                    tables[name[: -len(".csv")]] = _read(os.path.join(path, name))
            if kind == "dir":
                for table in tables.values():
                    result.update(table)
            else:
                result["tables"] = tables
                # what the figures without a table draw (FILE.json beside FILE.png)
                result["plots"] = {
                    name[: -len(".json")]: json.loads(Path(path, name).read_text())
                    for name in sorted(os.listdir(path))
                    if name.endswith(".json") and os.path.isfile(os.path.join(path, name[: -len(".json")] + ".png"))
                }
    return result


from .problem import Problem, problem  # noqa: E402 (it uses _arguments above)


def _help(words: Sequence[str]) -> str:
    code, text, message = _roadrec.run(list(words) + ["--help"])
    return text if code == 0 else message


def _command(name: str, words: List[str], first: Optional[str] = None, inputs: Optional[Mapping[str, str]] = None, outputs: Optional[Mapping[str, str]] = None):
    """A command as a function. ``first``: the option its first positional argument fills (a
    file); ``inputs``: file options and how the command line takes them (``"--road"``, or ``""``
    for a positional argument); ``outputs``: written files and how they come back (``_arguments``)."""
    inputs = dict(inputs or {})
    outputs = dict(outputs or {})

    if first is None:

        def function(**options: Any) -> Dict[str, Any]:
            if "road_class" in options:
                # ``class`` is a Python keyword
                options["class"] = options.pop("road_class")
            return _call(words, options, inputs, outputs)

    else:

        def function(data: FileLike, **options: Any) -> Dict[str, Any]:  # type: ignore[misc]
            return _call(words, {first: data, **options}, inputs, outputs)

    function.__name__ = name
    function.__qualname__ = name
    function.__doc__ = (
        f"``roadrec {' '.join(words)}`` as a function: options as keyword arguments with underscores"
        + (f"; the first argument is the {first} (a dict of numpy arrays by column name, or a path)" if first else "")
        + ". Returns the --json keys plus the columns of any table written, as numpy arrays.\n\n"
        + _help(words)
    )
    return function


simulate = _command("simulate", ["simulate"], "road", inputs={"road": "--road"}, outputs={"out": "file"})
recover = _command("recover", ["recover"], "accel", inputs={"accel": "--accel", "truth": "--truth"}, outputs={"out": "file"})
cosim = _command("cosim", ["cosim"], "road", inputs={"road": "--road"}, outputs={"out": "dir"})
modal = _command("modal", ["modal"])
poles = _command("poles", ["poles"])
bode = _command("bode", ["bode"])
equivalent = _command("equivalent", ["equivalent"])
fit_eigen = _command("fit_eigen", ["fit-eigen"])
equilibrium = _command("equilibrium", ["equilibrium"])
kinematics = _command("kinematics", ["kinematics"])
tune = _command("tune", ["tune"], inputs={"road": "--road"}, outputs={"history_out": "table", "tradeoff_out": "given"})
gains_check = _command("gains_check", ["gains-check"], outputs={"trace_out": "table"})
identify = _command("identify", ["identify"], "accel", inputs={"accel": "--accel", "road": "--road"}, outputs={"out": "file"})
study = _command("study", ["study"], outputs={"out": "tables"})

road = SimpleNamespace(
    generate=_command("generate", ["road", "generate"], outputs={"out": "file"}),
    classify=_command("classify", ["road", "classify"], "road", inputs={"road": ""}),
    iri=_command("iri", ["road", "iri"], "road", inputs={"road": ""}),
    import_=_command("import_", ["road", "import"], "file", inputs={"file": ""}, outputs={"out": "file"}),
)
road.__doc__ = "Road profiles: generate, classify, iri, import_ (``roadrec road ...``; ``road_class=`` is ``--class``)."
setattr(road, "import", road.import_)

filter = SimpleNamespace(design=_command("design", ["filter", "design"]))  # noqa: A001 (the CLI's name)
filter.__doc__ = "Filter design (``roadrec filter design``)."


def _run_case(case: str, manifest_id: str) -> str:
    """One sweep case (JSON text) on whichever process runs it (a Dask worker)."""
    from roadrec import _roadrec as native

    return native.run_case(case, manifest_id)


def _same_case(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def sweep(manifest: Union[Mapping[str, Any], str, os.PathLike], client: Any = None, out: Optional[Union[str, os.PathLike]] = None, threads: int = 0) -> List[Dict[str, Any]]:
    """Runs a sweep manifest (a dict, or the path of its JSON file) case by case and returns the
    result lines in the manifest's case order (``roadrec sweep``; see ``docs/sweep.md``).

    Without ``client`` the cases run on the local cores (``roadrec sweep``, rayon). With a
    ``dask.distributed.Client`` each case is one Dask task, so the same call runs on a
    LocalCluster, on Slurm or PBS through dask-jobqueue, or on Kubernetes; each result records
    the ``host`` and ``pid`` that ran it. With ``out`` the lines are appended to that JSONL file
    and a rerun skips the cases already there (a file written for another manifest is refused).
    """
    if isinstance(manifest, (str, os.PathLike)) and not str(manifest).lstrip().startswith("{"):
        text = Path(manifest).read_text()
    elif isinstance(manifest, str):
        text = manifest
    else:
        text = json.dumps(manifest)
    cases, manifest_id = _roadrec.sweep_cases(text)
    parsed = [json.loads(c) for c in cases]
    if client is None:
        with tempfile.TemporaryDirectory(prefix="roadrec-sweep-") as tmp:
            manifest_path = os.path.join(tmp, "manifest.json")
            Path(manifest_path).write_text(text)
            results_path = os.fspath(out) if out is not None else os.path.join(tmp, "results.jsonl")
            _call(["sweep", manifest_path], {"out": results_path, "threads": threads}, {}, {})
            lines = [json.loads(line) for line in Path(results_path).read_text().splitlines() if line.strip()]
    else:
        done: List[Dict[str, Any]] = []
        if out is not None and os.path.exists(out):
            for number, line in enumerate(Path(out).read_text().splitlines(), start=1):
                if not line.strip():
                    continue
                value = json.loads(line)
                if value.get("manifest") != manifest_id:
                    raise ValueError(f"{out}, line {number}: written for a different manifest (id {value.get('manifest')}, this one is {manifest_id}): give another out")
                done.append(value)
        todo = [c for c, p in zip(cases, parsed) if not any(_same_case(d["case"], p) for d in done)]
        futures = client.map(_run_case, todo, [manifest_id] * len(todo), pure=False)
        fresh = []
        # written as they finish, one whole line each
        from dask.distributed import as_completed

        handle = open(out, "a") if out is not None else None
        try:
            for future in as_completed(futures):
                value = json.loads(future.result())
                fresh.append(value)
                if handle is not None:
                    handle.write(json.dumps(value) + "\n")
                    handle.flush()
        finally:
            if handle is not None:
                handle.close()
        lines = done + fresh
    ordered = []
    for p in parsed:
        match = next((line for line in lines if _same_case(line["case"], p)), None)
        if match is not None:
            ordered.append(match)
    return ordered

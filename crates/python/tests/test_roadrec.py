"""The Python package against the command line: same results to the bit, errors as
exceptions, sweeps locally and on Dask."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import roadrec

ROOT = Path(__file__).resolve().parents[3]


def cli_binary() -> str:
    """The roadrec binary the results are compared with: $ROADREC_BIN (CI sets it), else a
    built one in target/."""
    given = os.environ.get("ROADREC_BIN")
    if given:
        return given
    for profile in ("release", "debug"):
        candidate = ROOT / "target" / profile / "roadrec"
        if candidate.exists():
            return str(candidate)
    pytest.fail("no roadrec binary: build it (cargo build --release) or set ROADREC_BIN")


def cli(*args: str) -> dict:
    out = subprocess.run([cli_binary(), "--json", *args], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def read_csv(path: Path) -> dict:
    names = path.read_text().splitlines()[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, i] for i, n in enumerate(names)}


def test_a_notebook_pipeline_equals_the_command_line_bit_for_bit(tmp_path):
    road = roadrec.road.generate(road_class="D-E", length_m=100, seed=4)
    accel = roadrec.simulate(road, model="quarter-car")
    rec = roadrec.recover(accel, model="quarter-car", truth=road, highpass_hz=0.1)
    iri = roadrec.road.iri(road, segment_m=20)

    cli("road", "generate", "--class", "D-E", "--length-m", "100", "--seed", "4", "--out", str(tmp_path / "road.csv"))
    cli("simulate", "--model", "quarter-car", "--road", str(tmp_path / "road.csv"), "--out", str(tmp_path / "acc.csv"))
    by_cli = cli(
        "recover", "--model", "quarter-car", "--accel", str(tmp_path / "acc.csv"), "--truth", str(tmp_path / "road.csv"),
        "--highpass-hz", "0.1", "--out", str(tmp_path / "rec.csv"),
    )
    iri_cli = cli("road", "iri", str(tmp_path / "road.csv"), "--segment-m", "20")

    # the CLI's CSV, parsed by numpy, against the arrays the package returned
    for name, column in read_csv(tmp_path / "acc.csv").items():
        assert np.array_equal(accel[name], column), name
    for name, column in read_csv(tmp_path / "rec.csv").items():
        assert np.array_equal(rec[name], column), name
    for key in ("max_error_m", "rms_error_m", "max_error_filtered_m", "rms_error_filtered_m", "samples"):
        assert rec[key] == by_cli[key], key
    assert iri["iri_m_per_km"] == iri_cli["iri_m_per_km"]
    assert [s["iri_m_per_km"] for s in iri["segments"]] == [s["iri_m_per_km"] for s in iri_cli["segments"]]
    assert rec["max_error_m"] < 1e-4


def test_identify_gives_the_parameters_back_and_refuses_the_mass_scale():
    road = roadrec.road.generate(road_class="D-E", length_m=60, seed=4)
    accel = roadrec.simulate(road, model="quarter-car", params="spring_stiffness_n_per_m=21000")
    fit = roadrec.identify(accel, model="quarter-car", road=road, fix="sprung_mass_kg=500")
    # an exact recording of the same discretisation: the fit is to rounding
    assert abs(fit["parameters"]["spring_stiffness_n_per_m"] / 21000 - 1) < 1e-8
    assert sorted(fit["identifiable"]) == ["damping_ns_per_m", "spring_stiffness_n_per_m", "tire_stiffness_n_per_m", "unsprung_mass_kg"]
    with pytest.raises(RuntimeError, match="only together"):
        roadrec.identify(accel, model="quarter-car", road=road)


def test_bad_input_raises_value_error_and_a_failed_computation_runtime_error():
    with pytest.raises(ValueError, match="nope"):
        roadrec.poles(model="nope")
    with pytest.raises(ValueError, match="column"):
        roadrec.simulate({"time_s": np.arange(3.0), "elevation_m": np.zeros(2)}, model="quarter-car")
    with pytest.raises(RuntimeError, match="body gain stable from"):
        roadrec.tune(model="macpherson", method="model", sensors="body")


def test_commands_carry_their_help_and_return_json_keys():
    assert "--h-per-s" in roadrec.recover.__doc__
    assert "--class" in roadrec.road.generate.__doc__
    poles = roadrec.poles(model="quarter-car", h_per_s=[1e8, 1e7])
    assert poles["stable"] is True
    check = roadrec.gains_check(model="macpherson", travel_m="-0.04:0.04:0.04", confirm_s=5)
    assert all(p["verdict"] == "confirmed: recovered" for p in check["points"])
    # the data behind the plot: the confirmation's trace, sample by sample
    trace = check["trace"]
    assert set(trace) == {"time_s", "wheel_travel_m", "error_m", "before_divergence"}
    assert len(trace["time_s"]) == 5 * 512
    assert np.all(trace["before_divergence"] == 1.0)
    assert np.max(trace["error_m"]) == pytest.approx(check["confirmation"]["max_error_m"], rel=1e-12)
    tuned = roadrec.tune(model="quarter-car", method="model")
    history = tuned["history"]
    assert np.all(np.diff(history["best_penalty"]) <= 0.0) and len(history["evaluation"]) >= 1


MANIFEST = {
    "test_model": "quarter-car",
    "road": [{"class": "C", "length_m": 40, "seed": 1}, {"class": "D-E", "length_m": 40, "seed": 4}],
    "h_per_s": [[8.998e6, 1.075e6], [1e8, 1e7], [1e9, 5e7]],
    "noise_rms_mps2": [0.0, 0.01],
}


def figures(line: dict) -> tuple:
    return tuple(line[k] for k in ("max_error_m", "rms_error_m", "max_error_filtered_m", "rms_error_filtered_m"))


def test_a_sweep_on_dask_equals_the_local_sweep_case_for_case(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    local = roadrec.sweep(MANIFEST, out=tmp_path / "local.jsonl")
    assert len(local) == 12 and all(line["status"] == "ok" for line in local)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            remote = roadrec.sweep(MANIFEST, client=client, out=tmp_path / "dask.jsonl")
            # a rerun skips what is in the file
            again = roadrec.sweep(MANIFEST, client=client, out=tmp_path / "dask.jsonl")
    assert len(remote) == 12
    for a, b in zip(local, remote):
        assert a["case"] == b["case"]
        assert figures(a) == figures(b)
    assert {line["pid"] for line in remote} != {os.getpid()}
    assert all(isinstance(line["host"], str) for line in remote)
    assert len((tmp_path / "dask.jsonl").read_text().splitlines()) == 12
    assert [figures(x) for x in again] == [figures(x) for x in remote]
    with pytest.raises(ValueError, match="different manifest"):
        roadrec.sweep({**MANIFEST, "g_per_s": 3.0}, client=None, out=tmp_path / "local.jsonl")


def test_a_table_kept_in_memory_equals_the_file_written_beside_it(tmp_path):
    # an output the caller names is written and its table kept as it is written: the arrays
    # returned equal the file's numbers parsed back, bit for bit, with no second parse
    road = roadrec.road.generate(road_class="C", length_m=30, seed=2, out=str(tmp_path / "road.csv"))
    for name, column in read_csv(tmp_path / "road.csv").items():
        assert np.array_equal(road[name], column), name
    accel = roadrec.simulate(tmp_path / "road.csv", model="quarter-car", out=str(tmp_path / "acc.csv"))
    for name, column in read_csv(tmp_path / "acc.csv").items():
        assert np.array_equal(accel[name], column), name

"""softtripod sweep checks everything before its first run: the study's values and sizes, every
run's files and resources, the output folder and the results already in it. Each refusal is one
line (exit 1) and leaves no results; ``--force`` lifts the size and resource limits."""

import time

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from softtripod.cli.main import main
from softtripod.experiments.study import ResultStore, load_study, plan_runs

from .test_sweep import write_study


def _sweep(capsys, study, out, *extra):
    tic = time.monotonic()
    code = main(["sweep", str(study), "--out", str(out), "--no-progress", *extra])
    err = capsys.readouterr().err
    return code, err, time.monotonic() - tic


def _refused(capsys, study, out, message, *extra, clean=True):
    code, err, seconds = _sweep(capsys, study, out, *extra)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1, err
    assert lines[0].startswith("softtripod sweep: error: ") and message in lines[0], lines[0]
    assert seconds < 20
    assert not clean or not (out / "results.parquet").exists() and not list(out.glob("parts/*.parquet"))
    return lines[0]


@pytest.mark.parametrize("old, new, message", [
    ("duration_s = 0.5", "duration_s = 1e5", "time steps"),
    ("capture_rate_hz = [120.0, 240.0]", "capture_rate_hz = [1e9]",
     "'factors.capture_rate_hz' must list numbers in [1, 10000] Hz"),
    ("noise_mm = [0.02, 0.1]", "noise_mm = [0.02, 1e300]",
     "'factors.noise_mm' must list numbers in [0, 10] mm"),
    ("noise_mm = [0.02, 0.1]", "added_mass_kg = [1e9]",
     "'factors.added_mass_kg' must list numbers in [0, 1] kg"),
    ('method = "grid"', 'method = "lhs"\npoints = 1000000',
     "the study plans 4,000,000 runs"),
    ('method = "grid"', 'method = "lhs"\npoints = 4\nseed = -1',
     "'seed' (of the design) must be an integer >= 0; got -1"),
    ('noise_mm = [0.02, 0.1]\nmodel = ["scenario", "paper"]\n\n[sampling]\nmethod = "grid"',
     'noise_mm = { min = "a", max = 0.1 }\n\n[sampling]\nmethod = "lhs"\npoints = 4',
     "'factors.noise_mm': min and max must be numbers"),
])
def test_values_and_sizes_are_refused_before_any_run(tmp_path, plan_writer, capsys, old, new,
                                                     message):
    study = write_study(tmp_path, plan_writer)
    text = study.read_text()
    assert old in text
    study.write_text(text.replace(old, new))
    line = _refused(capsys, study, tmp_path / "out", message, "--workers", "1")
    assert "Traceback" not in line


def test_resource_limits_name_the_run_and_force_lifts_the_workers_limit(tmp_path, plan_writer,
                                                                        capsys):
    study = write_study(tmp_path, plan_writer)
    study.write_text(study.read_text().replace("duration_s = 0.5", "duration_s = 1e5"))
    line = _refused(capsys, study, tmp_path / "out", "run step_y/proposed (seed 1;")
    assert "--force runs it anyway" in line
    study = write_study(tmp_path, plan_writer)
    line = _refused(capsys, study, tmp_path / "out", "--workers 100000: at most",
                    "--workers", "100000")
    assert "local worker processes" in line


def test_model_files_are_checked_first_and_their_content_is_in_the_run_ids(tmp_path, plan_writer,
                                                                           capsys):
    from softtripod.model import NominalModel

    study = write_study(tmp_path, plan_writer)
    NominalModel.paper().save(tmp_path / "mine.toml")
    study.write_text(study.read_text().replace('paper = "paper"', 'paper = "mine.toml"'))
    models = {"paper": str(tmp_path / "mine.toml")}
    before = {(r.factors["model"], r.run_id) for r in plan_runs(load_study(study), models)}
    (tmp_path / "mine.toml").write_text("# edited\n" + (tmp_path / "mine.toml").read_text())
    after = {(r.factors["model"], r.run_id) for r in plan_runs(load_study(study), models)}
    # the runs that read the edited file are new runs; the others keep their ids
    assert {i for m, i in before if m == "paper"}.isdisjoint({i for m, i in after})
    assert {i for m, i in before if m == "scenario"} == {i for m, i in after if m == "scenario"}
    (tmp_path / "mine.toml").write_text("[model]\nA_p = [1, 2]\n")
    _refused(capsys, study, tmp_path / "out", "'models.paper'")


@pytest.mark.slow
def test_the_output_folder_and_its_parts_are_checked(tmp_path, plan_writer, capsys):
    study = write_study(tmp_path, plan_writer, seeds=(1,))
    out = tmp_path / "out"
    # an --out holding another study is refused; --force takes it
    out.mkdir()
    (out / "study.json").write_text('{"study": "/elsewhere/other.toml", "name": "other"}')
    _refused(capsys, study, out, "holds the study 'other' of /elsewhere/other.toml")
    # a foreign Parquet file among the parts is refused, naming it
    (out / "parts").mkdir()
    pq.write_table(pa.table({"run_id": ["x"], "value": [1.0]}), out / "parts" / "part-0-x.parquet")
    _refused(capsys, study, out, "part-0-x.parquet: not a results file of this version",
             "--force", clean=False)
    (out / "parts" / "part-0-x.parquet").unlink()
    code, err, _ = _sweep(capsys, study, out, "--workers", "1", "--force")
    assert code == 0, err
    store = ResultStore(out)
    table = store.read()
    # a part copied in from another study: the same run id with another row is refused
    rows = table.slice(0, 1).to_pylist()
    rows[0]["rms_error_mm"] = 123.0
    store.append(rows)
    _refused(capsys, study, out, f"run {rows[0]['run_id']} has another row in", clean=False)
    # a row whose id is the plan's but whose run is not is refused too
    for part in out.glob("parts/*.parquet"):
        part.unlink()
    rows[0]["rms_error_mm"], rows[0]["controller"] = table.slice(0, 1).to_pylist()[0][
        "rms_error_mm"], "other"
    pq.write_table(table.slice(1), out / "results.parquet")
    store.append(rows)
    _refused(capsys, study, out, "but the plan's is", clean=False)

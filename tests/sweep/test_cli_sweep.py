"""`brace-design sweep`: exit codes, one-line errors, progress and summary."""

import shutil

from brace_design import cli
from brace_design.sweep import load_results


def test_bad_spec_exits_2_with_one_line(tmp_path, capsys, H):
    p = H.write_spec(tmp_path, H.SPEC.replace("age = [15]", "age = [25]"))
    assert cli.main(["sweep", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "patients.synthetic.age = 25" in err and "10..18 or 'adult'" in err
    assert "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
    assert cli.main(["sweep", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "no such sweep spec" in capsys.readouterr().err
    assert cli.main(["sweep", str(p), "--out", str(tmp_path / "o"), "--dask", "local-cluster",
                     "--serial"]) == 2
    assert cli.main(["sweep", str(p), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert cli.main(["sweep"]) == 2


def test_existing_sweep_needs_resume_and_resume_reports(local_run, tmp_path, capsys):
    out = tmp_path / "o"
    shutil.copytree(local_run[0], out)
    spec = out / "spec.toml"
    assert cli.main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "already holds a sweep" in err and "--resume" in err and "\n" not in err
    assert cli.main(["sweep", str(spec), "--out", str(out), "--resume"]) == 0
    o = capsys.readouterr().out
    assert "already done (skipped)" in o and "failed (design not possible)" in o
    best = local_run[1].best
    assert f"{best[1]:.3f} (case {best[0]})" in o


def test_a_sweep_whose_cases_fail_still_exits_0(tmp_path, capsys, H):
    p = H.write_spec(tmp_path, H.SPEC.replace('"L16-50-150", ', "").replace("[0, 1]", "[0]"))
    assert cli.main(["sweep", str(p), "--out", str(tmp_path / "o"), "--serial"]) == 0
    assert "ok" in capsys.readouterr().out
    t = load_results(tmp_path / "o")
    assert t.num_rows == 1 and t.column("status").to_pylist() == ["failed"]

"""Export end to end: byte-identical output, the header's contents, checkpoint errors, no partial
output, and the cffi builder (cache, misdeclared structs)."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from c_actor import c_actor_outputs

from pirlhfi import cli
from pirlhfi.commands import export as cmd_export
from pirlhfi.export import codegen, export_run
from pirlhfi.export import quantize as Q
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.fw_ref import mlp
from pirlhfi.verify import cbuild

FW = Path(__file__).resolve().parents[1] / "firmware_c"


@pytest.fixture(scope="module")
def run_dir(make_actor, tmp_path_factory):
    d = tmp_path_factory.mktemp("runs") / "r1"
    export_run.save_actor(make_actor(5, (16, 16), seed=3), d)
    return d


@pytest.fixture(scope="module")
def two_exports(run_dir, rollouts, tmp_path_factory):
    """The same checkpoint exported twice through the CLI module, with recorded states."""
    base = tmp_path_factory.mktemp("exports")
    calib = base / "states.npy"
    np.save(calib, rollouts(2000, 5, seed=4))
    outs = [base / "a", base / "b" / "nested"]
    parser = argparse.ArgumentParser()
    cmd_export.add_arguments(parser)
    for out in outs:
        args = parser.parse_args([str(run_dir), "--out", str(out), "--calib", str(calib)])
        assert cmd_export.run(args) == 0
    return outs


def test_two_exports_are_byte_identical(two_exports):
    a, b = two_exports
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    assert set(names) >= {
        "actor.onnx",
        "actor_weights.c",
        "actor_weights.h",
        "fw_mlp.c",
        "fw_mlp.h",
        "fw_qmath.h",
        "fw_types.h",
        "manifest.json",
    }
    for n in names:
        assert (a / n).read_bytes() == (b / n).read_bytes(), n


def test_header_carries_hash_formats_and_no_timestamps(two_exports):
    out = two_exports[0]
    man = json.loads((out / "manifest.json").read_text())
    h = (out / "actor_weights.h").read_text()
    c = (out / "actor_weights.c").read_text()
    assert f'ACTOR_MODEL_SHA256 "{man["model_sha256"]}"' in h
    assert man["source"]["sha256"] in h and codegen.GENERATOR in h
    for k in range(1, 4):
        assert f"layer {k}:" in h and re.search(rf"layer {k}: .* input Q-?\d+", h)
    assert "Q15" in h and "tanh" in h
    for text in (h, c, (out / "manifest.json").read_text()):
        assert not re.search(r"\d{4}-\d\d-\d\d|\d\d:\d\d:\d\d", text)
        assert str(out) not in text
    assert "malloc" not in c and "float" not in c and "double" not in c
    for name, sha in man["files_sha256"].items():
        import hashlib

        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == sha


def test_manifest_records_the_proof_and_errors(two_exports):
    man = json.loads((two_exports[0] / "manifest.json").read_text())
    # which code made it, without the command (two folders, the same bytes)
    prov = man["provenance"]
    assert prov["kind"] == "export" and prov["command"] is None
    assert set(prov["sources"]["folders"]) == {"sim", "train", "verify", "export", "firmware_c"}
    assert [(ly["n_in"], ly["n_out"]) for ly in man["layers"]] == [(5, 16), (16, 16), (16, 1)]
    for p in man["overflow_proof"]:
        assert p["acc_bits"] in (32, 64)
        assert (p["acc_bits"] == 32) == (p["abs_bound"] < 2**31)
        assert p["acc_lo"] >= -p["abs_bound"] and p["acc_hi"] <= p["abs_bound"]
    f = man["fixed_vs_float"]
    assert f["calibration"]["n_inputs"] == 2000
    assert f["calibration"]["max_abs_error_V"] <= f["bound_exact_V"] < f["bound_V"]
    box = f["box_samples"]
    assert box["n_inputs"] == export_run.N_BOX + 2**5 and box["pass"]
    assert box["max_abs_error_vs_onnx_V"] <= f["bound_V"]
    assert man["onnx"]["pass"] and man["onnx"]["n_inputs"] >= 10_000
    assert man["input"]["range_source"].startswith("calibration")
    assert man["calibration"]["source"] == "states.npy"


def test_a_different_model_gives_a_different_hash(make_actor, in_lsb, rollouts):
    calib = rollouts(500, 5, 0)
    h = {
        codegen.model_sha256(Q.quantize(make_actor(5, (16, 16), s), in_lsb(5), calib).model)
        for s in (0, 1, 0)
    }
    assert len(h) == 2


def test_the_export_folder_builds_alone_and_stays_within_the_bound(
    two_exports, run_dir, cbuild_dir, rollouts
):
    """The export folder is self-contained: its copies of the runtime build, and on the
    calibration states the C output is within the manifest's bound of the float actor."""
    out = two_exports[0]
    mod = cbuild.build(
        "exported_16",
        [out / "fw_mlp.c", out / "actor_weights.c"],
        [out],
        [out / "fw_types.h", out / "fw_mlp.h", out / "actor_weights.h"],
        build_dir=cbuild_dir,
    )
    man = json.loads((out / "manifest.json").read_text())
    lsb = np.array(man["input"]["lsb_SI"])
    lo, hi = (np.array(v) for v in man["input"]["range_lsb"])
    x = Q.quantize_inputs(rollouts(2000, 5, seed=4), lsb, lo, hi)  # the states.npy of the export
    got = c_actor_outputs(mod, x)
    actor, _ = export_run.load_actor(run_dir)
    with torch.no_grad():
        want = actor(torch.from_numpy((x * lsb).astype(np.float32))).numpy()
    err = np.abs(got * man["output"]["lsb_V"] - want)
    assert err.max() <= man["fixed_vs_float"]["bound_V"]
    assert err.max() == pytest.approx(
        man["fixed_vs_float"]["calibration"]["max_abs_error_V"], rel=1e-3
    )


def _break(run_dir: Path, tmp_path: Path, how: str) -> Path:
    bad = tmp_path / how
    bad.mkdir()
    for f in run_dir.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    st = bad / "actor.safetensors"
    if how == "corrupt":
        st.write_bytes(st.read_bytes()[:100])
    elif how == "nan":
        from safetensors.torch import load_file, save_file

        t = load_file(st)
        t["net.2.weight"][0, 0] = float("inf")
        save_file(t, st)
    elif how == "shape":
        meta = json.loads((bad / "actor.json").read_text())
        meta["actor_contract"]["hidden"] = [16, 32]
        (bad / "actor.json").write_text(json.dumps(meta))
    elif how == "count":
        meta = json.loads((bad / "actor.json").read_text())
        meta["actor_contract"]["n_obs"] = 6
        (bad / "actor.json").write_text(json.dumps(meta))
    elif how == "missing":
        st.unlink()
    return bad


@pytest.mark.parametrize(
    ("how", "message"),
    [
        ("corrupt", "not a readable safetensors"),
        ("nan", "net.2.weight has NaN or infinite"),
        ("shape", "does not match actor.json"),
        ("count", "must be 6 finite numbers"),
        ("missing", "does not exist"),
    ],
)
def test_bad_checkpoints_fail_clearly_without_partial_output(run_dir, tmp_path, how, message):
    bad = _break(run_dir, tmp_path, how)
    out = tmp_path / "out"
    with pytest.raises(ModelFileError, match=message):
        export_run.export(bad, out)
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == [how]  # no temp folders left


def test_a_failure_after_the_start_leaves_an_earlier_export_untouched(
    two_exports, run_dir, tmp_path, monkeypatch
):
    out = tmp_path / "out"
    out.mkdir()
    for f in two_exports[0].iterdir():
        (out / f.name).write_bytes(f.read_bytes())
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def boom(*args, **kwargs):
        raise ModelFileError("simulated failure while writing ONNX")

    monkeypatch.setattr("pirlhfi.export.onnx_export.write_onnx", boom)
    with pytest.raises(ModelFileError, match="simulated"):
        export_run.export(run_dir, out, in_lsb=[0.01] * 5)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_bad_arguments_name_the_problem(run_dir, tmp_path):
    with pytest.raises(ParameterError, match="in_lsb needs 5 entries"):
        export_run.export(run_dir, tmp_path / "o", in_lsb=[0.01] * 4)
    np.save(tmp_path / "c.npy", np.zeros((10, 4)))
    with pytest.raises(ParameterError, match=r"expected \[N, 5\]"):
        export_run.export(run_dir, tmp_path / "o", calib=tmp_path / "c.npy")
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "notes.txt").write_text("mine")
    with pytest.raises(ParameterError, match="not an export folder"):
        export_run.export(run_dir, tmp_path / "taken")
    assert cli.COMMANDS["export"][0] == "pirlhfi.commands.export"


def test_unsupported_layer_is_named(make_actor, in_lsb, rollouts):
    actor = make_actor(5, (16, 16))
    actor.net[3] = torch.nn.Sigmoid()
    with pytest.raises(ModelFileError, match=r"net\.3 \(Sigmoid\)"):
        Q.quantize(actor, in_lsb(5), rollouts(10, 5, 0))


def test_cbuild_caches_and_catches_a_misdeclared_struct(tmp_path):
    src = tmp_path / "pair.c"
    src.write_text('#include "pair.h"\nint32_t pair_sum(const pair_t *p) { return p->a + p->b; }\n')
    good = "typedef struct { int32_t a; int32_t b; } pair_t;\n"
    proto = "int32_t pair_sum(const pair_t *p);\n"
    hdr = tmp_path / "pair.h"
    hdr.write_text(f"#include <stdint.h>\n/* cffi-begin */\n{good}{proto}/* cffi-end */\n")
    mod = cbuild.build("pair", [src], [tmp_path], [hdr], build_dir=tmp_path / "b")
    p = mod.ffi.new("pair_t *", {"a": 2, "b": 40})
    assert mod.lib.pair_sum(p) == 42
    (so,) = (tmp_path / "b").glob("pair_*/*.so")
    mtime = so.stat().st_mtime_ns
    again = cbuild.build("pair", [src], [tmp_path], [hdr], build_dir=tmp_path / "b")
    assert again.lib.pair_sum(p) == 42 and so.stat().st_mtime_ns == mtime
    # the cdef block says int16_t b while the C compiles int32_t b: the build must refuse
    lying = tmp_path / "lying"
    lying.mkdir()
    (lying / "pair.h").write_text(
        "#include <stdint.h>\n"
        "/* cffi-begin */\ntypedef struct { int32_t a; int16_t b; } pair_t;\n"
        f"{proto}/* cffi-end */\n"
    )
    real = lying / "real"
    real.mkdir()
    (real / "pair.h").write_text(f"#include <stdint.h>\n{good}{proto}")
    with pytest.raises(cbuild.BuildError):
        cbuild.build("pair_bad", [src], [real], [lying / "pair.h"], build_dir=tmp_path / "b")
    with pytest.raises(cbuild.BuildError, match="no /\\* cffi-begin"):
        cbuild.build("pair_none", [src], [real], [real / "pair.h"], build_dir=tmp_path / "b")


def test_reference_scratch_len_matches_the_c_macro(two_exports):
    h = (two_exports[0] / "actor_weights.h").read_text()
    n = int(re.search(r"ACTOR_SCRATCH_LEN (\d+)", h).group(1))
    assert n == mlp.scratch_len(np.array([5, 16, 16, 1])) == 2 * 16


def test_cli_exports_a_safetensors_file_with_a_declared_range(run_dir, tmp_path, capsys):
    out = tmp_path / "o"
    lsb = "0.01,0.01,0.1,0.002,0.002"
    argv = ["export", str(run_dir / "actor.safetensors"), "--out", str(out), "--in-lsb", lsb]
    argv += ["--in-lo=-50,-50,-1000,-20,-20", "--in-hi", "50,50,1000,20,20", "--prefix", "pol"]
    assert cli.main(argv) == 0
    assert "model sha256" in capsys.readouterr().out
    man = json.loads((out / "manifest.json").read_text())
    assert man["input"]["range_lsb"] == [
        [-5000, -5000, -10000, -10000, -10000],
        [5000, 5000, 10000, 10000, 10000],
    ]
    assert (out / "pol_weights.h").is_file() and "pol_model" in (out / "pol_weights.c").read_text()
    assert cli.main(["export", str(tmp_path / "none"), "--out", str(tmp_path / "p")]) == 3
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()

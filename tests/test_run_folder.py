"""The output folder's life: one whole, labelled run or nothing; paths checked first; Ctrl-C, SIGTERM, divergence,
provenance."""

import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from afsmc_blocks import paper, simulate
from afsmc_blocks.controllers import ControllerSettings
from afsmc_blocks.engines.record import Record
from afsmc_blocks.errors import SimulationDivergedError
from afsmc_blocks.output_folder import OutputPathError, check_file, check_folder, output_file, output_folder


def _tree(folder: Path) -> dict:
    """Every file under ``folder`` with its bytes (the state a failed command must leave as it was)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _old_run(folder: Path) -> dict:
    """A previous, complete-looking run folder; returns its content."""
    folder.mkdir(parents=True)
    (folder / "metrics.json").write_text(json.dumps({"status": "complete", "scenario": "earlier"}))
    (folder / "trajectories.csv").write_text("t\n0.0\n")
    (folder / "earlier_only.txt").write_text("from the earlier run")
    return _tree(folder)


# ---------------------------------------------------------------- the transaction


def test_a_folder_is_replaced_whole(tmp_path):
    target = tmp_path / "out"
    _old_run(target)
    with output_folder(target) as folder:
        assert folder.parent == target.parent and folder.name.startswith(".out.partial-")
        (folder / "new.txt").write_text("new")
        assert _tree(target)["earlier_only.txt"]  # the old folder is whole until the new one is
    assert _tree(target) == {"new.txt": b"new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary or set-aside sibling left


@pytest.mark.parametrize("failure", [RuntimeError("a writer failed"), KeyboardInterrupt()])
def test_a_failed_or_interrupted_write_leaves_the_previous_folder_and_nothing_else(tmp_path, failure):
    target = tmp_path / "out"
    before = _old_run(target)
    with pytest.raises(type(failure)), output_folder(target) as folder:
        (folder / "metrics.json").write_text("half")
        raise failure
    assert _tree(target) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_failed_write_removes_the_parents_it_made(tmp_path):
    with pytest.raises(RuntimeError), output_folder(tmp_path / "a" / "b" / "out") as folder:
        (folder / "x").write_text("x")
        raise RuntimeError
    with pytest.raises(RuntimeError), output_file(tmp_path / "c" / "agent.fmu") as path:
        path.write_text("x")
        raise RuntimeError
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("umask", [0o022, 0o027, 0o077])
def test_a_file_gets_the_mode_of_the_umask(tmp_path, umask):
    previous = os.umask(umask)
    try:
        with output_file(tmp_path / "agent.fmu") as path:
            path.write_bytes(b"zip")
    finally:
        os.umask(previous)
    assert stat.S_IMODE((tmp_path / "agent.fmu").stat().st_mode) == 0o666 & ~umask
    assert [p.name for p in tmp_path.iterdir()] == ["agent.fmu"]


def test_a_failed_file_write_leaves_the_previous_file(tmp_path):
    (tmp_path / "agent.fmu").write_bytes(b"old")
    with pytest.raises(RuntimeError), output_file(tmp_path / "agent.fmu") as path:
        path.write_bytes(b"half")
        raise RuntimeError
    assert [p.name for p in tmp_path.iterdir()] == ["agent.fmu"] and (tmp_path / "agent.fmu").read_bytes() == b"old"


# ---------------------------------------------------------------- output paths, checked before any work


def _paths(tmp_path: Path) -> dict:
    (tmp_path / "a_file").write_text("not a folder")
    (tmp_path / "a_folder").mkdir()
    return {"file": tmp_path / "a_file", "under_file": tmp_path / "a_file" / "out", "folder": tmp_path / "a_folder"}


@pytest.mark.parametrize("where,message", [
    ("file", "a_file: is a file, not a folder; give a folder (or move the file away)"),
    ("under_file", "a_file is a file, so no folder can be made under it"),
])
def test_check_folder_refuses(tmp_path, where, message):
    with pytest.raises(OutputPathError, match="^--out .*" + message.replace("(", r"\(").replace(")", r"\)")):
        check_folder(_paths(tmp_path)[where])


@pytest.mark.parametrize("where,name,message", [
    ("folder", "", "a_folder: is a folder, not a file"),
    ("under_file", "", "a_file is a file, so no file can be made under it"),
    ("folder", "agent", "agent: the file must end in .fmu (e.g. --out agent.fmu)"),
    ("folder", "agent.zip", "agent.zip: the file must end in .fmu (e.g. --out agent.fmu)"),
])
def test_check_file_refuses(tmp_path, where, name, message):
    path = _paths(tmp_path)[where]
    path = path / name if name else path.with_suffix(".fmu") if where == "under_file" else path
    if where == "folder" and not name:
        path = tmp_path / "a_folder.fmu"
        path.mkdir()
        message = "a_folder.fmu: is a folder, not a file"
    with pytest.raises(OutputPathError, match=message.replace("(", r"\(").replace(")", r"\)")):
        check_file(path, suffix=".fmu")


def test_an_unwritable_parent_is_refused_by_permissions(tmp_path, monkeypatch):
    """The permission check, whoever runs the tests: ``os.access`` says no for the locked folder."""
    import afsmc_blocks.output_folder as module

    locked = tmp_path / "locked"
    locked.mkdir()
    real = os.access
    monkeypatch.setattr(module.os, "access", lambda p, mode: False if Path(p) == locked else real(p, mode))
    for check, path in ((check_folder, locked / "run"), (check_folder, locked / "deep" / "run"),
                        (check_file, locked / "agent.fmu")):
        with pytest.raises(OutputPathError, match=f"cannot write in {locked} \\(permission denied\\)"):
            check(path)
    assert check_folder(tmp_path / "free" / "run") == tmp_path / "free" / "run"


# ---------------------------------------------------------------- divergence


@pytest.mark.parametrize("engine,backend,method", [("blocks", "auto", "rk4"), ("flat", "numpy", "rk4"),
                                                   ("flat", "c", "rk4"), ("flat", "c", "dopri5")])
def test_a_divergence_carries_the_samples_up_to_the_blow_up(engine, backend, method):
    """The partial trajectory is the run's own: the same samples as a run that stops just before the blow-up."""
    net = paper.rip_network(settings=ControllerSettings(adaptive_sign="paper"))
    with pytest.raises(SimulationDivergedError) as info:
        simulate(net, 1.0, engine=engine, backend=backend, method=method, output_step=0.01)
    partial = info.value.partial
    assert partial is not None and np.isfinite(partial.outputs).all() and np.isfinite(partial.states).all()
    assert partial.t[-1] <= info.value.time < partial.t[-1] + 0.01 + 1e-12  # every sample before the blow-up
    before = simulate(net, float(partial.t[-1]), engine=engine, backend=backend, method=method, output_step=0.01)
    np.testing.assert_array_equal(partial.t, before.t)
    if method == "rk4":  # the same steps: the same numbers
        np.testing.assert_array_equal(partial.outputs, before.outputs)
        np.testing.assert_array_equal(partial.states, before.states)
    else:  # the adaptive steps near the end depend on the horizon; the samples agree to the tolerance
        np.testing.assert_allclose(partial.outputs, before.outputs, rtol=1e-5, atol=1e-6)
    assert partial.output_labels == before.output_labels and not partial.interrupted


def test_a_divergence_keeps_what_the_run_keeps():
    net = paper.rip_network(settings=ControllerSettings(adaptive_sign="paper"))
    record = Record(signals=("x1",), agents=(1, 3), links=False, states=False)
    with pytest.raises(SimulationDivergedError) as info:
        simulate(net, 1.0, engine="blocks", output_step=0.01, record=record)
    full = pytest.raises(SimulationDivergedError, simulate, net, 1.0, engine="blocks", output_step=0.01).value.partial
    partial = info.value.partial
    assert partial.output_labels == ["agent1_x1[0]", "agent3_x1[0]"]
    np.testing.assert_array_equal(partial.outputs[:, 1], full["agent3.x1[0]"])

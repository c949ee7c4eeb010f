"""The contract build pipeline: puyapy to AVM 10 TEAL, ARC-56 spec, typed client."""

from __future__ import annotations

import filecmp
import importlib.util
import json
import shutil
from pathlib import Path

import pytest

from contracts import build

ROOT = Path(__file__).resolve().parent.parent
FIXTURE = Path(__file__).parent / "fixtures" / "contracts" / "counter"


def make_project(root: Path, *contract_dirs: Path) -> Path:
    """A scratch project tree laid out like ours: contracts/<name>/contract.py."""
    return build.scratch_project(root, list(contract_dirs), ROOT)


@pytest.fixture(scope="module")
def counter_build(tmp_path_factory: pytest.TempPathFactory) -> build.BuiltContract:
    root = make_project(tmp_path_factory.mktemp("project"), FIXTURE)
    (built,) = build.build_all(root=root)
    return built


def test_build_writes_avm10_teal_spec_and_client(counter_build: build.BuiltContract) -> None:
    out = counter_build.out_dir
    approval = (out / "Counter.approval.teal").read_text()
    clear = (out / "Counter.clear.teal").read_text()
    assert approval.startswith("#pragma version 10\n")
    assert clear.startswith("#pragma version 10\n")
    spec = json.loads(counter_build.arc56.read_text())
    assert spec["name"] == "Counter"
    assert {m["name"] for m in spec["methods"]} == {"increment", "read"}
    assert spec["state"]["schema"]["global"] == {"ints": 1, "bytes": 0}
    assert spec["source"]["approval"], "the spec must carry the TEAL source (algokit compiles it)"


def test_generated_client_imports_and_exposes_typed_methods(counter_build) -> None:
    module_spec = importlib.util.spec_from_file_location("counter_client", counter_build.client)
    assert module_spec and module_spec.loader
    client = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(client)
    assert client.APP_SPEC.name == "Counter"
    assert hasattr(client, "CounterFactory") and hasattr(client, "CounterClient")
    method_names = {m.name for m in client.APP_SPEC.methods}
    assert method_names == {"increment", "read"}


def test_build_is_deterministic(counter_build, tmp_path: Path) -> None:
    root = make_project(tmp_path / "again", FIXTURE)
    (again,) = build.build_all(root=root)
    comparison = filecmp.dircmp(counter_build.out_dir, again.out_dir)
    assert comparison.left_list == comparison.right_list
    assert not comparison.diff_files


def test_broken_contract_gives_one_clear_error(tmp_path: Path, capsys) -> None:
    broken = make_project(tmp_path) / "contracts" / "broken"
    broken.mkdir()
    (broken / "__init__.py").write_text("")
    (broken / "contract.py").write_text(
        "from algopy import ARC4Contract, arc4\n\n"
        "class Broken(ARC4Contract):\n"
        "    @arc4.abimethod\n"
        "    def oops(self) -> arc4.UInt64:\n"
        "        return undefined_name\n"
    )
    assert build.main(["--root", str(tmp_path)]) == 1  # one puyapy run: it takes seconds
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "puyapy" in err[0], err


def test_unknown_contract_name_is_refused(tmp_path: Path) -> None:
    (tmp_path / "contracts").mkdir()
    with pytest.raises(build.BuildError, match="no contract folder named nope"):
        build.build_all(root=tmp_path, names=["nope"])


def test_committed_artifacts_match_a_fresh_build() -> None:
    """The TEAL that is tested is the TEAL that is shipped: rebuild and compare bytes."""
    stale = build.stale_artifacts(ROOT)
    assert not stale, f"stale artifacts, run `make build` and commit: {stale}"


def test_staleness_check_notices_an_edited_artifact(counter_build, tmp_path: Path, capsys) -> None:
    """An artifact edited by hand after a build is named by `--check`. (That a fresh build is
    not flagged is shown on the real tree by the test above.) The fixture's build is copied, so
    this costs one puyapy run, not three."""
    built_root = counter_build.out_dir.parents[2]
    root = tmp_path / "project"
    shutil.copytree(built_root, root)
    teal = root / "contracts" / "artifacts" / "counter" / "Counter.approval.teal"
    teal.write_text(teal.read_text() + "// edited by hand\n")
    assert build.main(["--root", str(root), "--check"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "error: stale artifacts, run `make build` and commit: counter/Counter.approval.teal"
    ]

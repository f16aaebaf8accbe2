"""Every error path raises the right exception, with the CLI's message."""

import pytest

import formation
from conftest import SCENARIOS


def test_missing_file():
    with pytest.raises(FileNotFoundError, match="no-such.ron"):
        formation.Scenario.load(SCENARIOS / "no-such.ron")


def test_syntax_error_names_file_line_column(cli, tmp_path):
    text = (SCENARIOS / "paper.ron").read_text().replace("duration: 30.0,", "duration: 30.0,,", 1)
    path = tmp_path / "broken.ron"
    path.write_text(text)
    with pytest.raises(formation.ScenarioError) as e:
        formation.Scenario.load(path)
    assert isinstance(e.value, ValueError)
    line = next(i for i, l in enumerate(text.splitlines(), 1) if "30.0,," in l)
    assert str(e.value).startswith(f"{path}:{line}:")
    p = cli("run", path, "--no-plots", "--out", tmp_path / "o", check=False)
    assert p.returncode == 2 and str(e.value) in p.stderr
    with pytest.raises(formation.ScenarioError, match=r"^mine:\d+:\d+: "):
        formation.Scenario.from_str(text, "mine")


def test_bad_value_names_the_field(cli, tmp_path):
    text = (SCENARIOS / "paper.ron").read_text().replace("control_period: 0.1,", "control_period: -0.1,")
    path = tmp_path / "bad.ron"
    path.write_text(text)
    with pytest.raises(formation.ScenarioError, match="control_period") as e:
        formation.Scenario.load(path)
    assert str(e.value).startswith(f"{path}: ")
    p = cli("run", path, "--no-plots", "--out", tmp_path / "o", check=False)
    assert p.returncode == 2 and str(e.value) in p.stderr


def test_robot_files_outside_the_folder_need_trust(tmp_path):
    robot = tmp_path / "robot.ron"
    robot.write_text("not read")
    sub = tmp_path / "sub"
    sub.mkdir()
    text = (SCENARIOS / "paper.ron").read_text().replace(
        'Unicycle(preset: Some("pioneer3dx-camera"), a: 0.12)', 'Unicycle(file: Some("../robot.ron"), a: 0.12)', 1
    )
    assert "../robot.ron" in text
    with pytest.raises(formation.ScenarioError, match="outside"):
        formation.Scenario.from_str(text, "sc.ron", base_dir=sub)


def test_exception_hierarchy():
    assert issubclass(formation.ScenarioError, ValueError)
    assert issubclass(formation.ControlError, ValueError)
    assert issubclass(formation.DomainError, ValueError)
    assert issubclass(formation.SimulationError, RuntimeError)


def test_trust_lifted_reads_the_file(tmp_path):
    robot = tmp_path / "robot.ron"
    robot.write_text("not a robot file")
    sub = tmp_path / "sub"
    sub.mkdir()
    text = (SCENARIOS / "paper.ron").read_text().replace(
        'Unicycle(preset: Some("pioneer3dx-camera"), a: 0.12)', 'Unicycle(file: Some("../robot.ron"), a: 0.12)', 1
    )
    with pytest.raises(formation.ScenarioError) as e:
        formation.Scenario.from_str(text, "sc.ron", base_dir=sub, allow_outside_files=True)
    assert "robot.ron" in str(e.value)

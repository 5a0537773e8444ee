"""The README's two commands and CI stay in step, and the README's table names real files."""

import re

from qftlab.io import REPO_ROOT

README = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
CI = (REPO_ROOT / ".ci" / "run").read_text(encoding="utf-8")


def bash_blocks():
    return re.findall(r"```bash\n(.*?)\n```", README, flags=re.S)


def test_exactly_two_commands():
    blocks = bash_blocks()
    assert len(blocks) == 2, blocks
    main_job, tests = blocks
    assert "pip install -r environment.txt" in main_job and "python -m qftlab.workbook" in main_job
    assert "pip install -q -r environment.txt" in tests and tests.rstrip().endswith("python -m pytest")


def test_ci_installs_and_tests_as_the_readme_says():
    assert '-m pip install --quiet -r environment.txt' in CI
    assert re.search(r'"\$py" -m pytest( |$)', CI, flags=re.M)
    assert "python3 -m venv" in CI


def test_table_names_existing_notebooks_and_figures():
    rows = [r for r in README.splitlines() if r.startswith("| `")]
    assert rows
    for row in rows:
        notebook = re.match(r"\| `([^`]+)`", row).group(1)
        assert (REPO_ROOT / "notebooks" / f"{notebook}.ipynb").is_file(), notebook
        figures_cell = row.split("|")[3]
        for stem in re.findall(r"`([^`]+)`", figures_cell):
            assert (REPO_ROOT / "figures" / f"{stem}.png").is_file(), stem
            assert (REPO_ROOT / "figures" / f"{stem}.pdf").is_file(), stem


def test_python_example_runs(capsys):
    (example,) = re.findall(r"```python\n(.*?)\n```", README, flags=re.S)
    exec(compile(example, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "margin_db" in out and "met" in out

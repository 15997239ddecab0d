"""`vib-twin report` / `compare`: pages, figures, numbers equal to `analyze`, a real browser.

Small bags of every twin are simulated once per module (short durations, low rates); the
report and the comparison are written once; the tests read the HTML (headline cells carry
the exact SI value in ``data-si``) and open every page in headless Chromium, checking that
each ``<img>`` loaded (naturalWidth > 0) with a script injected into a copy of the page.
Chromium comes from the test set-up, scripts/test_browser.sh (Debian's ``chromium``); without it
the browser test fails saying so.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import matplotlib.image
import numpy as np
import pytest
from conftest import vib_twin

from vib_twin.analysis.errors import AnalysisError
from vib_twin.analysis.report import ReportOutput, compare, report
from vib_twin.analysis.report_commands import add_report_commands
from vib_twin.bag.reader import Bag
from vib_twin.errors import VibTwinError
from vib_twin.output_path import OutputPathError
from vib_twin.systems import get_system

SIMULATIONS = {
    "cab_soft": [
        "cab_seat",
        "--scenario",
        "bumps_both_sides_4p4kmh",
        "--duration",
        "8",
        "--set",
        "rate_hz=400",
    ],
    "cab_stiff": [
        "cab_seat",
        "--scenario",
        "bumps_both_sides_4p4kmh",
        "--duration",
        "8",
        "--set",
        "rate_hz=400",
        "--set",
        "mount_stiffness=8e6",
    ],
    "table": ["isolation_table", "--scenario", "lcd_inspection_diagonal", "--set", "rate_hz=500"],
    # the seed's 10 degree test at 1 Hz instead of 0.5 Hz: one period plus 0.2 s is enough
    "yaw": [
        "reflexion_joint",
        "--scenario",
        "yaw_test",
        "--duration",
        "1.2",
        "--set",
        f"yaw_controller.yaw_frequency={2 * math.pi!r}",
    ],
    "no_config": [
        "cab_seat",
        "--scenario",
        "bumps_both_sides_4p4kmh",
        "--duration",
        "2",
        "--set",
        "rate_hz=400",
        "--topics",
        "/seat/imu",
    ],
}
RUNS = ("cab_soft", "table", "yaw")
CHROMIUM_MISSING = (
    "chromium is not on PATH: scripts/test_browser.sh (run by scripts/test.sh) installs it as "
    "root or with password-less sudo (apt-get install -y --no-install-recommends chromium on "
    "Debian 12); the report's browser test cannot run without it"
)


def recorded_config(bag: Path) -> Any:
    with Bag(bag) as opened:
        return opened.config


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    for name, args in SIMULATIONS.items():
        vib_twin("simulate", *args, "--out", str(root / name))
    return {name: root / name for name in SIMULATIONS}


@pytest.fixture(scope="module")
def analyses(bags: dict[str, Path]) -> dict[str, dict[str, Any]]:
    """``system.analyze`` of each bag, computed here independently of the report."""
    result = {}
    for name in ("cab_soft", "cab_stiff", "table", "yaw"):
        with Bag(bags[name]) as bag:
            assert bag.config is not None
            result[name] = get_system(str(bag.config["system"])).analyze(bag)
    return result


@pytest.fixture(scope="module")
def written(bags: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> ReportOutput:
    return report([bags[name] for name in RUNS], tmp_path_factory.mktemp("report"))


@pytest.fixture(scope="module")
def compared(bags: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> ReportOutput:
    return compare(bags["cab_soft"], bags["cab_stiff"], tmp_path_factory.mktemp("compare"))


class Cells(HTMLParser):
    """<td data-key=...> cells: (attributes, text); <img src> list."""

    def __init__(self) -> None:
        super().__init__()
        self.cells: list[tuple[dict[str, str], str]] = []
        self.images: list[str] = []
        self._open: dict[str, str] | None = None
        self._text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        if tag == "img":
            self.images.append(a["src"])
        if tag == "td" and "data-key" in a:
            self._open, self._text = a, []

    def handle_data(self, data: str) -> None:
        if self._open is not None:
            self._text.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag == "td" and self._open is not None:
            self.cells.append((self._open, "".join(self._text)))
            self._open = None


def parse(path: Path) -> Cells:
    cells = Cells()
    cells.feed(path.read_text(encoding="utf-8"))
    return cells


def cell(cells: Cells, key: str, **attrs: str) -> tuple[float | str, str]:
    found = [
        (a, text)
        for a, text in cells.cells
        if a["data-key"] == key and all(a.get(k) == v for k, v in attrs.items())
    ]
    assert len(found) == 1, f"{key} {attrs}: {len(found)} cells"
    a, text = found[0]
    try:
        return float(a["data-si"]), text
    except ValueError:
        return a["data-si"], text


def assert_shown(cells: Cells, key: str, expected: float, scale: float = 1.0) -> None:
    """The page's exact value equals ``expected``, shown to 4 significant digits."""
    si, text = cell(cells, key)
    assert si == expected, (key, si, expected)
    assert text == f"{expected * scale:.4g}", (key, text)


def page_of(written: ReportOutput, name: str) -> Path:
    return next(p for p in written.pages if p.name == f"{name}.html")


# --------------------------------------------------------------------------- files


def test_report_writes_a_page_per_run_an_index_and_real_pngs(written: ReportOutput) -> None:
    assert [p.name for p in written.pages] == [f"{n}.html" for n in RUNS] + ["index.html"]
    assert written.main.name == "index.html"
    index = written.main.read_text(encoding="utf-8")
    for name in RUNS:
        assert f'href="{name}.html"' in index
    for name in RUNS:
        images = parse(page_of(written, name)).images
        assert len(images) >= 2, name
        for src in images:
            assert "/" not in src, src  # relative, in the same directory
            png = written.main.parent / src
            assert png in written.figures
            assert png.stat().st_size > 20_000, png
            pixels = matplotlib.image.imread(png)
            assert pixels.shape[1] >= 800 and pixels.shape[0] >= 300, (png, pixels.shape)
            assert float(np.std(pixels[..., :3])) > 0.05, f"{png} looks blank"


def test_single_bag_report_has_no_index(bags: dict[str, Path], tmp_path: Path) -> None:
    pages = report([bags["cab_stiff"]], tmp_path / "one").pages
    assert [p.name for p in pages] == ["cab_stiff.html"]
    assert not (tmp_path / "one" / "index.html").exists()


# --------------------------------------------------------------------------- content


def test_cab_seat_page_shows_analyze_numbers_modes_and_config(
    bags: dict[str, Path], analyses: dict[str, dict[str, Any]], written: ReportOutput
) -> None:
    system = get_system("cab_seat")
    result = analyses["cab_soft"]
    path = page_of(written, "cab_soft")
    text = path.read_text(encoding="utf-8")
    cells = parse(path)
    assert "bumps_both_sides_4p4kmh" in text and "cab_seat" in text
    seat = result["topics"]["/seat/imu"]["linear_acceleration"]["z"]
    assert_shown(cells, "seat_total_power_0_50hz", seat["total_power_0_50hz"])
    iso = result["seat_vertical_iso2631"]
    for key in ("a_w", "vdv", "a8", "mtvv"):
        assert_shown(cells, key, iso[key])
    assert cell(cells, "verdict") == (iso["verdict"], iso["verdict"])
    vdv_8h, _ = cell(cells, "vdv_8h")
    assert vdv_8h == pytest.approx(iso["vdv"] * (8 * 3600 / 8.0) ** 0.25, rel=1e-3)
    assert "action 0.5 / limit 1.15" in text and "action 9.1 / limit 21" in text
    # modal table: the recorded parameters' modes against Table 2
    values = system.schema.validate(recorded_config(bags["cab_soft"])["parameters"], "t")
    for mode in system.modes(values):
        assert f"<td>{mode.frequency_hz:.3f}</td>" in text
    for ref in system.reference_modes():
        assert f"<td>{ref.frequency_hz:.3f}</td>" in text and ref.label in text
    assert "<td>rate_hz</td><td>400</td>" in text  # the recorded parameters


def test_isolation_table_page_shows_peaks_settling_and_vc(
    bags: dict[str, Path], analyses: dict[str, dict[str, Any]], written: ReportOutput
) -> None:
    result = analyses["table"]
    path = page_of(written, "table")
    cells = parse(path)
    assert "lcd_inspection_diagonal" in path.read_text(encoding="utf-8")
    assert_shown(cells, "peak_horizontal_m", result["peak_horizontal_m"], 1e6)
    assert_shown(cells, "peak_vertical_m", result["peak_vertical_m"], 1e6)
    assert result["settling_time_s"] is not None
    assert_shown(cells, "settling_time_s", result["settling_time_s"])
    for key in ("vc_class_during_move", "vc_class_after_settling"):
        assert cell(cells, key)[1] == result[key]
    assert "table_vc.png" in parse(path).images


def test_reflexion_joint_page_shows_tracking_forces_and_durability(
    bags: dict[str, Path], analyses: dict[str, dict[str, Any]], written: ReportOutput
) -> None:
    y = analyses["yaw"]["yaw_test"]
    path = page_of(written, "yaw")
    cells = parse(path)
    assert "yaw_test" in path.read_text(encoding="utf-8")
    assert_shown(cells, "tracking_rms_rad", y["tracking"]["rms_rad"])
    assert_shown(cells, "tracking_max_rad", y["tracking"]["max_rad"])
    for name in ("F_X", "F_Z"):
        assert_shown(cells, f"actuator_{name}_peak_n", y["actuator_force_n"][name]["peak"])
    for name, c in y["constraint_forces"].items():
        assert_shown(cells, f"constraint_{name}_peak", c["peak"])
    durability = y["durability"]
    assert_shown(
        cells, "del_actuator_F_Z_n", durability["actuator_F_Z_n"]["damage_equivalent_range"]
    )
    assert_shown(
        cells, "del_constraint_ball_z", y["constraint_forces"]["ball_z"]["damage_equivalent_range"]
    )
    assert_shown(cells, "yaw_amplitude_rad", y["yaw_amplitude_rad"], 180 / math.pi)
    assert cell(cells, "yaw_amplitude_rad")[1] == "10"  # the seed's 10 degrees
    assert "yaw_rainflow.png" in cells.images
    # modal table: each mode's kind; the slider's real eigenvalues by their time constants;
    # the paper's 3.8 Hz pitch mode in a row of its own (the model's pitch pair grows)
    text = path.read_text(encoding="utf-8")
    system = get_system("reflexion_joint")
    values = system.schema.validate(recorded_config(bags["yaw"])["parameters"], "t")
    for mode in system.modes(values):
        assert f"<td>{mode.kind.value}</td>" in text
        if mode.frequency_hz is None and mode.time_constant_s is not None:
            assert f"<td>{mode.time_constant_s:.4g}</td>" in text
    row = re.search(r"<tr><td></td><td>ball_pitch</td>.*?</tr>", text)
    assert row is not None and "coupled vertical/pitch" in row.group(0)


def test_compare_table_holds_the_deltas(
    bags: dict[str, Path], analyses: dict[str, dict[str, Any]], compared: ReportOutput
) -> None:
    a = analyses["cab_soft"]["seat_vertical_iso2631"]
    b = analyses["cab_stiff"]["seat_vertical_iso2631"]
    text = compared.main.read_text(encoding="utf-8")
    cells = parse(compared.main)
    assert "mount_stiffness" in text and "[8e+06]" in text  # what differs
    for key in ("a_w", "vdv", "a8"):
        assert cell(cells, key, **{"data-run": "A"})[0] == a[key]
        assert cell(cells, key, **{"data-run": "B"})[0] == b[key]
        d_abs, d_text = cell(cells, key, **{"data-delta": "abs"})
        assert d_abs == b[key] - a[key]
        assert d_text == f"{b[key] - a[key]:.4g}"
        d_pct, pct_text = cell(cells, key, **{"data-delta": "percent"})
        assert d_pct == pytest.approx(100 * (b[key] - a[key]) / a[key], rel=1e-12)
        assert pct_text == f"{d_pct:+.2f} %"
    assert abs(b["a_w"] - a["a_w"]) > 0  # two designs, two answers
    images = cells.images
    assert images == [p.name for p in compared.figures] and len(images) >= 2
    for png in compared.figures:
        assert png.stat().st_size > 20_000


# --------------------------------------------------------------------------- bad input


def test_bad_input_raises_naming_the_bag(bags: dict[str, Path], tmp_path: Path) -> None:
    with pytest.raises(AnalysisError, match=re.escape(str(bags["no_config"]))):
        report([bags["no_config"]], tmp_path / "x")
    with pytest.raises(AnalysisError, match="cab_seat run but bag .* is isolation_table"):
        compare(bags["cab_soft"], bags["table"], tmp_path / "y")
    missing = tmp_path / "nope"
    with pytest.raises(VibTwinError, match=re.escape(str(missing))):
        report([missing], tmp_path / "z")
    afile = tmp_path / "file"
    afile.write_text("")
    with pytest.raises(OutputPathError, match="not a directory"):
        report([bags["cab_soft"]], afile)


def test_commands_register_and_return_status(bags: dict[str, Path], tmp_path: Path) -> None:
    parser = argparse.ArgumentParser(prog="vib-twin")
    sub = parser.add_subparsers(dest="command", required=True)
    add_report_commands(sub)
    args = parser.parse_args(["report", str(bags["no_config"]), "--out", str(tmp_path)])
    with pytest.raises(VibTwinError, match="no /vib_twin/config"):
        args.func(args)
    args = parser.parse_args(["compare", "A", "B", "--out", str(tmp_path)])
    assert (args.bag_a, args.bag_b, args.out) == (Path("A"), Path("B"), tmp_path)
    with pytest.raises(SystemExit):
        parser.parse_args(["report", "--out", str(tmp_path)])  # no bag


# --------------------------------------------------------------------------- browser

CHECK_SCRIPT = """<script>
window.addEventListener('load', function () {
  var found = Array.from(document.images).map(function (img) {
    return {src: img.getAttribute('src'), complete: img.complete, width: img.naturalWidth};
  });
  var pre = document.createElement('pre');
  pre.id = 'image-check';
  pre.textContent = JSON.stringify(found);
  document.body.appendChild(pre);
});
</script>"""


def chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        pytest.fail(CHROMIUM_MISSING)
    return path


def browser(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            chromium(),
            "--headless",
            "--disable-gpu",
            "--no-sandbox",
            "--hide-scrollbars",
            "--virtual-time-budget=10000",
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )


def loaded_images(page: Path) -> list[dict[str, Any]]:
    """Open a copy of ``page`` (same directory: the relative links hold) with the check
    script; the DOM after load lists every image and its natural width."""
    probe = page.with_name(f"_probe_{page.name}")
    probe.write_text(
        page.read_text(encoding="utf-8").replace("</body>", CHECK_SCRIPT + "</body>"),
        encoding="utf-8",
    )
    try:
        done = browser("--dump-dom", probe.as_uri())
    finally:
        probe.unlink()
    match = re.search(r'<pre id="image-check">(.*?)</pre>', done.stdout, re.S)
    assert match, f"no image check in the DOM of {page}: {done.stderr[-2000:]}"
    found: list[dict[str, Any]] = json.loads(match.group(1).replace("&quot;", '"'))
    return found


def test_every_page_opens_in_chromium_without_missing_images(
    written: ReportOutput, compared: ReportOutput, tmp_path: Path
) -> None:
    chromium()  # fail first and clearly if the browser is missing
    pages = [*written.pages, compared.main]
    with ThreadPoolExecutor(max_workers=3) as pool:  # the browser mostly waits: overlap
        results = list(pool.map(loaded_images, pages))
    for page, found in zip(pages, results, strict=True):
        expected = parse(page).images
        assert [f["src"] for f in found] == expected, page
        broken = [f["src"] for f in found if not (f["complete"] and f["width"] > 0)]
        assert not broken, f"{page}: images not loaded: {broken}"
    # a screenshot for a human (kept out of git: under tmp_path)
    shot = tmp_path / "report.png"
    done = browser("--window-size=1200,2400", f"--screenshot={shot}", written.main.as_uri())
    assert shot.exists() and shot.stat().st_size > 10_000, done.stderr[-2000:]


def test_a_broken_image_is_detected(written: ReportOutput, tmp_path: Path) -> None:
    """The browser check is not vacuous: a page pointing at a missing PNG fails it."""
    chromium()
    page = written.main.parent / "_broken.html"
    page.write_text('<html><body><img src="no_such.png"></body></html>', encoding="utf-8")
    try:
        found = loaded_images(page)
    finally:
        page.unlink()
    assert found == [{"src": "no_such.png", "complete": True, "width": 0}]


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))

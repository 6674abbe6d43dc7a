"""The replay page, opened in a real headless browser (Debian's chromium driven by Playwright's
Python API; no browser download): no console errors, the slider moves the shown time and the
picture, a screenshot is saved.  Skipped locally when no browser is found; under CI it must run."""

from __future__ import annotations

import os
import re
import shutil

import numpy as np
import pytest

from genexplore.interfaces.replay import replay_data, write_replay
from tests.helpers.missions import tiny_trial

BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def browser_path() -> str | None:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.fixture(scope="module")
def log():
    log = tiny_trial()
    assert log.frames is not None and log.snapshots
    return log


@pytest.fixture(scope="module")
def page_factory():
    exe = browser_path()
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None
    missing = ("playwright is not installed" if sync_playwright is None else
               f"no browser found (looked for {', '.join(BROWSERS)}; apt-get install chromium)"
               if exe is None else None)
    if missing:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI must run the browser test: {missing}")
        pytest.skip(missing)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, headless=True,
                                    args=["--no-sandbox", "--disable-gpu"])
        yield browser.new_page
        browser.close()


@pytest.mark.slow
def test_page_in_headless_browser(page_factory, log, tmp_path):
    html = write_replay(log, tmp_path / "replay.html")
    text = html.read_text()
    assert "http://" not in text and "https://" not in text  # nothing fetched from the network
    page = page_factory(viewport={"width": 1150, "height": 800})
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: errors.append(f"request {r.url}")
            if not r.url.startswith(("file:", "data:", "blob:")) else None)
    page.goto(html.as_uri())
    page.wait_for_function("document.body.dataset.ready !== undefined", timeout=20_000)
    assert page.evaluate("document.body.dataset.ready") == "1", errors
    shown = page.inner_text("#time")
    assert shown == "t = 0.0 s"
    pixels = "(id) => { const c = document.getElementById(id); return Array.from(c.getContext('2d')" \
             ".getImageData(0, 0, c.width, c.height).data.filter((_, i) => i % 7 == 0)).join(','); }"
    before_map = page.evaluate(pixels, "map")
    before_curves = page.evaluate(pixels, "curves")
    last = len(log.trajectory_time_s) - 1
    page.eval_on_selector("#slider", f"(s) => {{ s.value = '{last}'; s.dispatchEvent(new Event('input')); }}")
    assert page.inner_text("#time") == f"t = {log.trajectory_time_s[-1]:.1f} s"
    assert page.evaluate(pixels, "map") != before_map
    assert page.evaluate(pixels, "curves") != before_curves  # the cursor moved
    # every layer draws something different at the end of the run
    seen = set()
    for layer in ("truth", "team", "pred", "entropy"):
        page.check(f'input[name="layer"][value="{layer}"]')
        seen.add(page.evaluate(pixels, "map"))
        if layer == "pred":
            assert re.fullmatch(r"prediction of [\d.]+ s", page.inner_text("#info"))
    assert len(seen) == 4
    page.check('input[name="layer"][value="team"]')
    # the play button advances the time
    page.eval_on_selector("#slider", "(s) => { s.value = '0'; s.dispatchEvent(new Event('input')); }")
    page.click("#play")
    page.wait_for_function("document.getElementById('time').textContent !== 't = 0.0 s'", timeout=10_000)
    page.click("#play")
    shot = page.screenshot(path=str(tmp_path / "replay.png"), full_page=True)
    assert len(shot) > 10_000 and (tmp_path / "replay.png").is_file()
    assert errors == []


def test_replay_data_round_trips(log):
    """The packed maps decode (XOR / modular sums, as the page does) to the logged frames."""
    header, blob = replay_data(log)
    buf = np.frombuffer(blob, dtype=np.uint8)

    def part(name):
        e = header["index"][name]
        return buf[e["offset"]:e["offset"] + e["length"]].reshape(e["shape"])

    cells = np.bitwise_xor.accumulate(part("cells"), axis=0)
    assert np.array_equal(cells, log.frames["cells"])
    ent = np.cumsum(part("entropy"), axis=0, dtype=np.uint8)
    levels = header["entropy_levels"] - 1
    assert np.abs(ent / levels - log.frames["entropy"] / 255.0).max() <= 0.5 / levels + 1e-6
    assert np.array_equal(part("truth"), log.truth)
    traj = np.frombuffer(blob[header["index"]["trajectory"]["offset"]:][:header["index"]["trajectory"]["length"]],
                         dtype=np.float32).reshape(log.trajectory_m.shape)
    assert np.array_equal(traj, log.trajectory_m)
    errs = np.bitwise_xor.accumulate(part("errors"), axis=0)
    assert errs.shape == (len(log.predictions["time_s"]),) + log.truth.shape
    assert set(np.unique(errs)) <= {0, 1, 2, 3, 4}
    assert header["prediction_time_s"] == pytest.approx(list(log.predictions["time_s"]))
    assert header["map_time_s"] == pytest.approx(list(log.frames["time_s"]))


def test_replay_cli(tmp_path, capsys, log):
    from genexplore.cli import main

    run_dir = log.save(tmp_path / "run")
    out = tmp_path / "page.html"
    assert main(["replay", str(run_dir), "--out", str(out)]) == 0, capsys.readouterr().err
    assert f"wrote {out}" in capsys.readouterr().out and out.stat().st_size > 1000
    assert main(["replay", str(tmp_path / "nope"), "--out", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing log.json" in err and not (tmp_path / "x.html").exists()


def test_the_prediction_layer_follows_the_run(log):
    """At every logged time the page shows the latest step's prediction, not the last snapshot's
    (a page showed the prediction of 122.5 s at 300 s beside the accuracy of 300 s)."""
    header, _ = replay_data(log)
    shown = header["prediction_time_s"]
    assert header["every_step_prediction"] and len(shown) > len(log.snapshots)
    assert shown[-1] > max(float(s["time_s"]) for s in log.snapshots.values())
    changed = list(log.predictions["time_s"])
    for t in log.series["time_s"]:
        k = int(np.searchsorted(shown, t + 1e-9)) - 1
        assert shown[k] == pytest.approx(max(c for c in changed if c <= t + 1e-9))

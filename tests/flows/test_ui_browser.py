"""The Prefect UI in a real browser (Debian's headless chromium through selenium and the system chromedriver):
a user starts the factory from its deployment's form and reruns one stage from another's, and sees each run
complete with its summary artifact; the store's HTML report opens in the same browser. Screenshots of every step
go to the test's temporary folder."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
import urllib.error
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from storage import list_artifacts, open_store
from storage.releases import list_releases
from tests.flows.served import Served, serve, wait_for

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is in the test extras: make install")
from selenium.common.exceptions import (  # noqa: E402
    NoSuchElementException,
    StaleElementReferenceException,
    WebDriverException,
)
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402
from selenium.webdriver.support.ui import Select  # noqa: E402

CHROMEDRIVER = "/usr/bin/chromedriver"  # Debian's chromium-driver (deploy/install-system-deps.sh): no downloads
RUN_TIMEOUT_S = 600
TERMINAL = ("Completed", "Failed", "Crashed", "Cancelled")


@pytest.fixture(scope="module")
def browser() -> Iterator[webdriver.Chrome]:
    if shutil.which("chromium") is None or not Path(CHROMEDRIVER).exists():
        pytest.skip("no chromium / chromium-driver installed (deploy/install-system-deps.sh installs them)")
    options = webdriver.ChromeOptions()
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,1200"):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})  # the pages' console, read by the tests
    try:
        driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    except WebDriverException as error:
        pytest.skip(f"headless chromium did not start: {error.msg}")
    driver.implicitly_wait(10)
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def ui(tmp_path_factory) -> Iterator[Served]:
    """The served deployments, with defaults the forms must override (preset local, a store nobody uses)."""
    tmp = tmp_path_factory.mktemp("served")
    with serve(tmp, "local", tmp / "unused-store") as served:
        yield served


def _retry(action: Callable[[], object], what: str) -> object:
    """The UI re-renders while it loads: retry ``action`` on elements that went stale or are not there yet."""
    def attempt() -> object:
        try:
            return action()
        except (StaleElementReferenceException, NoSuchElementException, IndexError):
            return None

    return wait_for(attempt, 20, what)


def _open_custom_run(driver: webdriver.Chrome, ui: Served, deployment: str) -> None:
    """Deployments page -> the deployment -> Run -> Custom run, until the form shows its run name."""
    driver.get(f"{ui.ui}/deployments")
    time.sleep(1)  # the community pop-up appears on the first visit
    for button in driver.find_elements(By.XPATH, "//button[normalize-space()='Skip']"):
        button.click()
    driver.find_element(By.LINK_TEXT, deployment).click()
    driver.find_element(By.XPATH, "//button[normalize-space()='Run']").click()
    driver.find_element(By.LINK_TEXT, "Custom run").click()
    _retry(lambda: driver.find_element(By.XPATH, "//input[@type='text']").get_attribute("value"), "the run form")


def _field(driver: webdriver.Chrome, label: str):
    """The first text box or choice (a ``Literal`` parameter) after the form's ``label`` (a flow parameter's name:
    the form shows one field per parameter)."""
    return driver.find_element(By.XPATH, f"//*[normalize-space(text())='{label} (Optional)']"
                                         "/following::*[self::textarea or self::select][1]")


def _fill(driver: webdriver.Chrome, label: str, value: str) -> None:
    box = _field(driver, label)
    if box.tag_name == "select":  # a choice: the form offers only the allowed values
        Select(box).select_by_value(value)
        return
    box.send_keys(Keys.CONTROL, "a")
    box.send_keys(Keys.DELETE)
    box.send_keys(value)


def _choose(driver: webdriver.Chrome, label: str, values: list[str]) -> None:
    """Pick exactly ``values`` in the multiple choice after ``label``."""
    choice = Select(_field(driver, label))
    assert {o.get_attribute("value") for o in choice.options} >= set(values)
    choice.deselect_all()
    for value in values:
        choice.select_by_value(value)


def _deployment_runs(ui: Served, deployment: str) -> set[str]:
    [record] = ui.post("deployments/filter", {"deployments": {"name": {"any_": [deployment]}}})
    runs = ui.post("flow_runs/filter", {"flow_runs": {"deployment_id": {"any_": [record["id"]]}}})
    return {run["id"] for run in runs}


def _poll(predicate: Callable[[], str | None], timeout_s: float) -> str | None:
    try:
        return wait_for(predicate, timeout_s, "")
    except TimeoutError:
        return None


def _submit_and_wait(driver: webdriver.Chrome, ui: Served, deployment: str, shots: Path, prefix: str) -> None:
    """Submit the form, find the run it created, and once the run has ended check its page shows it Completed.
    While it runs the browser waits on a blank page and the state is polled through the API: the run page redraws
    its graph with software WebGL, which took a core from the run (the factory then outlasted the timeout on two
    cores). The run is found as the deployment's run that was not there before the click, not by the name the form
    proposed (once, in CI, no run of that name appeared within 60 s; the page was not kept, so the cause is unknown):
    a click the form did not take is repeated once, and a form that never submits fails with the page's text."""
    before = _deployment_runs(ui, deployment)
    driver.save_screenshot(str(shots / f"{prefix}-1-form.png"))
    driver.find_element(By.XPATH, "//button[normalize-space()='Submit']").click()

    def created() -> str | None:  # through the API: the UI's toast with the run's link can pass before it is read
        return next(iter(_deployment_runs(ui, deployment) - before), None)

    run_id = _poll(created, 30)
    if run_id is None:  # a click the form did not take: it leaves the form once it has submitted
        driver.save_screenshot(str(shots / f"{prefix}-1-again.png"))
        for button in driver.find_elements(By.XPATH, "//button[normalize-space()='Submit']"):
            button.click()
        run_id = _poll(created, 60)
    if run_id is None:  # the page says why (a validation message); CI keeps no screenshot
        page = driver.find_element(By.TAG_NAME, "body").text[:2000]
        raise TimeoutError(f"no run of {deployment} came from its form; the page shows: {page}")
    driver.get("about:blank")
    link = f"{ui.ui}/runs/flow-run/{run_id}"

    def ended() -> str | None:
        state = ui.get(f"flow_runs/{run_id}")["state_name"]
        return state if state in TERMINAL else None

    wait_for(ended, RUN_TIMEOUT_S, f"the {deployment} run to finish", poll_s=5.0)
    driver.get(link)

    def shown_state() -> str | None:
        text = driver.find_element(By.CSS_SELECTOR, ".state-badge").text
        return text if text in TERMINAL else None

    state = _retry(shown_state, "the run page's final state")
    driver.save_screenshot(str(shots / f"{prefix}-2-finished.png"))
    assert state == "Completed"


def _leaf(text: str) -> str:
    """XPath of the innermost element showing exactly ``text``."""
    return f"//*[normalize-space()='{text}' and not(*[normalize-space()='{text}'])]"


def _open_artifact(driver: webdriver.Chrome, key: str) -> str:
    """The run's Artifacts tab -> the artifact ``key``; returns the page's text (the rendered markdown)."""
    _retry(lambda: driver.find_element(By.XPATH, _leaf("Artifacts")).click() or True, "the Artifacts tab")
    _retry(lambda: driver.find_element(By.XPATH, _leaf(key)).click() or True, f"the artifact {key}")

    def rendered() -> str | None:
        text = driver.find_element(By.TAG_NAME, "body").text
        return text if "Show raw data" in text else None

    return _retry(rendered, f"artifact {key} rendered")


@pytest.fixture(scope="module")
def factory_from_form(browser, ui, tmp_path_factory) -> tuple[Path, str]:
    """The factory started from its deployment form (preset smoke, a new store) until its run completes; returns
    the store and the text of the run's summary artifact as the UI shows it."""
    shots = tmp_path_factory.mktemp("factory")
    store = shots / "store"
    _open_custom_run(browser, ui, "factory")
    _fill(browser, "preset", "smoke")
    _fill(browser, "store", str(store))
    _submit_and_wait(browser, ui, "factory", shots, "factory")
    text = _open_artifact(browser, "factory-summary")
    browser.save_screenshot(str(shots / "factory-3-artifacts.png"))
    return store, text


# Its setup serves the deployments (up to 180 s) and runs a whole smoke factory from the form (RUN_TIMEOUT_S): 480 s
# of setup in a loaded run of the suite, too close to its 600 s per test.
@pytest.mark.timeout(1200)
def test_factory_started_from_the_deployment_form_completes_and_shows_its_summary(factory_from_form):
    store, text = factory_from_form
    assert "Released g1-force-smoke@v1" in text and "6 episodes" in text
    assert "opt2vla dataset pull g1-force-smoke@v1" in text
    [record] = list_releases(open_store(str(store)))
    assert record["name"] == "g1-force-smoke" and record["summary"]["episodes"] == 6


def test_the_stores_report_opens_in_the_browser_without_errors(browser, factory_from_form, tmp_path):
    store, _ = factory_from_form
    done = subprocess.run([sys.executable, "-m", "cli", "report", "--store", str(store), "--out",
                           str(tmp_path / "report")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    browser.get((tmp_path / "report" / "index.html").as_uri())
    browser.get_log("browser")  # drop what earlier pages logged
    browser.refresh()
    text = browser.find_element(By.TAG_NAME, "body").text
    for heading in ("TO reference libraries (3)", "Force-tracking controllers (3)", "Dataset releases (1)",
                    "VLA planners (3)", "g1-force-smoke@v1"):
        assert heading in text
    broken = browser.execute_script(
        "return Array.from(document.images).filter(i => !i.complete || i.naturalWidth === 0).map(i => i.src)")
    assert broken == [] and len(browser.find_elements(By.TAG_NAME, "img")) >= 3 + 3 + 1 + 2
    assert [e for e in browser.get_log("browser") if e["level"] == "SEVERE"] == []
    browser.save_screenshot(str(tmp_path / "report.png"))


def test_a_run_with_an_unknown_preset_is_refused_before_it_starts(browser, ui):
    """The form offers the presets as a choice; a request that names another (the API the form posts to) is refused
    by the server, and no run is created."""
    _open_custom_run(browser, ui, "factory")
    offered = [o.get_attribute("value") for o in Select(_field(browser, "preset")).options]
    assert {"smoke", "local", "bench", "paper"} <= set(offered) and "locl" not in offered
    [record] = ui.post("deployments/filter", {"deployments": {"name": {"any_": ["factory"]}}})
    before = _deployment_runs(ui, "factory")
    with pytest.raises(urllib.error.HTTPError) as refused:
        ui.post(f"deployments/{record['id']}/create_flow_run", {"parameters": {"preset": "locl"}})
    assert refused.value.code in (409, 422) and "locl" in refused.value.read().decode()
    assert _deployment_runs(ui, "factory") == before


def test_one_stage_rerun_from_its_form_runs_only_that_skill(browser, ui, tmp_path):
    store = tmp_path / "store"
    _open_custom_run(browser, ui, "to_generation")
    _choose(browser, "skills", ["wipe"])  # the skills are a multiple choice: keep wipe only
    _fill(browser, "preset", "smoke")
    _fill(browser, "store", str(store))
    _submit_and_wait(browser, ui, "to_generation", tmp_path, "to_generation")
    assert "wipe" in _open_artifact(browser, "to-library-wipe")
    assert [m["summary"]["skill"] for m in list_artifacts(open_store(str(store)), "to_generation")] == ["wipe"]

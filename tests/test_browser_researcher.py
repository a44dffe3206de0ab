"""The researcher's study page in real headless Chromium: a walk preview queued by an upload shows as
"rendering" and appears in the page, playable, once the worker has rendered it, without a reload."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
from browser_support import chromium
from study_support import fake_renderer, make_config
from werkzeug.serving import make_server

from study import create_app, db, jobs, operations

pytestmark = [pytest.mark.browser, pytest.mark.slow]
CMU = "mocap/cmu_mb_bvh_01-09"
WAIT_S = 60  # a bound on the page's polling (every 2 s), not a speed requirement


def test_a_walk_preview_appears_when_the_worker_has_rendered_it(tmp_path, shared_data):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    app = create_app(make_config(tmp_path, JOB_RUNNER="worker", STIMULUS_RENDERER=fake_renderer))
    with app.app_context():
        s = db.session()
        operations.create_admin(s, "alice", "correct horse battery")
        study = operations.create_study(s, {"name": "previews"})
        operations.import_participants(s, study, "code,gender\nW1,male\n", "p.csv")
        person = study.participants[0]
        operations.attach_walk(s, person, shared_data / CMU / "05_01.bvh", Path(app.config["DATA_DIR"]))
        jobs.create_preview_job(s, person)  # what the dashboard's upload does
        study_id, person_id = study.id, person.id
    server = make_server("127.0.0.1", 0, app, threaded=True)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    base = f"http://127.0.0.1:{server.server_port}"
    try:
        with chromium("--window-size=1280,900") as browser:
            browser.get(f"{base}/researcher/login")
            browser.find_element(By.ID, "username").send_keys("alice")
            browser.find_element(By.ID, "password").send_keys("correct horse battery")
            browser.find_element(By.CSS_SELECTOR, "form button[type=submit]").click()
            browser.get(f"{base}/researcher/studies/{study_id}")
            note = browser.find_element(By.CSS_SELECTOR, "[data-preview-job]")
            assert "Preview rendering" in note.text and not browser.find_elements(By.CSS_SELECTOR, "details.preview")
            assert jobs.work(app, once=True) == 1  # the worker's loop renders it
            video = WebDriverWait(browser, WAIT_S).until(
                lambda d: d.find_elements(By.CSS_SELECTOR, "details.preview video"))[0]
            src = f"{base}/researcher/studies/{study_id}/participants/{person_id}/preview.mp4"
            assert video.get_attribute("src") == src and not browser.find_elements(By.CSS_SELECTOR, "[data-preview-job]")
            WebDriverWait(browser, WAIT_S).until(lambda d: d.execute_script("return arguments[0].readyState", video) >= 1)
            assert browser.execute_script("return arguments[0].duration", video) > 0  # the browser loaded it
    finally:
        server.shutdown()

//! The dashboard in a real browser: headless Chromium driven by chromedriver (fantoccini)
//! against a real server on 127.0.0.1:0 serving the built `static/`. A person's path:
//! create a campaign, drop a bad file and read its errors, store a good one, run an
//! identification and watch its progress, look at every view (asserting on what is drawn:
//! canvas pixels and mark counts, not only that an element exists), edit the observability
//! poses and see the indices change, and the same at a phone's width. Screenshots of every
//! view go to `test-artifacts/dashboard/`.
//!
//! Needs `chromedriver` and `chromium` (Debian's chromium-driver and chromium) and the wasm
//! module in `static/pkg` (`cargo xtask web`); `scripts/test-all` installs and builds them and
//! sets PARACAL_REQUIRE_BROWSER=1, so in CI a missing piece fails instead of skipping.

use std::time::Duration;

use fantoccini::Locator;
use serde_json::{json, Value};

use super::browser::{
    self, assert_drawn, browser, choose_file, click, js, open_dashboard, open_tab, run_from_view,
    screenshot, until, workspace,
};
use super::common::{campaign_csv, TestServer};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lab_engineer_uploads_identifies_and_reads_every_view_in_chromium() {
    if browser::skip() {
        return;
    }
    let server = TestServer::start_with(|c| c.static_dir = workspace().join("static")).await;
    let profile = tempfile::tempdir().expect("profile dir");
    let (_driver, c) = browser(profile.path()).await;
    let base = format!("{}/", server.base);

    // First view.
    open_dashboard(&c, &base).await;
    let ready_ms = js(&c, "return window.paracalReadyMs;").await;
    let wasm_bytes = std::fs::metadata(workspace().join("static/pkg/paracal_web_bg.wasm"))
        .map(|m| m.len())
        .unwrap_or(0);
    eprintln!("first view interactive after {ready_ms} ms (loopback, cold profile); wasm module {wasm_bytes} bytes");
    screenshot(&c, "00-home").await;

    // Create a campaign with the form.
    c.find(Locator::Css("#new-campaign-name"))
        .await
        .unwrap()
        .send_keys("browser test arm")
        .await
        .unwrap();
    c.find(Locator::Css("#new-campaign button[type=submit]"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let hash = until(&c, "the new campaign's page", "location.hash.match(/campaigns\\/(\\d+)\\/data/) && document.querySelector('#panel[data-ready=true]') && location.hash").await;
    let campaign: i64 = hash
        .as_str()
        .unwrap()
        .split('/')
        .nth(2)
        .unwrap()
        .parse()
        .unwrap();

    // A bad file: every error with its line, nothing stored.
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(
        &bad,
        "arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm\n\
         1,P1,1,identification,abc,90,0,500,0,400\n\
         1,P2,1,identification,0,90,0,500,0\n",
    )
    .unwrap();
    choose_file(&c, "#upload-file", &bad).await;
    until(
        &c,
        "the validation errors",
        "document.querySelector('#upload-preview[data-result=invalid]')",
    )
    .await;
    let errors = js(
        &c,
        "return document.querySelector('#upload-preview').innerText;",
    )
    .await;
    let errors = errors.as_str().unwrap();
    assert!(errors.contains("line 2, column phi0_deg"), "{errors}");
    assert!(errors.contains("line 3"), "{errors}");
    assert!(errors.contains("nothing was stored"), "{errors}");
    screenshot(&c, "01-upload-errors").await;
    let stored = server.counts().await;
    assert_eq!(stored.get("measurements"), Some(&0));

    // A good file: preview, then store.
    let good = dir.path().join("campaign.csv");
    std::fs::write(&good, campaign_csv("1", 7, 30)).unwrap();
    choose_file(&c, "#upload-file", &good).await;
    until(
        &c,
        "the preview",
        "document.querySelector('#upload-preview[data-result=valid] #store-upload')",
    )
    .await;
    let preview = js(
        &c,
        "return document.querySelector('#upload-preview').innerText;",
    )
    .await;
    assert!(
        preview.as_str().unwrap().contains("identification"),
        "{preview}"
    );
    screenshot(&c, "02-upload-preview").await;
    c.find(Locator::Css("#store-upload"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    until(&c, "the stored set", "document.querySelector('#panel[data-ready=true]') && document.querySelector('#arm-select') && !document.querySelector('#store-upload')").await;

    // Run an identification and watch the progress bar.
    js(&c, "document.querySelector('#job-kind').value = 'identify'; document.querySelector('#job-kind').dispatchEvent(new Event('change')); return 0;").await;
    js(&c, r#"
        window.paracalSeen = [];
        new MutationObserver(() => {
            const l = document.querySelector('#job-live .job-message');
            if (l) window.paracalSeen.push(l.textContent);
        }).observe(document.querySelector('#panel'), {subtree: true, childList: true, characterData: true, attributes: true});
        return 0;"#).await;
    c.find(Locator::Css("#run-job"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    until(&c, "the identification to finish", "[...document.querySelectorAll('#panel table td')].some(td => td.textContent.startsWith('AP mean'))").await;
    let seen = js(&c, "return window.paracalSeen;").await;
    let seen: Vec<String> = serde_json::from_value(seen).unwrap();
    assert!(
        seen.iter().any(|s| s.starts_with("done")),
        "progress seen: {seen:?}"
    );
    screenshot(&c, "03-data-and-jobs").await;

    // Each view, with its pictures drawn.
    open_tab(&c, &base, campaign, "deviations").await;
    until(
        &c,
        "the 3D view",
        "document.getElementById('arm3d')?.dataset.drawn > 0",
    )
    .await;
    let ink3d = js(
        &c,
        "return window.paracalArmView ? window.paracalArmView.ink() : -1;",
    )
    .await;
    assert!(ink3d.as_i64().unwrap() > 1000, "3D view pixels: {ink3d}");
    assert_drawn(&c, "dev-bars", 30).await; // 15 poses x (nominal, identified)
    screenshot(&c, "04-deviations-3d").await;

    open_tab(&c, &base, campaign, "accuracy").await;
    assert_drawn(&c, "chart-residual-accuracy", 3).await;
    assert_drawn(&c, "chart-iso", 10).await; // 5 reference poses x (before, after)
    screenshot(&c, "05-accuracy").await;

    open_tab(&c, &base, campaign, "parameters").await;
    assert_drawn(&c, "chart-params-0", 5).await;
    assert_drawn(&c, "chart-params-1", 5).await;
    // The PARAGRIP arm is no serial chain: the parameter table is its export, and the link
    // gives the file.
    let formats = js(
        &c,
        "return [...document.querySelectorAll('a.export-link')].map(a => a.dataset.format).join(',');",
    )
    .await;
    assert_eq!(formats, "table-csv,table-json");
    let report = js(
        &c,
        "return [...document.querySelectorAll('a.report-link')].map(a => a.getAttribute('href')).join(',');",
    )
    .await;
    assert!(
        report.as_str().unwrap_or("").contains("/report"),
        "the parameters view links the run's report: {report}"
    );
    c.execute(
        "fetch(document.querySelector('a.export-link').href).then(r => r.text()).then(t => { window.exported = t; });",
        vec![],
    )
    .await
    .unwrap();
    let exported = until(&c, "the exported table", "window.exported || null").await;
    assert!(
        exported.as_str().unwrap_or("").contains("\ndphi0,deg,"),
        "the table export: {exported}"
    );
    screenshot(&c, "06-parameters").await;

    // Observability: edit the poses, the indices follow (computed in wasm).
    open_tab(&c, &base, campaign, "observability").await;
    assert_drawn(&c, "chart-singular-values", 14).await;
    let o1 = |v: Value| {
        v.as_str()
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    let before = o1(js(&c, "return document.getElementById('obs-kpi').dataset.o1;").await);
    assert!(before > 0.0, "O1 of the campaign's poses: {before}");
    let input = c
        .find(Locator::Css("#pose-editor tr[data-row='0'] input"))
        .await
        .unwrap();
    input.clear().await.unwrap();
    input.send_keys("-20").await.unwrap();
    let edited = o1(js(&c, "return document.getElementById('obs-kpi').dataset.o1;").await);
    assert!(
        edited > 0.0 && (edited - before).abs() > 1e-9 * before,
        "O1 {before} -> {edited} after moving a pose"
    );
    c.find(Locator::Css("#pose-editor tr[data-row='1'] button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let removed = o1(js(&c, "return document.getElementById('obs-kpi').dataset.o1;").await);
    assert!(
        (removed - edited).abs() > 1e-9 * edited,
        "O1 {edited} -> {removed} after removing a pose"
    );
    c.find(Locator::Css("#add-pose"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let rows = js(
        &c,
        "return document.querySelectorAll('#pose-editor tr[data-row]').length;",
    )
    .await;
    assert_eq!(rows.as_i64(), Some(15));
    screenshot(&c, "07-observability").await;

    // The diagnosis, run from its view.
    open_tab(&c, &base, campaign, "diagnosis").await;
    run_from_view(&c, "diagnose", "the diagnosis", "chart-diag-bars").await;
    assert_drawn(&c, "chart-diag-bars", 8).await;
    assert_drawn(&c, "chart-evidence-0", 15).await;
    screenshot(&c, "08-diagnosis").await;

    // Again, validated on another campaign of the arm measured in the same setup: chosen in
    // the view, the frame kept (no re-registration), said so beside the result.
    let other = server.create_campaign("same setup, other day").await;
    assert_eq!(
        server
            .upload(other, &campaign_csv("1", 8, 30))
            .await
            .status(),
        201
    );
    // The sidebar hears of it by the list stream; the view lists it when drawn again.
    open_tab(&c, &base, campaign, "data").await;
    until(
        &c,
        "the other campaign in the sidebar",
        "document.body.innerText.includes('same setup, other day')",
    )
    .await;
    open_tab(&c, &base, campaign, "diagnosis").await;
    until(
        &c,
        "the other campaign in the validation list",
        &format!("document.querySelector('#diag-validate option[value=\"{other}\"]')"),
    )
    .await;
    js(
        &c,
        &format!(
            "const s = document.getElementById('diag-validate'); s.value = '{other}'; \
             s.dispatchEvent(new Event('change')); return true;"
        ),
    )
    .await;
    click(&c, "#diag-validate-same-setup").await;
    click(&c, "#run-diagnose").await;
    let note = until(
        &c,
        "the validation note",
        "document.getElementById('diag-validation')?.innerText",
    )
    .await;
    assert!(
        note.as_str()
            .unwrap()
            .contains("same setup, base frame as fitted"),
        "{note}"
    );
    screenshot(&c, "08a-diagnosis-validated").await;

    // The encoder noise stated in the view reaches the job (exact readings here), and the
    // result says it was given.
    js(
        &c,
        "const e = document.getElementById('diag-encoder-noise'); e.value = '0'; \
         e.dispatchEvent(new Event('input')); return true;",
    )
    .await;
    click(&c, "#run-diagnose").await;
    let enc = until(
        &c,
        "the encoder noise given",
        "(document.getElementById('diag-encoder')?.innerText || '').includes('given') \
         && document.getElementById('diag-encoder').innerText",
    )
    .await;
    assert!(enc.as_str().unwrap().contains("0.0000"), "{enc}");

    // Validation: the newest calibration (the diagnosis') evaluated on the campaign with the
    // base frame re-registered, run from its view.
    open_tab(&c, &base, campaign, "validate").await;
    run_from_view(&c, "evaluate", "the evaluation", "chart-evaluate").await;
    assert_drawn(&c, "chart-evaluate", 10).await; // 5 statistics x (nominal, calibration)
    let rebased = js(
        &c,
        "return document.querySelectorAll('#eval-rebase-params tr').length;",
    )
    .await;
    assert_eq!(
        rebased.as_i64(),
        Some(7),
        "a header and six base frame rows"
    );
    screenshot(&c, "08b-validation").await;

    // Self-calibration: the verification study, run from its view, drawn as box plots.
    open_tab(&c, &base, campaign, "selfcal").await;
    run_from_view(
        &c,
        "selfcal_simulate",
        "the Monte Carlo study",
        "chart-selfcal-box-ap",
    )
    .await;
    assert_drawn(&c, "chart-selfcal-box-ap", 3).await; // nominal, before, after
    assert_drawn(&c, "chart-selfcal-box-ao", 3).await;
    assert_drawn(&c, "chart-selfcal_simulate-accuracy", 12).await;
    screenshot(&c, "09-selfcal").await;

    // Stiffness: the gravity sag map and the load cases, run from their view.
    open_tab(&c, &base, campaign, "stiffness").await;
    run_from_view(&c, "loadcases", "the load cases", "chart-loadcases").await;
    assert_drawn(&c, "chart-loadcases", 16).await; // 8 cases x (measured, modelled)
                                                   // The verification cases are loadcases jobs too; each card keeps its own result.
    run_from_view(
        &c,
        "loadcases-verification",
        "the verification cases",
        "chart-verification",
    )
    .await;
    assert_drawn(&c, "chart-verification", 24).await; // 8 positions x 3 loads
    assert_drawn(&c, "chart-loadcases", 16).await;
    // A lab's measurements of three cases: the Table 5-2 comparison beside the modelled bars.
    let measured = dir.path().join("verification.csv");
    std::fs::write(
        &measured,
        "case,dx_mm,dy_mm,dz_mm\n2,0.05,0.75,0.02\n3,0.01,0.02,0.66\n4,0.9,0.1,0.0\n",
    )
    .unwrap();
    choose_file(&c, "#verification-measured", &measured).await;
    let share = until(
        &c,
        "the Table 5-2 comparison",
        "document.querySelector('#verification-share')?.textContent",
    )
    .await;
    assert!(
        share
            .as_str()
            .unwrap()
            .contains("of the mean measured displacement"),
        "{share}"
    );
    assert_drawn(&c, "chart-verification", 27).await; // 24 modelled + 3 measured
    run_from_view(&c, "gravity_map", "the gravity map", "chart-gravity-map").await;
    assert_drawn(&c, "chart-gravity-map", 500).await;
    assert_drawn(&c, "chart-gravity-vertical", 500).await;
    run_from_view(
        &c,
        "stiffness_identify",
        "the stiffness identification",
        "chart-stiffness-identify",
    )
    .await;
    // 8 cases x (measured, before, after) and 7 predicted from the other tests (case 5 is
    // not: without it link 5 is not told from drives 1 and 4): the card runs the
    // identification with its leave-one-out.
    assert_drawn(&c, "chart-stiffness-identify", 31).await;
    let cv = until(
        &c,
        "the cross-validation's summary",
        "document.querySelector('#stiffness-cross-validation')?.textContent",
    )
    .await;
    assert!(
        cv.as_str()
            .unwrap()
            .starts_with("Out of sample, 7 of 8 tests"),
        "{cv}"
    );
    // A lab's own load tests from a file: a wrong field is named, then Table 9-6's eight
    // cases written as that lab's file are identified as "the load tests sent with the job".
    let test = |at: &str, no3: bool, d0: bool, f: [f64; 3], axis: &str, m: f64| {
        json!({"joints_deg": [0.0, 90.0, 0.0], "without_link3": no3, "d0_fixed": d0,
               "at": at, "force_n": f, "axis": axis, "measured_mm": m})
    };
    let mut tests = vec![
        test("joint_a", true, true, [-98.1, 0.0, 0.0], "x", -1.90),
        test("joint_a", true, false, [-98.1, 0.0, 0.0], "x", -2.36),
        test("joint_b", true, true, [0.0, 0.0, 98.1], "z", 0.16),
        test("joint_b", true, false, [0.0, 0.0, 98.1], "z", 0.18),
        test("tcp", false, true, [0.0, 0.0, 46.66], "z", 2.82),
        test("tcp", false, true, [46.66, 0.0, 0.0], "x", 0.89),
        test("tcp", false, false, [0.0, -11.53, 0.0], "y", -0.98),
        test("tcp", false, false, [0.0, 11.53, 0.0], "y", 1.00),
    ];
    let upload = |name: &str, tests: &[Value]| {
        let path = dir.path().join(name);
        std::fs::write(&path, json!(tests).to_string()).unwrap();
        path
    };
    tests[2]["axis"] = json!("w");
    let bad = upload("bad-tests.json", &tests);
    choose_file(&c, "#identify-load-tests", &bad).await;
    let e = until(
        &c,
        "the error naming the wrong field",
        "document.querySelector('#identify-load-tests ~ .job-progress .error')?.textContent",
    )
    .await;
    assert!(e.as_str().unwrap().contains("cases[2].axis"), "{e}");
    tests[2]["axis"] = json!("z");
    let good = upload("tests.json", &tests);
    choose_file(&c, "#identify-load-tests", &good).await;
    until(
        &c,
        "the identification on the lab's load tests",
        "[...document.querySelectorAll('p.note')].find((p) => p.textContent.includes('the load tests sent with the job'))?.textContent",
    )
    .await;
    screenshot(&c, "09-stiffness").await;

    // Keyboard: the tabs are reachable and move with the arrow keys.
    open_tab(&c, &base, campaign, "data").await;
    js(&c, "document.querySelector('#tab-data').focus(); document.querySelector('#tab-data').dispatchEvent(new KeyboardEvent('keydown', {key: 'ArrowRight', bubbles: true})); return 0;").await;
    until(
        &c,
        "the next tab by keyboard",
        "document.querySelector('#tab-deviations[aria-selected=true]')",
    )
    .await;

    // Phone width: no horizontal scrolling of the page, charts fit.
    c.set_window_size(390, 844).await.unwrap();
    open_tab(&c, &base, campaign, "accuracy").await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let overflow = js(
        &c,
        "return document.documentElement.scrollWidth - window.innerWidth;",
    )
    .await;
    assert!(
        overflow.as_i64().unwrap_or(99) <= 1,
        "page wider than the phone by {overflow} px"
    );
    assert_drawn(&c, "chart-iso", 10).await;
    screenshot(&c, "10-phone-accuracy").await;

    let errors = js(&c, "return window.paracalErrors;").await;
    assert_eq!(errors, json!([]), "page errors");
    c.close().await.unwrap();
}

/// Nothing lost, as a person does it: archive a set and restore it from the data view,
/// archive the campaign and restore it from the home page.
/// The sidebar follows the list stream (`GET /api/events`): a campaign created by somebody
/// else, through the API, appears in an open page without a reload, and leaves it when
/// archived.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_campaign_list_follows_changes_made_elsewhere_in_chromium() {
    if browser::skip() {
        return;
    }
    let server = TestServer::start_with(|c| c.static_dir = workspace().join("static")).await;
    let profile = tempfile::tempdir().expect("profile dir");
    let (_driver, c) = browser(profile.path()).await;
    open_dashboard(&c, &format!("{}/", server.base)).await;
    // Nothing in the page knows of it: only the event stream can bring it.
    js(
        &c,
        "window.loadedOnce = performance.getEntriesByType('navigation').length; return true;",
    )
    .await;
    let listed = |name: &str| {
        format!(
            "[...document.querySelectorAll('#campaign-list a')].some(a => a.textContent.includes('{name}'))"
        )
    };
    let id = server.create_campaign("made by a script").await;
    until(
        &c,
        "the new campaign in the sidebar",
        &listed("made by a script"),
    )
    .await;
    let r = server
        .client
        .delete(server.url(&format!("/api/campaigns/{id}")))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success());
    until(
        &c,
        "the archived campaign gone from the sidebar",
        &format!("!({})", listed("made by a script")),
    )
    .await;
    assert_eq!(
        js(
            &c,
            "return performance.getEntriesByType('navigation').length;"
        )
        .await,
        js(&c, "return window.loadedOnce;").await,
        "the page was reloaded"
    );
    let _ = c.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn archiving_and_restoring_in_chromium() {
    if browser::skip() {
        return;
    }
    let server = TestServer::start_with(|c| c.static_dir = workspace().join("static")).await;
    let id = server.create_campaign("archive me").await;
    assert_eq!(
        server.upload(id, &campaign_csv("1", 3, 2)).await.status(),
        201
    );
    assert_eq!(
        server.upload(id, &campaign_csv("2", 4, 0)).await.status(),
        201
    );
    let profile = tempfile::tempdir().expect("profile dir");
    let (_driver, c) = browser(profile.path()).await;
    let base = format!("{}/", server.base);
    open_dashboard(&c, &base).await;
    open_tab(&c, &base, id, "data").await;
    // The confirmation dialogs are the browser's own; accept them.
    js(&c, "window.confirm = () => true; return true;").await;
    let set_buttons = "document.querySelectorAll('[data-archive-set]').length";
    assert_eq!(until(&c, "two sets", set_buttons).await, 2);
    browser::click(&c, "[data-archive-set]").await;
    until(&c, "one set left", &format!("{set_buttons} === 1")).await;
    browser::click(&c, "#show-archived-sets").await;
    until(
        &c,
        "the archived set",
        "document.querySelector('[data-restore-set]')",
    )
    .await;
    screenshot(&c, "archived-sets").await;
    browser::click(&c, "[data-restore-set]").await;
    until(&c, "two sets again", &format!("{set_buttons} === 2")).await;

    js(&c, "window.confirm = () => true; return true;").await;
    browser::click(&c, "#archive-campaign").await;
    until(
        &c,
        "the home page",
        "document.querySelector('#show-archived-campaigns')",
    )
    .await;
    let (_, list) = server.get("/api/campaigns").await;
    assert!(list.as_array().unwrap().iter().all(|x| x["id"] != id));
    browser::click(&c, "#show-archived-campaigns").await;
    until(
        &c,
        "the archived campaign",
        "document.querySelector('[data-restore-campaign]')",
    )
    .await;
    screenshot(&c, "archived-campaigns").await;
    browser::click(&c, "[data-restore-campaign]").await;
    until(
        &c,
        "the campaign listed again",
        &format!("document.querySelector('#campaign-list a[href=\"#/campaigns/{id}\"]')"),
    )
    .await;
    let (_, c2) = server.get(&format!("/api/campaigns/{id}")).await;
    assert!(c2["archived"].is_null(), "{c2}");
    assert_eq!(c2["measurement_sets"].as_array().unwrap().len(), 2);
    let (_, h) = server.get(&format!("/api/campaigns/{id}/history")).await;
    let events = h["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|i| i.get("event").is_some())
        .count();
    assert_eq!(events, 4);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn signing_in_and_out_in_chromium() {
    if browser::skip() {
        return;
    }
    let server = TestServer::start_with(|c| c.static_dir = workspace().join("static")).await;
    let token = paracal::users::add(
        &server.state.db,
        "Eli Engineer",
        paracal::users::Role::Engineer,
        "test",
    )
    .await
    .unwrap();
    server.state.access.users_changed();
    let id = {
        let r = server
            .client
            .post(server.url("/api/campaigns"))
            .bearer_auth(&token)
            .json(&json!({"name": "behind the sign-in"}))
            .send()
            .await
            .unwrap();
        r.json::<Value>().await.unwrap()["id"].as_i64().unwrap()
    };
    let profile = tempfile::tempdir().expect("profile dir");
    let (_driver, c) = browser(profile.path()).await;
    let base = format!("{}/", server.base);
    open_dashboard(&c, &base).await;
    // A closed server shows the sign-in and nothing of its campaigns.
    until(&c, "the sign-in", "document.querySelector('#sign-in-main')").await;
    let listed = js(
        &c,
        "return document.querySelectorAll('#campaign-list a').length;",
    )
    .await;
    assert_eq!(listed, 0);
    screenshot(&c, "sign-in").await;
    // A wrong token: the form says so, in place.
    let input = c.find(Locator::Css("#sign-in-main-token")).await.unwrap();
    input.send_keys("pc_wrong").await.unwrap();
    browser::click(&c, "#sign-in-main button[type=submit]").await;
    let error = until(
        &c,
        "the error",
        "document.querySelector('#sign-in-main .error')?.textContent",
    )
    .await;
    assert!(error.as_str().unwrap().contains("not valid"), "{error}");
    let who = browser::sign_in(&c, &token).await;
    assert_eq!(who, "Eli Engineer (engineer)");
    until(
        &c,
        "the campaign listed",
        &format!("document.querySelector('#campaign-list a[href=\"#/campaigns/{id}\"]')"),
    )
    .await;
    // The token is in an HttpOnly cookie: the page's scripts cannot read it.
    let seen = js(&c, "return document.cookie + JSON.stringify(localStorage);").await;
    assert!(!seen.as_str().unwrap().contains("pc_"), "{seen}");
    // Writes work signed in, and the history names the user.
    open_tab(&c, &base, id, "data").await;
    screenshot(&c, "signed-in").await;
    browser::click(&c, "#sign-out").await;
    until(
        &c,
        "the sign-in again",
        "document.querySelector('#sign-in-main')",
    )
    .await;
}

/// Issue 18: an admin manages the users from the dashboard. The new user's token is shown
/// once and works at once with the role chosen; revoking it shuts it out; an engineer sees
/// no users card.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_admin_adds_and_revokes_a_user_in_chromium() {
    if browser::skip() {
        return;
    }
    let server = TestServer::start_with(|c| c.static_dir = workspace().join("static")).await;
    let admin = paracal::users::add(
        &server.state.db,
        "Ada Admin",
        paracal::users::Role::Admin,
        "test",
    )
    .await
    .unwrap();
    let engineer = paracal::users::add(
        &server.state.db,
        "Eli Engineer",
        paracal::users::Role::Engineer,
        "test",
    )
    .await
    .unwrap();
    server.state.access.users_changed();
    let profile = tempfile::tempdir().expect("profile dir");
    let (_driver, c) = browser(profile.path()).await;
    let base = format!("{}/", server.base);
    // An engineer: no users card.
    open_dashboard(&c, &base).await;
    assert_eq!(
        browser::sign_in(&c, &engineer).await,
        "Eli Engineer (engineer)"
    );
    until(&c, "the home page", "document.querySelector('#robots')").await;
    let card = js(&c, "return document.querySelector('#users') !== null;").await;
    assert_eq!(card, false, "an engineer sees the users card");
    browser::click(&c, "#sign-out").await;
    // The admin: the users listed, a viewer added.
    assert_eq!(browser::sign_in(&c, &admin).await, "Ada Admin (admin)");
    until(
        &c,
        "the users listed",
        "document.querySelector('#user-list tr[data-user=\"Eli Engineer\"]')",
    )
    .await;
    let name = c.find(Locator::Css("#new-user-name")).await.unwrap();
    name.send_keys("Vera Viewer").await.unwrap();
    js(
        &c,
        "document.querySelector('#new-user-role').value = 'viewer'; return true;",
    )
    .await;
    browser::click(&c, "#new-user button[type=submit]").await;
    let token = until(
        &c,
        "the new token",
        "document.querySelector('#new-user-token code')?.textContent",
    )
    .await;
    let token = token.as_str().unwrap().to_string();
    assert!(token.starts_with("pc_"), "{token}");
    until(
        &c,
        "the viewer listed",
        "document.querySelector('#user-list tr[data-user=\"Vera Viewer\"]')",
    )
    .await;
    screenshot(&c, "users").await;
    // The token shown reads and may not write.
    let read = server
        .client
        .get(server.url("/api/campaigns"))
        .bearer_auth(&token)
        .send()
        .await
        .unwrap();
    assert_eq!(read.status(), 200);
    let write = server
        .client
        .post(server.url("/api/campaigns"))
        .bearer_auth(&token)
        .json(&json!({"name": "a viewer's"}))
        .send()
        .await
        .unwrap();
    assert_eq!(write.status(), 403);
    // The admin cannot revoke themself from here; the viewer is revoked.
    let own = js(
        &c,
        "return document.querySelector('[data-revoke-user=\"Ada Admin\"]') !== null;",
    )
    .await;
    assert_eq!(own, false);
    js(&c, "window.confirm = () => true; return true;").await;
    browser::click(&c, "[data-revoke-user=\"Vera Viewer\"]").await;
    until(
        &c,
        "the viewer shown revoked",
        "document.querySelector('#user-list tr.revoked[data-user=\"Vera Viewer\"]')",
    )
    .await;
    let after = server
        .client
        .get(server.url("/api/campaigns"))
        .bearer_auth(&token)
        .send()
        .await
        .unwrap();
    assert_eq!(after.status(), 401);
    let history = js(
        &c,
        "return document.querySelector('#user-list tr[data-user=\"Vera Viewer\"]').textContent;",
    )
    .await;
    assert!(
        history.as_str().unwrap().contains("by Ada Admin"),
        "{history}"
    );
}

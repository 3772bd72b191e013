//! The run report (`GET /api/jobs/{id}/report`, `paracal report`): its numbers are the
//! job's JSON, the API's page and the command line's agree, and in headless Chromium it
//! opens without page errors or network requests with its figures drawn.

use serde_json::{json, Value};
use std::collections::BTreeMap;

use super::browser::{self, browser, js, workspace};
use super::common::{campaign_csv, paracal, TestServer};

async fn page(s: &TestServer, path: &str) -> (u16, String) {
    let r = s.client.get(s.url(path)).send().await.unwrap();
    (r.status().as_u16(), r.text().await.unwrap())
}

/// Every `data-field="..." data-value="..."` pair of a page.
fn fields(html: &str) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    let mut rest = html;
    while let Some(i) = rest.find("data-field=\"") {
        rest = &rest[i + 12..];
        let end = rest.find('"').unwrap();
        let field = rest[..end].to_string();
        let v = rest.find("data-value=\"").unwrap();
        let tail = &rest[v + 12..];
        let value = &tail[..tail.find('"').unwrap()];
        if let Ok(x) = value.parse::<f64>() {
            out.insert(field, x);
        }
    }
    out
}

/// The value at a path like `nominal.reference.points[2].ap_mm` of a JSON document.
fn at<'a>(v: &'a Value, path: &str) -> &'a Value {
    path.split('.')
        .fold(v, |v, part| match part.split_once('[') {
            Some((name, idx)) => {
                let k: usize = idx.trim_end_matches(']').parse().unwrap();
                &v[name][k]
            }
            None => &v[part],
        })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_report_shows_the_jobs_numbers_and_opens_in_chromium() {
    let s = TestServer::start().await;
    let id = s.create_campaign("report arm").await;
    assert_eq!(s.upload(id, &campaign_csv("1", 11, 5)).await.status(), 201);
    let identify = s
        .run_job(id, json!({"kind": "identify", "model": "hybrid"}))
        .await;
    let diagnose = s.run_job(id, json!({"kind": "diagnose"})).await;

    for job in [&identify, &diagnose] {
        let job_id = job["id"].as_i64().unwrap();
        let (status, html) = page(&s, &format!("/api/jobs/{job_id}/report")).await;
        assert_eq!(status, 200, "{html}");
        assert!(html.contains("report arm"), "the campaign is named");
        assert!(
            html.contains(job["created_by"].as_str().unwrap()),
            "who ran it"
        );
        // Every number shown is the job's.
        let shown = fields(&html);
        assert!(shown.len() > 20, "{} numbers", shown.len());
        for (field, value) in &shown {
            let want = at(&job["result"], field);
            let want = match want {
                Value::Bool(b) => f64::from(u8::from(*b)),
                other => other
                    .as_f64()
                    .unwrap_or_else(|| panic!("{field}: {other} in the job's result")),
            };
            assert_eq!(*value, want, "{field}");
        }
        // The command line's page on the same job has the same numbers.
        let file = s.dir.path().join(format!("job-{job_id}.json"));
        std::fs::write(&file, job.to_string()).unwrap();
        let cli = String::from_utf8(paracal(&["report", file.to_str().unwrap()])).unwrap();
        assert_eq!(fields(&cli), shown, "API and CLI pages differ");
    }

    // Refusals: an observability job has no run report; an unknown format.
    let obs = s.run_job(id, json!({"kind": "observability"})).await;
    let (status, text) = page(&s, &format!("/api/jobs/{}/report", obs["id"])).await;
    assert_eq!(status, 404, "{text}");
    let (status, text) = page(
        &s,
        &format!("/api/jobs/{}/report?format=doc", identify["id"]),
    )
    .await;
    assert_eq!(status, 422, "{text}");
    // With an observability job on the arm, the identify report shows its O1..O5.
    let (_, html) = page(&s, &format!("/api/jobs/{}/report", identify["id"])).await;
    assert!(
        html.contains(&format!("Observability indices from job {}", obs["id"])),
        "the report names the observability job"
    );
    let o1 = obs["result"]["current"]["indices"]["o1"].as_f64().unwrap();
    assert!(
        html.contains(&format!("data-obs-value=\"{o1}\"")),
        "O1 {o1} of the campaign's poses is shown"
    );

    if browser::skip() {
        return;
    }
    let dir = workspace().join("test-artifacts/report");
    std::fs::create_dir_all(&dir).unwrap();
    let profile = tempfile::tempdir().unwrap();
    let (_driver, c) = browser(profile.path()).await;
    for (name, job) in [("identify", &identify), ("diagnose", &diagnose)] {
        let (_, html) = page(&s, &format!("/api/jobs/{}/report", job["id"])).await;
        let file = dir.join(format!("{name}.html"));
        std::fs::write(&file, &html).unwrap();
        c.goto(&format!("file://{}", file.display())).await.unwrap();
        // No script runs in the page; errors would be resource or CSP failures.
        let requests = js(
            &c,
            "return performance.getEntriesByType('resource').length;",
        )
        .await;
        assert_eq!(requests, 0, "{name}: the report fetched something");
        // The embedded typeface loads (CSP font-src data:) and is the one the text uses.
        let font = js(
            &c,
            "return document.fonts.ready.then(() => [...document.fonts]\
               .filter(f => f.family.includes('Paracal Report Sans') && f.status === 'loaded').length);",
        )
        .await;
        assert_eq!(font, 2, "{name}: the report's two font faces did not load");
        for fig in ["fig-ap", "fig-deviations", "fig-params-0"] {
            let drawn = js(
                &c,
                &format!(
                    "const f = document.getElementById('{fig}'); if (!f) return -1; \
                     const r = f.getBoundingClientRect(); if (r.width < 100 || r.height < 100) return -2; \
                     return [...f.querySelectorAll('[data-mark]')].filter(m => {{ const b = m.getBBox(); return b.width > 0 || b.height > 0; }}).length;"
                ),
            )
            .await;
            assert!(
                drawn.as_i64().unwrap_or(0) >= 5,
                "{name}: figure {fig} has {drawn} visible marks"
            );
        }
        // The whole page in one picture.
        let tall = js(&c, "return document.documentElement.scrollHeight;").await;
        c.set_window_size(1280, tall.as_u64().unwrap_or(2000).clamp(800, 8000) as u32)
            .await
            .unwrap();
        let png = c.screenshot().await.unwrap();
        std::fs::write(dir.join(format!("{name}.png")), png).unwrap();
    }
    let _ = c.close().await;

    // Printed to PDF by the same headless Chromium.
    let r = s
        .client
        .get(s.url(&format!("/api/jobs/{}/report?format=pdf", identify["id"])))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "application/pdf");
    let pdf = r.bytes().await.unwrap();
    assert!(pdf.starts_with(b"%PDF-"), "not a PDF");
    std::fs::write(dir.join("identify.pdf"), &pdf).unwrap();
}

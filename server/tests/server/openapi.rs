//! `/api/openapi.json` lists every route, and every route it lists is served.

use std::collections::BTreeSet;

use serde_json::Value;

use super::common::TestServer;

/// The routes scripts and the dashboard rely on (issue 7 and what the dashboard needs).
const ROUTES: &[(&str, &str)] = &[
    ("get", "/api/campaigns"),
    ("post", "/api/campaigns"),
    ("get", "/api/campaigns/{id}"),
    ("put", "/api/campaigns/{id}"),
    ("delete", "/api/campaigns/{id}"),
    ("post", "/api/campaigns/{id}/restore"),
    ("get", "/api/campaigns/{id}/history"),
    ("put", "/api/campaigns/{id}/arms/{arm}"),
    ("post", "/api/campaigns/{id}/measurements"),
    ("post", "/api/campaigns/{id}/jobs"),
    ("post", "/api/validate"),
    ("get", "/api/measurement_sets/{id}"),
    ("delete", "/api/measurement_sets/{id}"),
    ("post", "/api/measurement_sets/{id}/restore"),
    ("get", "/api/measurement_sets/{id}/raw"),
    ("post", "/api/campaigns/{id}/raw_files"),
    ("get", "/api/campaigns/{id}/raw_files"),
    ("get", "/api/raw_files/{id}"),
    ("delete", "/api/raw_files/{id}"),
    ("get", "/api/jobs"),
    ("get", "/api/jobs/{id}"),
    ("post", "/api/jobs/{id}/cancel"),
    ("get", "/api/jobs/{id}/events"),
    ("get", "/api/events"),
    ("get", "/api/jobs/{id}/export/{format}"),
    ("get", "/api/jobs/{id}/report"),
    ("get", "/api/robots"),
    ("post", "/api/robots"),
    ("get", "/api/robots/{name}"),
    ("get", "/api/job_kinds"),
    ("get", "/api/models"),
    ("get", "/api/health"),
    ("get", "/api/openapi.json"),
    ("get", "/api/session"),
    ("post", "/api/session"),
    ("delete", "/api/session"),
    ("get", "/api/users"),
    ("post", "/api/users"),
    ("delete", "/api/users/{name}"),
];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn openapi_lists_exactly_the_served_routes() {
    let s = TestServer::start().await;
    let (status, doc) = s.get("/api/openapi.json").await;
    assert_eq!(status, 200);
    assert!(doc["openapi"].as_str().unwrap().starts_with("3."));
    let mut documented = BTreeSet::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in item.as_object().unwrap().keys() {
            if ["get", "post", "put", "delete", "patch"].contains(&method.as_str()) {
                documented.insert((method.clone(), path.clone()));
            }
        }
    }
    let expected: BTreeSet<(String, String)> = ROUTES
        .iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    assert_eq!(
        documented, expected,
        "the document and the route list differ"
    );

    // Every documented operation reaches a handler: no "no API route" 404, no 405.
    for (method, path) in &documented {
        let url = s.url(
            &path
                .replace("{id}", "424242")
                .replace("{arm}", "x")
                .replace("{name}", "x"),
        );
        let req = match method.as_str() {
            "get" => s.client.get(&url),
            "post" => s.client.post(&url),
            "put" => s.client.put(&url),
            _ => s.client.delete(&url),
        };
        let r = req.send().await.unwrap();
        let status = r.status().as_u16();
        let body = r.text().await.unwrap_or_default();
        assert_ne!(status, 405, "{method} {path}: {body}");
        assert!(
            !body.contains("no API route"),
            "{method} {path} is documented but not served"
        );
        assert!(status < 500, "{method} {path}: {status} {body}");
    }
    // Each operation documents its responses, and the error shape is a schema.
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            assert!(
                op["responses"].as_object().is_some_and(|r| !r.is_empty()),
                "{method} {path} has no responses"
            );
        }
    }
    assert!(doc["components"]["schemas"]["ErrorBody"].is_object());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn root_lists_the_api_until_the_dashboard_exists() {
    let s = TestServer::start().await;
    let page = s
        .client
        .get(s.url("/"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(page.contains("/api/campaigns/{id}/measurements"), "{page}");
    assert!(page.contains("/api/openapi.json"));
    // With a static/index.html, that is served instead, and the other files beside it.
    let dir = s.state.config.static_dir.clone();
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("index.html"), "<h1>dashboard</h1>").unwrap();
    std::fs::write(dir.join("app.js"), "console.log(1)").unwrap();
    let page = s
        .client
        .get(s.url("/"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(page, "<h1>dashboard</h1>");
    let r = s.client.get(s.url("/app.js")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.headers()["content-type"]
        .to_str()
        .unwrap()
        .contains("javascript"));
    let r = s.client.get(s.url("/missing.js")).send().await.unwrap();
    assert_eq!(r.status(), 404);
    let (_, models) = s.get("/api/models").await;
    let names: Vec<&str> = models
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, kinematics::MODEL_NAMES);
    let hybrid = models
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "hybrid")
        .unwrap();
    assert_eq!(
        hybrid["joints"],
        serde_json::json!(["phi0", "phi1", "phi4"])
    );
    assert_eq!(hybrid["parameters"].as_array().unwrap().len(), 15);
    assert_eq!(hybrid["parameters"][0]["unit"], "deg");
    // The workspace the dashboard's pose editor checks against: the PARAGRIP arm's only.
    assert_eq!(hybrid["workspace"]["phi0_deg"].as_array().unwrap().len(), 2);
    for m in models.as_array().unwrap() {
        let paragrip = m["joints"] == serde_json::json!(["phi0", "phi1", "phi4"]);
        assert_eq!(m["workspace"].is_object(), paragrip, "{}", m["name"]);
    }
    let (_, kinds) = s.get("/api/job_kinds").await;
    let available: Vec<&str> = kinds
        .as_array()
        .unwrap()
        .iter()
        .filter(|k| k["available"] == Value::Bool(true))
        .map(|k| k["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        available,
        [
            "identify",
            "diagnose",
            "evaluate",
            "observability",
            "select_poses",
            "selfcal_identify",
            "selfcal_simulate",
            "sphere_fit",
            "register",
            "reduce",
            "drift",
            "gravity_map",
            "influence",
            "loadcases",
            "stiffness_identify"
        ]
    );
}

/// What schemathesis checks (tests/reference/api_contract.sh), kept by a Rust test: a path
/// parameter is in its path (query parameters were once documented as path ones), and every
/// operation documents the refusals any request may get.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_operation_documents_its_parameters_where_they_are_and_its_refusals() {
    let s = TestServer::start().await;
    let (_, doc) = s.get("/api/openapi.json").await;
    let mut operations = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        let public = matches!(
            path.as_str(),
            "/api/health" | "/api/openapi.json" | "/api/session"
        );
        for (method, op) in item.as_object().unwrap() {
            operations += 1;
            for p in op["parameters"].as_array().into_iter().flatten() {
                let name = p["name"].as_str().unwrap();
                let in_path = path.contains(&format!("{{{name}}}"));
                assert_eq!(
                    p["in"] == "path",
                    in_path,
                    "{method} {path}: parameter {name} is documented in {}",
                    p["in"]
                );
            }
            let responses = op["responses"].as_object().unwrap();
            let mut needed = vec!["400"];
            if !public {
                needed.extend(["401", "403", "429"]);
            }
            if op.get("requestBody").is_some() {
                needed.extend(["413", "415"]);
            }
            for code in needed {
                assert!(
                    responses.contains_key(code),
                    "{method} {path} does not document {code}"
                );
            }
        }
    }
    assert!(operations > 35);
    // The job kinds of the request schema are the registered ones.
    let kinds = &doc["components"]["schemas"]["JobKindName"]["enum"];
    let (_, listed) = s.get("/api/job_kinds").await;
    assert_eq!(
        kinds.as_array().unwrap().len(),
        listed.as_array().unwrap().len()
    );
}

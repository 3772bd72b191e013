//! With a token, every write needs `Authorization: Bearer <token>`; reads stay open; who did
//! what is recorded.

use serde_json::{json, Value};

use super::common::{campaign_csv, TestServer};
use paracal::http::Token;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn writes_need_the_token_reads_do_not() {
    let s = TestServer::start_with(|c| {
        c.tokens = Token::parse_list("alice:s3cret,robot:r0b0t").unwrap();
    })
    .await;
    let before = s.counts().await;
    let create = || {
        s.client
            .post(s.url("/api/campaigns"))
            .json(&json!({"name": "locked"}))
    };
    for (what, req) in [
        ("no token", create()),
        ("wrong token", create().bearer_auth("guess")),
        ("not bearer", create().basic_auth("alice", Some("s3cret"))),
    ] {
        let r = req.send().await.unwrap();
        assert_eq!(r.status(), 401, "{what}");
        assert!(r.headers().contains_key("www-authenticate"));
        let e: Value = r.json().await.unwrap();
        assert!(
            e["error"].as_str().unwrap().contains("token"),
            "{what}: {e}"
        );
    }
    for (method, path) in [
        ("POST", "/api/campaigns/1/measurements"),
        ("POST", "/api/campaigns/1/jobs"),
        ("POST", "/api/jobs/1/cancel"),
        ("POST", "/api/validate"),
        ("PUT", "/api/campaigns/1"),
        ("DELETE", "/api/campaigns/1"),
        ("DELETE", "/api/measurement_sets/1"),
    ] {
        let r = s
            .client
            .request(method.parse().unwrap(), s.url(path))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 401, "{method} {path}");
    }
    assert_eq!(s.counts().await, before);

    let r = create().bearer_auth("s3cret").send().await.unwrap();
    assert_eq!(r.status(), 201);
    let id = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    // The robot token uploads; X-User names a person explicitly.
    let r = s
        .client
        .post(s.url(&format!("/api/campaigns/{id}/measurements")))
        .bearer_auth("r0b0t")
        .header("content-type", "text/csv")
        .body(campaign_csv("1", 1, 2))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let r = s
        .client
        .post(s.url(&format!("/api/campaigns/{id}/jobs")))
        .bearer_auth("s3cret")
        .header("x-user", "Bob Meyer")
        .json(&json!({"kind": "identify"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);

    // Reads need no token.
    let (status, list) = s.get("/api/campaigns").await;
    assert_eq!(status, 200);
    assert_eq!(list[0]["created_by"], "alice");
    let (_, h) = s.get(&format!("/api/campaigns/{id}/history")).await;
    let items = h["items"].as_array().unwrap();
    assert_eq!(items[0]["by"], "Bob Meyer");
    assert_eq!(items[1]["by"], "robot");
    let (_, health) = s.get("/api/health").await;
    assert_eq!(health["token_required"], true);
}

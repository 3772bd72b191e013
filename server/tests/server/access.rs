//! Users and roles (issue 18): every route against every role, the author recorded, the
//! session cookie, the throttle on failed sign-ins, `--token`, `--public-read`, `--open`, and
//! `paracal user`.

use std::collections::BTreeMap;
use std::process::{Command, Stdio};

use serde_json::{json, Value};

use super::common::{campaign_csv, paracal, temp_db, ChildServer, TestServer};
use paracal::http::Token;
use paracal::users::{self, Role};

/// A closed server with one active user per role and a revoked one; their tokens by role
/// name ("revoked" for the revoked user's).
async fn server_with_users() -> (TestServer, BTreeMap<&'static str, String>) {
    let s = TestServer::start().await;
    let mut tokens = BTreeMap::new();
    for (name, role) in [
        ("Vera Viewer", Role::Viewer),
        ("Eli Engineer", Role::Engineer),
        ("Ada Admin", Role::Admin),
        ("Rex Revoked", Role::Engineer),
    ] {
        let t = users::add(&s.state.db, name, role, "test").await.unwrap();
        tokens.insert(
            if name.starts_with("Rex") {
                "revoked"
            } else {
                role.as_str()
            },
            t,
        );
    }
    users::revoke(&s.state.db, "Rex Revoked", "test")
        .await
        .unwrap();
    // The user count is cached for a moment; the test server was open before the users.
    s.state.access.users_changed();
    (s, tokens)
}

/// Every documented operation, as (method, path with ids of nothing stored, purge variant).
async fn operations(s: &TestServer) -> Vec<(String, String)> {
    let (_, doc) = s.get("/api/openapi.json").await;
    let mut out = Vec::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in item.as_object().unwrap().keys() {
            if !["get", "post", "put", "delete"].contains(&method.as_str()) {
                continue;
            }
            let concrete = path
                .replace("{id}", "424242")
                .replace("{arm}", "x")
                .replace("{name}", "nobody")
                .replace("{format}", "urdf");
            out.push((method.clone(), concrete.clone()));
            if method == "delete"
                && (path.contains("campaigns") || path.contains("measurement_sets"))
            {
                out.push((method.clone(), format!("{concrete}?purge=true")));
            }
        }
    }
    assert!(out.len() > 35, "{out:?}");
    out
}

fn is_public(path: &str) -> bool {
    matches!(path, "/api/health" | "/api/openapi.json" | "/api/session")
}

/// The least role an operation needs on a closed server (None: public).
fn needs(method: &str, path: &str) -> Option<Role> {
    if is_public(path) {
        return None;
    }
    let deletes_for_good =
        path.ends_with("purge=true") || (method == "delete" && path.starts_with("/api/raw_files"));
    if path.starts_with("/api/users") || deletes_for_good {
        return Some(Role::Admin);
    }
    Some(if method == "get" {
        Role::Viewer
    } else {
        Role::Engineer
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_route_answers_each_role_as_its_rights_say_and_refusals_write_nothing() {
    let (s, tokens) = server_with_users().await;
    let ops = operations(&s).await;
    let before = s.counts().await;
    let mut checked = 0;
    for (method, path) in &ops {
        let need = needs(method, path);
        for who in ["none", "revoked", "viewer", "engineer", "admin"] {
            let mut req = s
                .client
                .request(method.to_uppercase().parse().unwrap(), s.url(path));
            if let Some(t) = tokens.get(who) {
                req = req.bearer_auth(t);
            }
            let r = req.send().await.unwrap();
            let status = r.status().as_u16();
            // An event stream never ends: its status is the answer.
            let streaming = r
                .headers()
                .get("content-type")
                .and_then(|v| v.to_str().ok())
                .is_some_and(|v| v.starts_with("text/event-stream"));
            let body = if streaming {
                String::new()
            } else {
                r.text().await.unwrap_or_default()
            };
            let role = match who {
                "viewer" => Some(Role::Viewer),
                "engineer" => Some(Role::Engineer),
                "admin" => Some(Role::Admin),
                _ => None,
            };
            let expected_refusal = match (need, role) {
                (None, _) => None,
                (Some(_), None) => Some(401),
                (Some(n), Some(r)) if r < n => Some(403),
                _ => None,
            };
            match expected_refusal {
                Some(code) => assert_eq!(status, code, "{who}: {method} {path}: {body}"),
                None => assert!(
                    status != 401 && status != 403 && status < 500,
                    "{who}: {method} {path} was refused: {status} {body}"
                ),
            }
            if expected_refusal.is_some() {
                assert_eq!(s.counts().await, before, "{who}: {method} {path} wrote");
            }
            checked += 1;
        }
    }
    assert_eq!(checked, ops.len() * 5);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_author_is_the_signed_in_user_whatever_x_user_says() {
    let (s, tokens) = server_with_users().await;
    let eng = &tokens["engineer"];
    let r = s
        .client
        .post(s.url("/api/campaigns"))
        .bearer_auth(eng)
        .header("x-user", "Mallory")
        .json(&json!({"name": "signed"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let id = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let r = s
        .client
        .post(s.url(&format!("/api/campaigns/{id}/measurements")))
        .bearer_auth(eng)
        .header("x-user", "Mallory")
        .header("content-type", "text/csv")
        .body(campaign_csv("1", 1, 2))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let set = r.json::<Value>().await.unwrap()["measurement_set"]
        .as_i64()
        .unwrap();
    let r = s
        .client
        .post(s.url(&format!("/api/campaigns/{id}/jobs")))
        .bearer_auth(&tokens["admin"])
        .header("x-user", "Mallory")
        .json(&json!({"kind": "identify"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    for (method, path) in [
        ("DELETE", format!("/api/measurement_sets/{set}")),
        ("POST", format!("/api/measurement_sets/{set}/restore")),
    ] {
        let r = s
            .client
            .request(method.parse().unwrap(), s.url(&path))
            .bearer_auth(eng)
            .header("x-user", "Mallory")
            .send()
            .await
            .unwrap();
        assert!(r.status().is_success(), "{method} {path}: {}", r.status());
    }
    let r = s
        .client
        .get(s.url(&format!("/api/campaigns/{id}/history")))
        .bearer_auth(&tokens["viewer"])
        .send()
        .await
        .unwrap();
    let h: Value = r.json().await.unwrap();
    let by: Vec<&str> = h["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["by"].as_str().unwrap())
        .collect();
    assert!(by.len() >= 4, "{h}");
    assert!(!by.contains(&"Mallory"), "{by:?}");
    assert!(
        by.contains(&"Ada Admin") && by.contains(&"Eli Engineer"),
        "{by:?}"
    );
    let r = s
        .client
        .get(s.url("/api/campaigns"))
        .bearer_auth(&tokens["viewer"])
        .send()
        .await
        .unwrap();
    assert_eq!(
        r.json::<Value>().await.unwrap()[0]["created_by"],
        "Eli Engineer"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_revocation_takes_effect_at_once_and_the_last_revoked_user_keeps_it_closed() {
    let s = TestServer::start().await;
    let t = users::add(&s.state.db, "solo", Role::Admin, "test")
        .await
        .unwrap();
    s.state.access.users_changed();
    let get = |t: &str| s.client.get(s.url("/api/campaigns")).bearer_auth(t).send();
    assert_eq!(get(&t).await.unwrap().status(), 200);
    // The token is now remembered as verified; revoking straight in the database (as
    // `paracal user revoke` does next to a running server) must still end it.
    users::revoke(&s.state.db, "solo", "test").await.unwrap();
    assert_eq!(get(&t).await.unwrap().status(), 401);
    // No active user is left, but the server does not fall open again.
    let r = s.client.get(s.url("/api/campaigns")).send().await.unwrap();
    assert_eq!(r.status(), 401);
    let r = s
        .client
        .post(s.url("/api/campaigns"))
        .json(&json!({"name": "x"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401);
    // Re-adding the name issues a new token; the old one stays dead.
    let t2 = users::add(&s.state.db, "solo", Role::Viewer, "test")
        .await
        .unwrap();
    assert_ne!(t, t2);
    assert_eq!(get(&t2).await.unwrap().status(), 200);
    assert_eq!(get(&t).await.unwrap().status(), 401);
    // Stored: a hash, never the token.
    let (hash,): (String,) = sqlx::query_as("SELECT token_hash FROM users WHERE name = 'solo'")
        .fetch_one(&s.state.db)
        .await
        .unwrap();
    assert!(hash.starts_with("$argon2id$") && !hash.contains(&t2[20..]));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn repeated_failed_sign_ins_from_one_address_are_slowed_down() {
    let (s, tokens) = server_with_users().await;
    let try_token = |t: String| s.client.get(s.url("/api/campaigns")).bearer_auth(t).send();
    // The engineer signed in before the failures began.
    assert_eq!(
        try_token(tokens["engineer"].clone())
            .await
            .unwrap()
            .status(),
        200
    );
    for i in 0..paracal::http::auth::Throttle::FREE {
        let r = try_token(format!("guess-{i}")).await.unwrap();
        assert_eq!(r.status(), 401, "try {i}");
    }
    // Now even the right token waits: a guesser cannot tell a hit while blocked.
    for t in ["guess-x".to_string(), tokens["viewer"].clone()] {
        let r = try_token(t).await.unwrap();
        assert_eq!(r.status(), 429);
        let wait: u64 = r.headers()["retry-after"]
            .to_str()
            .unwrap()
            .parse()
            .unwrap();
        assert!((1..=60).contains(&wait), "{wait}");
        let e: Value = r.json().await.unwrap();
        assert!(
            e["error"].as_str().unwrap().contains("too many failed"),
            "{e}"
        );
    }
    // A user's token that signed in recently still passes: one client with a stale token
    // does not lock out everyone behind the same address.
    assert_eq!(
        try_token(tokens["engineer"].clone())
            .await
            .unwrap()
            .status(),
        200
    );
    assert_eq!(try_token("guess-y".into()).await.unwrap().status(), 429);
    // The sign-in route obeys the same throttle.
    let r = s
        .client
        .post(s.url("/api/session"))
        .json(&json!({"token": tokens["admin"]}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 429);
    // After the wait (1 s after the fifth failure) the right token works and clears it.
    tokio::time::sleep(std::time::Duration::from_millis(1100)).await;
    let r = try_token(tokens["viewer"].clone()).await.unwrap();
    assert_eq!(r.status(), 200);
    let r = try_token("guess-again".into()).await.unwrap();
    assert_eq!(r.status(), 401);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_signs_in_with_a_cookie_and_out_again() {
    let (s, tokens) = server_with_users().await;
    let (status, session) = s.get("/api/session").await;
    assert_eq!(status, 200);
    assert_eq!(session["user"], Value::Null);
    assert_eq!(session["reads_need_token"], true);
    assert_eq!(session["writes_need_token"], true);
    assert_eq!(session["open"], false);

    let r = s
        .client
        .post(s.url("/api/session"))
        .json(&json!({"token": "pc_nope"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401);
    assert!(r.headers().get("set-cookie").is_none());

    let r = s
        .client
        .post(s.url("/api/session"))
        .json(&json!({"token": tokens["engineer"]}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let cookie = r.headers()["set-cookie"].to_str().unwrap().to_string();
    assert!(
        cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"),
        "{cookie}"
    );
    let body: Value = r.json().await.unwrap();
    assert_eq!(body["user"]["name"], "Eli Engineer");
    assert_eq!(body["user"]["role"], "engineer");
    let pair = cookie.split(';').next().unwrap().to_string();

    // The cookie works like the bearer token: reads, writes, and the session says who.
    let r = s
        .client
        .get(s.url("/api/session"))
        .header("cookie", &pair)
        .send()
        .await
        .unwrap();
    assert_eq!(
        r.json::<Value>().await.unwrap()["user"]["name"],
        "Eli Engineer"
    );
    let r = s
        .client
        .post(s.url("/api/campaigns"))
        .header("cookie", &pair)
        .json(&json!({"name": "from the dashboard"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);

    let r = s
        .client
        .delete(s.url("/api/session"))
        .header("cookie", &pair)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    assert!(r.headers()["set-cookie"]
        .to_str()
        .unwrap()
        .contains("Max-Age=0"));
    // A stale cookie does not break the public routes (the dashboard's page must load).
    let r = s
        .client
        .get(s.url("/api/health"))
        .header("cookie", "paracal_session=pc_stale")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_token_flag_is_an_engineer_and_public_read_opens_reads_only() {
    let s = TestServer::start_with(|c| {
        c.tokens = Token::parse_list("alice:s3cret").unwrap();
    })
    .await;
    let (status, _) = s.get("/api/campaigns").await;
    assert_eq!(status, 401);
    let (_, health) = s.get("/api/health").await;
    assert_eq!(health["token_required"], true);
    assert_eq!(health["reads_need_token"], true);
    // The table sizes say what the lab keeps: not where reads need a token. Health looks
    // at no token (a probe's stale one must not count against the sign-in throttle).
    assert!(health.get("counts").is_none(), "{health}");
    let r = s
        .client
        .get(s.url("/api/health"))
        .bearer_auth("wrong")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.json::<Value>().await.unwrap().get("counts").is_none());
    let r = s
        .client
        .post(s.url("/api/campaigns"))
        .bearer_auth("s3cret")
        .json(&json!({"name": "by alice"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let id = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let r = s
        .client
        .delete(s.url(&format!("/api/campaigns/{id}?purge=true")))
        .bearer_auth("s3cret")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    let e: Value = r.json().await.unwrap();
    assert!(
        e["error"]
            .as_str()
            .unwrap()
            .contains("needs the admin role; alice has the engineer role"),
        "{e}"
    );

    let p = TestServer::start_with(|c| {
        c.tokens = Token::parse_list("alice:s3cret").unwrap();
        c.public_read = true;
    })
    .await;
    let (status, _) = p.get("/api/campaigns").await;
    assert_eq!(status, 200);
    let r = p
        .client
        .post(p.url("/api/campaigns"))
        .json(&json!({"name": "anonymous"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401);
    let (_, session) = p.get("/api/session").await;
    assert_eq!(session["reads_need_token"], false);
    assert_eq!(session["writes_need_token"], true);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_open_server_records_x_user_and_refuses_a_sign_in() {
    let s = TestServer::start().await;
    let r = s
        .client
        .post(s.url("/api/campaigns"))
        .header("x-user", "Bob Meyer")
        .json(&json!({"name": "open"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let (_, list) = s.get("/api/campaigns").await;
    assert_eq!(list[0]["created_by"], "Bob Meyer");
    let (_, session) = s.get("/api/session").await;
    assert_eq!(session["open"], true);
    let r = s
        .client
        .post(s.url("/api/session"))
        .json(&json!({"token": "anything"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
}

#[test]
fn user_commands_print_the_token_alone_once_and_keep_a_hash() {
    let (_dir, url) = temp_db();
    let out = paracal(&[
        "user",
        "add",
        "Ada Admin",
        "--role",
        "admin",
        "--database",
        &url,
    ]);
    let out = String::from_utf8(out).unwrap();
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 1, "{out}");
    let token = lines[0];
    assert!(token.starts_with("pc_") && token.len() > 60, "{token}");
    let needle = &token.as_bytes()[20..];
    if let Some(file) = url.strip_prefix("sqlite://") {
        let file = std::path::Path::new(file);
        let raw = std::fs::read(file).unwrap();
        let wal = std::fs::read(file.with_extension("db-wal")).unwrap_or_default();
        for bytes in [&raw, &wal] {
            assert!(
                !bytes.windows(needle.len()).any(|w| w == needle),
                "the token is in the database file"
            );
        }
    }
    let rows = tokio::runtime::Runtime::new().unwrap().block_on(async {
        let db = paracal::http::db::connect(&url, 2).await.unwrap();
        super::common::table_rows(&db, &[]).await
    });
    assert!(
        !format!("{rows:?}").contains(std::str::from_utf8(needle).unwrap()),
        "the token is in the database"
    );
    // Bad input: a clear error, nothing added.
    for (args, says) in [
        (vec!["user", "add", "x", "--role", "root"], "--role"),
        (
            vec!["user", "add", "Ada Admin", "--role", "viewer"],
            "exists",
        ),
        (vec!["user", "revoke", "nobody"], "no user 'nobody'"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_paracal"))
            .args(&args)
            .args(["--database", &url])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
    }
    let list = super::common::paracal_json(&["user", "list", "--json", "--database", &url]);
    assert_eq!(list.as_array().unwrap().len(), 1);
    assert_eq!(list[0]["role"], "admin");
    assert!(!list.to_string().contains("pc_"));

    // The server on that database is closed: the token reads, nothing else does.
    let server = ChildServer::spawn(&url, &[]);
    assert_eq!(statuses_without_and_with(&server.base, token), (401, 200));
    drop(server);
    paracal(&["user", "revoke", "Ada Admin", "--database", &url]);
    let list = super::common::paracal_json(&["user", "list", "--json", "--database", &url]);
    assert!(list[0]["revoked_at"].is_string());
}

/// Status of `GET /api/campaigns` without and with the token, from a plain thread.
fn statuses_without_and_with(base: &str, token: &str) -> (u16, u16) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let c = super::common::client();
        let url = format!("{base}/api/campaigns");
        let a = c.get(&url).send().await.unwrap().status().as_u16();
        let b = c.get(&url).bearer_auth(token).send().await.unwrap();
        (a, b.status().as_u16())
    })
}

/// Starts `paracal serve` on 0.0.0.0 and returns its first line of output (then stops it).
fn first_line_of_serve(url: &str, extra: &[&str]) -> String {
    let mut child = Command::new(env!("CARGO_BIN_EXE_paracal"))
        .args([
            "serve",
            "--bind",
            "0.0.0.0:0",
            "--no-demo",
            "--database",
            url,
        ])
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(child.stdout.take().unwrap()),
        &mut line,
    )
    .unwrap();
    let _ = child.kill();
    let _ = child.wait();
    line
}

#[test]
fn serve_refuses_to_run_open_beyond_loopback_unless_told() {
    let (_dir, url) = temp_db();
    let out = Command::new(env!("CARGO_BIN_EXE_paracal"))
        .args([
            "serve",
            "--bind",
            "0.0.0.0:0",
            "--no-demo",
            "--database",
            &url,
        ])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("refusing") && err.contains("--open") && err.contains("user add"),
        "{err}"
    );
    assert!(!String::from_utf8_lossy(&out.stdout).contains("listening"));
    // Told so, it serves open; with a user it serves closed.
    let line = first_line_of_serve(&url, &["--open"]);
    assert!(line.starts_with("listening on http://0.0.0.0:"), "{line}");
    paracal(&["user", "add", "ops", "--role", "admin", "--database", &url]);
    let line = first_line_of_serve(&url, &[]);
    assert!(line.starts_with("listening on http://0.0.0.0:"), "{line}");
}

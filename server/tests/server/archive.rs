//! Nothing lost (issue 18): a delete archives, a restore brings back, only an admin purges,
//! and the history records each of them with who did it.

use serde_json::{json, Value};

use super::common::{campaign_csv, TestServer};

async fn status(r: reqwest::Response) -> u16 {
    r.status().as_u16()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn archive_and_restore_round_trip_loses_nothing() {
    let s = TestServer::start().await;
    let id = s.create_campaign("kept").await;
    let set_of = |r: Value| {
        r["measurement_set"]
            .as_i64()
            .unwrap_or_else(|| panic!("{r}"))
    };
    let set1 = set_of(
        s.upload(id, &campaign_csv("1", 3, 5))
            .await
            .json()
            .await
            .unwrap(),
    );
    let set2 = set_of(
        s.upload(id, &campaign_csv("2", 4, 0))
            .await
            .json()
            .await
            .unwrap(),
    );
    let both = s.run_job(id, json!({"kind": "identify", "arm": "1"})).await;
    assert_eq!(both["measurement_sets"], json!([set1, set2]));
    let stored = s.counts().await;

    // A set archived: hidden from the campaign, not read by new jobs, kept by the old one.
    let r = s
        .client
        .delete(s.url(&format!("/api/measurement_sets/{set2}")))
        .header("X-User", "ada")
        .send()
        .await
        .unwrap();
    assert_eq!(status(r).await, 204);
    let (_, c) = s.get(&format!("/api/campaigns/{id}")).await;
    let sets: Vec<i64> = c["measurement_sets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["id"].as_i64().unwrap())
        .collect();
    assert_eq!(sets, vec![set1]);
    let (_, all) = s.get(&format!("/api/campaigns/{id}?archived=true")).await;
    assert_eq!(all["measurement_sets"][1]["archived"]["archived_by"], "ada");
    let one = s.run_job(id, json!({"kind": "identify", "arm": "1"})).await;
    assert_eq!(one["measurement_sets"], json!([set1]));
    let (_, old) = s.get(&format!("/api/jobs/{}", both["id"])).await;
    assert_eq!(old["status"], "done");
    assert_eq!(old["measurement_sets"], json!([set1, set2]));

    // Its rows still hold their poses: a file repeating them is refused, and says why.
    let r = s.upload(id, &campaign_csv("2", 4, 0)).await;
    assert_eq!(r.status(), 409);
    let e: Value = r.json().await.unwrap();
    assert!(
        e["details"][0]["message"]
            .as_str()
            .unwrap()
            .contains("that set is archived"),
        "{e}"
    );

    // Restored: read again; restoring twice is a conflict.
    let restore = |path: String| {
        let c = s.client.clone();
        let url = s.url(&path);
        async move { status(c.post(url).header("X-User", "bob").send().await.unwrap()).await }
    };
    assert_eq!(
        restore(format!("/api/measurement_sets/{set2}/restore")).await,
        204
    );
    assert_eq!(
        restore(format!("/api/measurement_sets/{set2}/restore")).await,
        409
    );
    let again = s.run_job(id, json!({"kind": "identify", "arm": "1"})).await;
    assert_eq!(again["measurement_sets"], json!([set1, set2]));

    // The campaign archived: not listed, readable, closed to writes until restored.
    let r = s
        .client
        .delete(s.url(&format!("/api/campaigns/{id}")))
        .header("X-User", "ada")
        .send()
        .await
        .unwrap();
    assert_eq!(status(r).await, 204);
    let (_, list) = s.get("/api/campaigns").await;
    assert!(list.as_array().unwrap().iter().all(|c| c["id"] != id));
    let (_, archived) = s.get("/api/campaigns?archived=true").await;
    assert_eq!(archived[0]["id"], id);
    assert_eq!(archived[0]["archived_by"], "ada");
    // Gone for a plain read, as after a delete; `?archived=true` reads it.
    let (code, e) = s.get(&format!("/api/campaigns/{id}")).await;
    assert_eq!(code, 404);
    assert!(
        e["error"].as_str().unwrap().contains("?archived=true"),
        "{e}"
    );
    let (code, c) = s.get(&format!("/api/campaigns/{id}?archived=true")).await;
    assert_eq!(code, 200);
    assert_eq!(c["archived"]["archived_by"], "ada");
    let r = s.upload(id, &campaign_csv("1", 5, 0)).await;
    assert_eq!(status(r).await, 409);
    let r = s.submit(id, json!({"kind": "identify", "arm": "1"})).await;
    let e: Value = r.json().await.unwrap();
    assert!(
        e["error"].as_str().unwrap().contains("restore it first"),
        "{e}"
    );
    assert_eq!(restore(format!("/api/campaigns/{id}/restore")).await, 204);
    let (_, list) = s.get("/api/campaigns").await;
    assert_eq!(list[0]["id"], id);
    assert_eq!(list[0]["measurement_set_count"], 2);

    // Nothing was deleted on the way; the history says who did what.
    let now = s.counts().await;
    for table in ["campaigns", "measurement_sets", "measurements", "results"] {
        let extra = if table == "results" { 2 } else { 0 };
        assert_eq!(now[table], stored[table] + extra, "{table}");
    }
    let (_, h) = s.get(&format!("/api/campaigns/{id}/history")).await;
    let events: Vec<(String, String, String)> = h["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|i| i.get("event"))
        .map(|e| {
            (
                e["action"].as_str().unwrap().to_string(),
                e["object"].as_str().unwrap().to_string(),
                e["actor"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let has =
        |a: &str, o: &str, who: &str| events.iter().any(|(x, y, z)| x == a && y == o && z == who);
    assert!(has("archive", "measurement_set", "ada"), "{events:?}");
    assert!(has("restore", "measurement_set", "bob"), "{events:?}");
    assert!(has("archive", "campaign", "ada"), "{events:?}");
    assert!(has("restore", "campaign", "bob"), "{events:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_an_admin_purges_and_the_purge_is_recorded() {
    // A token holder is an engineer: archives, but may not purge.
    let s = TestServer::start_with(|c| {
        c.tokens = paracal::http::Token::parse_list("lab:s3cret").unwrap();
    })
    .await;
    let r = s
        .client
        .post(s.url("/api/campaigns"))
        .bearer_auth("s3cret")
        .json(&json!({"name": "guarded"}))
        .send()
        .await
        .unwrap();
    let id = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let before = s.counts().await;
    let r = s
        .client
        .delete(s.url(&format!("/api/campaigns/{id}?purge=true")))
        .bearer_auth("s3cret")
        .send()
        .await
        .unwrap();
    assert_eq!(status(r).await, 403);
    assert_eq!(s.counts().await, before);
    let r = s
        .client
        .delete(s.url(&format!("/api/campaigns/{id}")))
        .bearer_auth("s3cret")
        .send()
        .await
        .unwrap();
    assert_eq!(status(r).await, 204);
    assert_eq!(s.counts().await["campaigns"], before["campaigns"]);

    // On the open loopback server every caller has every right: the purge deletes, and the
    // audit log keeps its entry after the campaign is gone.
    let open = TestServer::start().await;
    let id = open.create_campaign("scratch").await;
    assert_eq!(
        open.upload(id, &campaign_csv("1", 3, 0)).await.status(),
        201
    );
    let job = open
        .run_job(id, json!({"kind": "identify", "arm": "1"}))
        .await;
    assert_eq!(job["status"], "done");
    let r = open
        .client
        .delete(open.url(&format!("/api/campaigns/{id}?purge=true")))
        .header("X-User", "carol")
        .send()
        .await
        .unwrap();
    assert_eq!(status(r).await, 204);
    let counts = open.counts().await;
    assert_eq!(counts["campaigns"], 0);
    assert_eq!(counts["measurements"], 0);
    assert_eq!(counts["results"], 0);
    assert_eq!(counts["audit_log"], 1);
    let (code, _) = open.get(&format!("/api/campaigns/{id}")).await;
    assert_eq!(code, 404);
    // Its history is the audit entry, which outlives it (README, "kept even after a purge").
    let (code, history) = open.get(&format!("/api/campaigns/{id}/history")).await;
    assert_eq!(code, 200, "{history}");
    assert_eq!(history["name"], "scratch");
    assert_eq!(history["items"][0]["event"]["action"], "purge");
    assert_eq!(history["items"][0]["by"], "carol");
    // Ids are never given twice: the purged campaign was the newest (SQLite would give its
    // id to the next one), and its set and job too.
    let next = open.create_campaign("after").await;
    assert!(next > id, "campaign {next} after purged {id}");
    let r = open.upload(next, &campaign_csv("1", 3, 0)).await;
    assert_eq!(r.status(), 201);
    let set = r.json::<Value>().await.unwrap()["measurement_set"]
        .as_i64()
        .unwrap();
    let next_job = open
        .run_job(next, json!({"kind": "identify", "arm": "1"}))
        .await;
    assert!(
        next_job["id"].as_i64().unwrap() > job["id"].as_i64().unwrap(),
        "job {} after purged {}",
        next_job["id"],
        job["id"]
    );
    assert!(
        set > 1,
        "measurement set {set}: the purged campaign's was 1"
    );
    let (_, history) = open.get(&format!("/api/campaigns/{next}/history")).await;
    assert!(
        history["items"]
            .as_array()
            .unwrap()
            .iter()
            .all(|i| i["type"] != "purge"),
        "{history}"
    );
}

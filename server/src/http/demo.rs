//! The demo campaigns: on an empty database, a campaign simulated with the thesis' arm-1
//! deviations (15 boundary poses, the five ISO 9283 reference poses with 30 cycles, CMM noise
//! 0.02 mm) with a job of every kind on it, so a newcomer sees real data and real results at
//! once; and the same arm measured again from a second instrument setup (its base frame
//! elsewhere, other poses), on which the first campaign's calibration is evaluated with the
//! base frame re-registered once the identification is done. The files go through the same
//! validation and storage as any upload, and the jobs through the same queue.

use kinematics::campaign::{parse_campaign, write_campaign};
use kinematics::paragrip::boundary_poses_deg;
use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
use serde_json::{json, Value};

use super::{campaigns, jobs, measurements, AppState};

pub const DEMO_NAME: &str = "Demo: simulated PARAGRIP arm 1";
pub const DEMO_SECOND_SETUP: &str = "Demo: arm 1 from a second CMM setup";
const DEMO_USER: &str = "paracal demo";

/// The demo file, made by the simulator.
pub fn demo_csv() -> Result<String, String> {
    let model = kinematics::model_by_name("hybrid").ok_or("no hybrid model")?;
    let truth = thesis_arm1("hybrid", model.parameters()).ok_or("no thesis truth")?;
    let poses = boundary_poses_deg(15).iter().map(|q| q.to_vec()).collect();
    let spec = SimulationSpec::paragrip(poses, 1);
    let campaign = simulate(model.as_ref(), &truth.si(), &spec)?;
    Ok(write_campaign(&campaign))
}

/// The second setup's file: the same arm (thesis arm 1) with the instrument placed
/// elsewhere (base frame shifted by 3, -2, 1 mm and turned 0.3 deg about the vertical),
/// measured at 15 poses spread over the workspace grid instead of its boundary.
pub fn demo_second_setup_csv() -> Result<String, String> {
    let model = kinematics::model_by_name("hybrid").ok_or("no hybrid model")?;
    let mut truth = thesis_arm1("hybrid", model.parameters()).ok_or("no thesis truth")?;
    for (name, shift) in [("dx", 3.0), ("dy", -2.0), ("dz", 1.0), ("dphi0", 0.3)] {
        let v = truth
            .get(name)
            .ok_or_else(|| format!("no parameter {name}"))?;
        truth.set(name, v + shift).map_err(|e| e.to_string())?;
    }
    let grid = kinematics::paragrip::Workspace::default().grid_deg(300);
    let step = (grid.len() / 15).max(1);
    let poses = grid
        .iter()
        .step_by(step)
        .take(15)
        .map(|q| q.to_vec())
        .collect();
    let spec = SimulationSpec::paragrip(poses, 2);
    let campaign = simulate(model.as_ref(), &truth.si(), &spec)?;
    Ok(write_campaign(&campaign))
}

/// Adds the demo when there is no campaign at all (a database whose campaigns were all
/// deleted gets it back, which is what a newcomer to it would want too).
pub async fn seed_if_empty(state: &AppState) -> anyhow::Result<()> {
    let (n,): (i64,) = sqlx::query_as("SELECT COUNT(*) FROM campaigns")
        .fetch_one(&state.db)
        .await?;
    if n > 0 {
        return Ok(());
    }
    let text = tokio::task::spawn_blocking(demo_csv)
        .await?
        .map_err(|e| anyhow::anyhow!("simulating the demo campaign: {e}"))?;
    let id = store_demo(
        state,
        DEMO_NAME,
        "Simulated by `paracal` with the deviations identified for arm 1 in the thesis \
         (hybrid model, Table 9-2): 15 boundary poses for identification, the five EN ISO \
         9283 reference poses with 30 cycles, CMM noise 0.02 mm. Delete it when you have \
         your own campaigns.",
        "demo-arm1.csv",
        text,
    )
    .await?;
    let second_text = tokio::task::spawn_blocking(demo_second_setup_csv)
        .await?
        .map_err(|e| anyhow::anyhow!("simulating the second demo setup: {e}"))?;
    let second = store_demo(
        state,
        DEMO_SECOND_SETUP,
        "The same simulated arm measured again with the CMM set up elsewhere (base frame \
         shifted by 3, -2, 1 mm and turned 0.3 deg) at 15 poses spread over the workspace. \
         Its evaluate job applies the first demo campaign's identification with the base \
         frame re-registered: the robot's error on poses it was not calibrated on.",
        "demo-arm1-second-setup.csv",
        second_text,
    )
    .await?;
    // Enough jobs that every view has something real to show: two identification runs
    // (levels 2 and 3, side by side in the parameter and accuracy views), the observability
    // of the poses with a proposed set, a diagnosis, the self-calibration study and the stiffness studies.
    let mut queued = Vec::new();
    for body in demo_jobs() {
        let Value::Object(job) = body else { continue };
        queued.push(
            jobs::submit(state, id, job, DEMO_USER)
                .await
                .map_err(|e| anyhow::anyhow!("queuing the demo job: {e}"))?,
        );
    }
    // The evaluation needs a finished calibration: it is queued when the first
    // identification is done.
    if let Some(&calibration) = queued.first() {
        let state = state.clone();
        tokio::spawn(async move {
            if let Err(e) = evaluate_when_done(&state, second, calibration).await {
                tracing::warn!("the demo's evaluate job was not queued: {e}");
            }
        });
    }
    tracing::info!(campaign = id, "created the demo campaigns");
    Ok(())
}

/// Stores a demo campaign with its file, as an upload would.
async fn store_demo(
    state: &AppState,
    name: &str,
    description: &str,
    filename: &str,
    text: String,
) -> anyhow::Result<i64> {
    let parsed = parse_campaign(&text).map_err(|e| {
        anyhow::anyhow!(
            "the simulated demo file does not read back: {}",
            e.first().map(|e| e.to_string()).unwrap_or_default()
        )
    })?;
    let id = campaigns::insert_campaign(&state.db, name, description, DEMO_USER).await?;
    measurements::store(&state.db, id, Some(filename), &text, &parsed, DEMO_USER)
        .await
        .map_err(|e| anyhow::anyhow!("storing the demo file: {e}"))?;
    state.campaigns_changed();
    Ok(id)
}

/// Waits for the calibration job to end, then queues the demo's `evaluate` job on the second
/// setup's campaign.
async fn evaluate_when_done(
    state: &AppState,
    campaign: i64,
    calibration: i64,
) -> anyhow::Result<()> {
    let mut changes = state.jobs.subscribe();
    loop {
        let status: Option<(String,)> = sqlx::query_as("SELECT status FROM jobs WHERE id = $1")
            .bind(calibration)
            .fetch_optional(&state.db)
            .await?;
        match status.as_ref().map(|(s,)| s.as_str()) {
            Some("done") => break,
            Some("queued" | "running") => {}
            other => anyhow::bail!("the calibration job {calibration} ended as {other:?}"),
        }
        // Woken by any job's change; a timeout guards against a missed notification.
        let _ = tokio::time::timeout(std::time::Duration::from_secs(2), changes.recv()).await;
    }
    let Value::Object(job) = demo_evaluate_job(calibration) else {
        anyhow::bail!("the evaluate job is not an object")
    };
    jobs::submit(state, campaign, job, DEMO_USER)
        .await
        .map_err(|e| anyhow::anyhow!("queuing the demo's evaluate job: {e}"))?;
    Ok(())
}

/// The job queued on the second setup's campaign.
pub fn demo_evaluate_job(calibration: i64) -> Value {
    json!({"kind": "evaluate", "arm": "1", "calibration": calibration, "rebase": true})
}

/// The jobs queued on the demo campaign, in order.
pub fn demo_jobs() -> Vec<Value> {
    vec![
        json!({"kind": "identify", "arm": "1", "model": "hybrid", "level": 2, "residual": "l2"}),
        json!({"kind": "identify", "arm": "1", "model": "hybrid", "level": 3, "residual": "l2"}),
        json!({"kind": "observability", "arm": "1", "model": "hybrid"}),
        json!({"kind": "diagnose", "arm": "1", "model": "hybrid"}),
        // The thesis' verification study of self-calibration on the built-in system.
        json!({"kind": "selfcal_simulate", "trials": 200}),
        // The stiffness model: the self-weight sag map, Table 9-6 and the influence analysis
        // (20 samples instead of the thesis' 100, so the demo is ready in seconds).
        json!({"kind": "gravity_map"}),
        json!({"kind": "loadcases"}),
        json!({"kind": "stiffness_identify", "cross_validate": true}),
        json!({"kind": "influence", "samples": 20}),
    ]
}

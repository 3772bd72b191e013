//! The demo campaign: on an empty database, a campaign simulated with the thesis' arm-1
//! deviations (15 boundary poses, the five ISO 9283 reference poses with 30 cycles, CMM noise
//! 0.02 mm) and an identification job on it, so a newcomer sees real data and a real result at
//! once. The file goes through the same validation and storage as any upload, and the job
//! through the same queue.

use kinematics::campaign::{parse_campaign, write_campaign};
use kinematics::paragrip::boundary_poses_deg;
use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
use serde_json::{json, Value};

use super::{campaigns, jobs, measurements, AppState};

pub const DEMO_NAME: &str = "Demo: simulated PARAGRIP arm 1";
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
    let parsed = parse_campaign(&text).map_err(|e| {
        anyhow::anyhow!(
            "the simulated demo file does not read back: {}",
            e.first().map(|e| e.to_string()).unwrap_or_default()
        )
    })?;
    let id = campaigns::insert_campaign(
        &state.db,
        DEMO_NAME,
        "Simulated by `paracal` with the deviations identified for arm 1 in the thesis \
         (hybrid model, Table 9-2): 15 boundary poses for identification, the five EN ISO \
         9283 reference poses with 30 cycles, CMM noise 0.02 mm. Delete it when you have \
         your own campaigns.",
        DEMO_USER,
    )
    .await?;
    measurements::store(
        &state.db,
        id,
        Some("demo-arm1.csv"),
        &text,
        &parsed,
        DEMO_USER,
    )
    .await
    .map_err(|e| anyhow::anyhow!("storing the demo file: {e}"))?;
    state.campaigns_changed();
    // Enough jobs that every view has something real to show: two identification runs
    // (levels 2 and 3, side by side in the parameter and accuracy views), the observability
    // of the poses with a proposed set, a diagnosis, the self-calibration study and the stiffness studies.
    for body in demo_jobs() {
        let Value::Object(job) = body else { continue };
        jobs::submit(state, id, job, DEMO_USER)
            .await
            .map_err(|e| anyhow::anyhow!("queuing the demo job: {e}"))?;
    }
    tracing::info!(campaign = id, "created the demo campaign");
    Ok(())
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
        json!({"kind": "stiffness_identify"}),
        json!({"kind": "influence", "samples": 20}),
    ]
}

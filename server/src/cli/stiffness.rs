//! `paracal stiffness`: the stiffness model (thesis section 5) from the command line: solve a
//! structure, the gravity sag map, the identification load cases, the influence analysis.
//! The numbers come from `kinematics::stiffness::studies`, the same functions the server's
//! jobs call, so `--json` equals the job's result.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, Subcommand};

use kinematics::stiffness::arm::{self, ArmConfig, ArmStiffness};
use kinematics::stiffness::spec::{LoadSpec, StructureSpec};
use kinematics::stiffness::studies::{
    gravity_map, identify_report, influence_report, load_cases_report, no_progress, solve_report,
    structure_influence, GravityMapReport, GravityMapRequest, InfluenceReport, InfluenceRequest,
    LoadCasesReport, SolveReport, StiffnessIdentifyRequest, WorkspaceDeg,
};
use kinematics::stiffness::NodeLoad;

use super::{emit, read_text, to_json, CliError};

#[derive(Debug, Args)]
pub struct StiffnessArgs {
    #[command(subcommand)]
    pub command: StiffnessCommand,
}

#[derive(Debug, Subcommand)]
pub enum StiffnessCommand {
    /// Solve a structure (a JSON file, or the PARAGRIP arm at a pose) for loads and print every
    /// node's displacement.
    Solve(SolveArgs),
    /// The PARAGRIP arm's sag under its own weight over a grid of the workspace (thesis 5.5,
    /// Figure 5-24).
    GravityMap(GravityMapArgs),
    /// The identification load cases of Table 9-5 / 9-6: measured, the thesis' model, ours.
    Loadcases(LoadcasesArgs),
    /// Each component's share of the TCP displacement (thesis 5.4.3, eq. 5.57, Figure 5-23),
    /// for the single arm and for three arms holding one object.
    Influence(InfluenceArgs),
    /// Identify stiffness values from load tests (thesis 5.4.1: Nelder-Mead on R of eq. 5.56):
    /// the eight of Table 9-6, or your own arm's.
    Identify(IdentifyArgs),
}

#[derive(Debug, Args)]
#[command(after_help = "\
The load tests file is a JSON list, one object per test: {\"joints_deg\": [phi0, phi1, phi4], \
\"without_link3\": false, \"d0_fixed\": false, \"at\": \"joint_a\" | \"joint_b\" | \"tcp\", \
\"force_n\": [fx, fy, fz], \"axis\": \"x\" | \"y\" | \"z\", \"measured_mm\": d}. Values: drive1, \
drive4, d0_tilt, d0_main, link5, gripper_tension, gripper_parallel, gripper_perpendicular; \
the model starts from the built-in PARAGRIP arm (docs/stiffness.md).

Examples:
  paracal stiffness identify                      # Table 9-6, drives 1, 4, D0 and link 5
  paracal stiffness identify --cases tests.json --values drive1,drive4 --json
  paracal stiffness identify --cross-validate     # and each test predicted from the others")]
pub struct IdentifyArgs {
    /// Load tests (JSON); default: the eight load cases of Table 9-6.
    #[arg(long, value_name = "FILE")]
    pub cases: Option<PathBuf>,
    /// Values to identify, comma separated (default: drive1,drive4,d0_tilt,d0_main,link5).
    #[arg(long, value_name = "NAMES")]
    pub values: Option<String>,
    /// Nelder-Mead iterations at most.
    #[arg(long, default_value_t = 300)]
    pub iterations: u64,
    /// Also predict each test from the values identified on all the other tests (leave one
    /// out).
    #[arg(long)]
    pub cross_validate: bool,
    /// Threads for the cross-validation (default: one per core).
    #[arg(long, requires = "cross_validate")]
    pub threads: Option<usize>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_help = "\
Units: the structure JSON is SI (m, Pa, N/m, N m/rad; see kinematics/src/stiffness/spec.rs \
for its fields); loads are N and N m in global axes; the output is mm and deg.

Examples:
  paracal stiffness solve --structure frame.json --load tip:0,0,-1000
  paracal stiffness solve --structure frame.json --loads loads.json --json
  paracal stiffness solve --paragrip --pose 10,100,10 --gravity
  paracal stiffness solve --paragrip --pose 0,90,0 --load tcp:0,0,-46.66 --json

The PARAGRIP arm's nodes: base, d0, carrier, link1.a0, link1.a, link2.a, link2.c, \
linkk.end, link4.b0, link4.b, link3.b, link3.c, tcp.")]
pub struct SolveArgs {
    /// Structure JSON file (nodes, elements; SI units).
    #[arg(long, value_name = "FILE", conflicts_with = "paragrip")]
    pub structure: Option<PathBuf>,
    /// The PARAGRIP arm's stiffness model (Table 9-4) instead of a file; needs --pose.
    #[arg(long, requires = "pose")]
    pub paragrip: bool,
    /// Joint angles phi0,phi1,phi4 of the arm, deg.
    #[arg(long, value_name = "PHI0,PHI1,PHI4", allow_hyphen_values = true)]
    pub pose: Option<String>,
    #[command(flatten)]
    pub loads: LoadArgs,
    /// The arm's own weight (section 5.5), added to the other loads (--paragrip only).
    #[arg(long, requires = "paragrip")]
    pub gravity: bool,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_help = "\
The grid has N values per joint over the workspace box (phi0 -50..50, phi1 60..150, \
phi4 -20..45 deg by default), keeping the poses with phi1 - phi4 inside the spread \
(40..140 deg). --grid 23 gives 10,327 poses. Poses where the stiffness matrix is too \
ill-conditioned for a trustworthy result are listed as invalid with the reason.")]
pub struct GravityMapArgs {
    /// Grid values per joint (1 to 101).
    #[arg(long, default_value_t = 11)]
    pub grid: usize,
    /// Joint range phi0 MIN,MAX (deg).
    #[arg(long, value_name = "MIN,MAX", allow_hyphen_values = true)]
    pub phi0: Option<String>,
    #[arg(long, value_name = "MIN,MAX", allow_hyphen_values = true)]
    pub phi1: Option<String>,
    #[arg(long, value_name = "MIN,MAX", allow_hyphen_values = true)]
    pub phi4: Option<String>,
    /// Allowed range of phi1 - phi4 (deg).
    #[arg(long, value_name = "MIN,MAX", allow_hyphen_values = true)]
    pub spread: Option<String>,
    /// Threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Loads on a structure, by node name.
#[derive(Debug, Args)]
pub struct LoadArgs {
    /// A load NODE:FX,FY,FZ[,MX,MY,MZ] (N, N m, global axes, at the node's reference point);
    /// repeat for several.
    #[arg(
        long,
        value_name = "NODE:FX,FY,FZ[,MX,MY,MZ]",
        allow_hyphen_values = true
    )]
    pub load: Vec<String>,
    /// A JSON file with a list of loads: [{"node": "tip", "force": [0, 0, -1000],
    /// "moment": [0, 0, 0], "point": [3, 0, 0]}].
    #[arg(long, value_name = "FILE")]
    pub loads: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct LoadcasesArgs {
    /// The verification cases of Table 9-7 (8 positions x 3 load directions) with the
    /// modelled TCP displacement of each, instead of the identification cases.
    #[arg(long)]
    pub verification: bool,
    /// With --verification: a CSV of the lab's own measurements of the cases (`case, dx_mm,
    /// dy_mm, dz_mm`, the TCP displacement under the case's load), compared with the model
    /// by the statistics of thesis Table 5-2.
    #[arg(long, value_name = "FILE")]
    pub measured: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
#[command(after_help = "\
Each sample is a random pose (the arm) or a random position of the held object (the \
handling system) with a force of random direction; for each component (and each group) \
everything else is made rigid and |dx_i| / |dx| of eq. 5.57 is computed. The shares are the \
ratios normalised to sum 1 per sample, averaged. The handling system is three arms at \
120 deg around a rigid object gripped at three points (the layout is assumed; see \
docs/stiffness.md).")]
pub struct InfluenceArgs {
    /// A structure of one's own instead of the PARAGRIP arm: each element group (an
    /// element's "group", by default its type) and each element alone compliant, for the given
    /// loads, compared at the node --at.
    #[arg(long, value_name = "FILE")]
    pub structure: Option<PathBuf>,
    #[command(flatten)]
    pub loads: LoadArgs,
    /// The node whose translation is compared (with --structure; default: the first load's).
    #[arg(long, value_name = "NODE", requires = "structure")]
    pub at: Option<String>,
    /// Random samples per variant (the thesis: 100).
    #[arg(long, default_value_t = 100)]
    pub samples: usize,
    /// Magnitude of the random force, N.
    #[arg(long, default_value_t = 50.0)]
    pub force_n: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: StiffnessArgs) -> Result<(), CliError> {
    match a.command {
        StiffnessCommand::Solve(a) => solve(a),
        StiffnessCommand::GravityMap(a) => map(a),
        StiffnessCommand::Loadcases(a) => loadcases(a),
        StiffnessCommand::Influence(a) => influence(a),
        StiffnessCommand::Identify(a) => identify(a),
    }
}

/// Numbers separated by commas, `count` of them (or one of `counts`), for the flag `flag`.
fn numbers(text: &str, flag: &str, counts: &[usize]) -> Result<Vec<f64>, CliError> {
    let v: Vec<f64> = text
        .split(',')
        .map(|x| {
            let x = x.trim();
            x.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| CliError::input(format!("{flag}: '{x}' is not a finite number")))
        })
        .collect::<Result<_, _>>()?;
    if !counts.contains(&v.len()) {
        let want: Vec<String> = counts.iter().map(|c| c.to_string()).collect();
        return Err(CliError::input(format!(
            "{flag}: {} values in '{text}', expected {}",
            v.len(),
            want.join(" or ")
        )));
    }
    Ok(v)
}

/// `NODE:FX,FY,FZ[,MX,MY,MZ]`.
fn parse_load(text: &str) -> Result<LoadSpec, CliError> {
    let (node, rest) = text.split_once(':').ok_or_else(|| {
        CliError::input(format!(
            "--load '{text}': write NODE:FX,FY,FZ or NODE:FX,FY,FZ,MX,MY,MZ"
        ))
    })?;
    let v = numbers(rest, &format!("--load {node}"), &[3, 6])?;
    Ok(LoadSpec {
        node: node.trim().to_string(),
        force: [v[0], v[1], v[2]],
        moment: if v.len() == 6 {
            [v[3], v[4], v[5]]
        } else {
            [0.0; 3]
        },
        point: None,
    })
}

fn read_loads(a: &LoadArgs) -> Result<Vec<LoadSpec>, CliError> {
    let mut loads: Vec<LoadSpec> = a
        .load
        .iter()
        .map(|l| parse_load(l))
        .collect::<Result<_, _>>()?;
    if let Some(path) = &a.loads {
        let text = read_text(path)?;
        let list: Vec<LoadSpec> = serde_json::from_str(&text)
            .map_err(|e| CliError::input(format!("{}: {e}", path.display())))?;
        loads.extend(list);
    }
    Ok(loads)
}

fn solve(a: SolveArgs) -> Result<(), CliError> {
    let loads = read_loads(&a.loads)?;
    let report = if a.paragrip {
        let pose = a
            .pose
            .as_deref()
            .ok_or_else(|| CliError::input("--paragrip needs --pose PHI0,PHI1,PHI4"))?;
        let q = numbers(pose, "--pose", &[3])?;
        if let Some((name, v)) = kinematics::paragrip::JOINTS
            .iter()
            .zip(&q)
            .find(|(_, v)| v.abs() > 360.0)
        {
            return Err(CliError::input(format!(
                "--pose: {name} {v:e} deg is not a joint angle (within -360..360 deg)"
            )));
        }
        let arm = ArmStiffness::default();
        let p = arm
            .pose(
                &q.iter().map(|v| v.to_radians()).collect::<Vec<_>>(),
                ArmConfig::default(),
            )
            .map_err(|e| CliError::input(format!("--pose: {e}")))?;
        let mut node_loads = resolve_loads(&p.structure, &loads)?;
        if a.gravity {
            node_loads.extend(p.gravity_loads());
        }
        if node_loads.is_empty() {
            return Err(CliError::input(
                "no load: give --load NODE:FX,FY,FZ, --loads FILE or --gravity",
            ));
        }
        solve_report(
            &p.structure,
            &node_loads,
            &format!(
                "paragrip arm at phi0 {} phi1 {} phi4 {} deg",
                q[0], q[1], q[2]
            ),
            Some((arm::node::TCP, p.tcp)),
        )
        .map_err(|e| CliError::failed(e.to_string()))?
    } else {
        let path = a.structure.as_ref().ok_or_else(|| {
            CliError::input("give --structure FILE (a structure JSON) or --paragrip --pose ...")
        })?;
        let s = read_structure(path)?;
        if loads.is_empty() {
            return Err(CliError::input(
                "no load: give --load NODE:FX,FY,FZ or --loads FILE",
            ));
        }
        let node_loads = resolve_loads(&s, &loads)?;
        solve_report(&s, &node_loads, &path.display().to_string(), None)
            .map_err(|e| CliError::failed(e.to_string()))?
    };
    if a.json {
        outln!("{}", to_json(&report));
    } else {
        out!("{}", solve_text(&report));
    }
    Ok(())
}

/// Reads and builds a structure JSON file; errors name the file.
fn read_structure(path: &Path) -> Result<kinematics::stiffness::Structure, CliError> {
    let text = read_text(path)?;
    StructureSpec::from_json(&text)
        .and_then(|spec| spec.build())
        .map_err(|e| CliError::input(format!("{}: {e}", path.display())))
}

/// Loads by node name on a built structure.
fn resolve_loads(
    s: &kinematics::stiffness::Structure,
    loads: &[LoadSpec],
) -> Result<Vec<NodeLoad>, CliError> {
    let names: Vec<&str> = s.nodes.iter().map(|n| n.name.as_str()).collect();
    kinematics::stiffness::spec::resolve_loads(&names, loads).map_err(|e| match e {
        kinematics::stiffness::StiffnessError::Invalid(m) => CliError::input(m),
        other => CliError::input(other.to_string()),
    })
}

fn solve_text(r: &SolveReport) -> String {
    let mut s = format!(
        "{}: {} DOF, {}, {} solve(s) (last change {:.1e}), residual {:.1e}, {} free mode(s) pinned\n",
        r.structure, r.dofs, r.method, r.solves, r.last_change, r.residual, r.free_modes
    );
    s.push_str(&format!(
        "{:<14} {:>11} {:>11} {:>11}   {:>11} {:>11} {:>11}\n",
        "node", "ux mm", "uy mm", "uz mm", "rx deg", "ry deg", "rz deg"
    ));
    for n in &r.nodes {
        let t = n.translation_mm;
        let d = n.rotation_deg;
        s.push_str(&format!(
            "{:<14} {:>11.5} {:>11.5} {:>11.5}   {:>11.6} {:>11.6} {:>11.6}\n",
            n.name, t[0], t[1], t[2], d[0], d[1], d[2]
        ));
    }
    // Cut loads in the element frames; a rigid direction's load is not computed ("rigid").
    s.push_str(&format!(
        "\n{:<22} {:>10} {:>10} {:>10}   {:>10} {:>10} {:>10}\n",
        "element cut load", "Fx N", "Fy N", "Fz N", "Mx N m", "My N m", "Mz N m"
    ));
    let value = |v: Option<f64>| match v {
        Some(v) => format!("{v:>10.3}"),
        None => format!("{:>10}", "rigid"),
    };
    for e in &r.elements {
        let f: Vec<String> = e.force_n.iter().map(|&v| value(v)).collect();
        let m: Vec<String> = e.moment_nm.iter().map(|&v| value(v)).collect();
        s.push_str(&format!(
            "{:<22} {} {} {}   {} {} {}\n",
            e.name, f[0], f[1], f[2], m[0], m[1], m[2]
        ));
    }
    if let (Some(t), Some(p)) = (r.tcp_mm, r.tcp_position_mm) {
        s.push_str(&format!(
            "TCP at ({:.1}, {:.1}, {:.1}) mm moves ({:.5}, {:.5}, {:.5}) mm\n",
            p[0], p[1], p[2], t[0], t[1], t[2]
        ));
    }
    s
}

fn range(text: &Option<String>, flag: &str, default: [f64; 2]) -> Result<[f64; 2], CliError> {
    match text {
        None => Ok(default),
        Some(t) => {
            let v = numbers(t, flag, &[2])?;
            Ok([v[0], v[1]])
        }
    }
}

fn threads(n: Option<usize>) -> Result<paracal::parallel::Threads, CliError> {
    match n {
        Some(0) => Err(CliError::input("--threads: at least 1")),
        Some(t) => Ok(paracal::parallel::Threads::new(t)),
        None => Ok(paracal::parallel::Threads::default()),
    }
}

fn map(a: GravityMapArgs) -> Result<(), CliError> {
    let d = WorkspaceDeg::from(&kinematics::paragrip::Workspace::default());
    let ws = WorkspaceDeg {
        phi0_deg: range(&a.phi0, "--phi0", d.phi0_deg)?,
        phi1_deg: range(&a.phi1, "--phi1", d.phi1_deg)?,
        phi4_deg: range(&a.phi4, "--phi4", d.phi4_deg)?,
        spread_deg: range(&a.spread, "--spread", d.spread_deg)?,
    };
    let req = GravityMapRequest {
        grid: a.grid,
        workspace: ws,
    };
    req.validate()
        .map_err(|e| CliError::input(format!("--{}", e.replace("_deg", ""))))?;
    let runner = threads(a.threads)?;
    let t = Instant::now();
    let report = gravity_map(&ArmStiffness::default(), &req, &runner, &no_progress)
        .ok_or_else(|| CliError::failed("the gravity map did not finish"))?;
    let elapsed = t.elapsed().as_secs_f64();
    emit(&report, a.out.as_ref(), a.json, map_text)?;
    if !a.json {
        eprintln!(
            "{} poses in {:.3} s on {} thread(s)",
            report.poses.len(),
            elapsed,
            runner.threads
        );
    }
    Ok(())
}

fn map_text(r: &GravityMapReport) -> String {
    let mut s = format!(
        "gravity sag of the PARAGRIP arm: {} poses ({} per joint), {} invalid\n",
        r.poses.len(),
        r.grid,
        r.invalid_poses
    );
    for (name, st) in [("vertical", r.vertical_mm), ("horizontal", r.horizontal_mm)] {
        match st {
            Some(st) => s.push_str(&format!(
                "  {name:<10} min {:.3} mm, mean {:.3} mm, max {:.3} mm\n",
                st.min, st.mean, st.max
            )),
            None => s.push_str(&format!("  {name:<10} no valid pose\n")),
        }
    }
    s.push_str("  (thesis 5.5: vertical 0.15-1.28 mm, mean 0.63 mm; horizontal 0.01-1.20 mm, mean 0.25 mm)\n");
    for p in r.poses.iter().filter(|p| !p.valid).take(10) {
        s.push_str(&format!(
            "  invalid {:?} deg: {}\n",
            p.joints_deg,
            p.reason.as_deref().unwrap_or("")
        ));
    }
    s
}

fn loadcases(a: LoadcasesArgs) -> Result<(), CliError> {
    if a.measured.is_some() && !a.verification {
        return Err(CliError::input(
            "--measured: the measurements of the verification cases go with --verification",
        ));
    }
    if a.verification {
        // Read the measurements first: a bad file is an error before anything is solved.
        let measured = match &a.measured {
            Some(path) => {
                let text = super::read_text(path)?;
                Some(
                    kinematics::stiffness::verification::parse_measured(&text).map_err(
                        |errors| {
                            CliError::input(format!(
                                "{}: {}",
                                path.display(),
                                super::csv_errors_text(&errors)
                            ))
                        },
                    )?,
                )
            }
            None => None,
        };
        let mut r = kinematics::stiffness::studies::verification_report(&ArmStiffness::default())
            .map_err(|e| CliError::failed(e.to_string()))?;
        if let Some(m) = &measured {
            let path = a
                .measured
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default();
            kinematics::stiffness::verification::add_measured(&mut r, m)
                .map_err(|e| CliError::input(format!("{path}: {e}")))?;
        }
        if a.json {
            outln!("{}", to_json(&r));
        } else {
            out!("{}", verification_text(&r));
        }
        return Ok(());
    }
    let r =
        load_cases_report(&ArmStiffness::default()).map_err(|e| CliError::failed(e.to_string()))?;
    if a.json {
        outln!("{}", to_json(&r));
    } else {
        out!("{}", loadcases_text(&r));
    }
    Ok(())
}

fn identify(a: IdentifyArgs) -> Result<(), CliError> {
    let mut req = StiffnessIdentifyRequest {
        iterations: a.iterations,
        cross_validate: a.cross_validate,
        ..StiffnessIdentifyRequest::default()
    };
    if let Some(p) = &a.values {
        req.values = p.split(',').map(|x| x.trim().to_string()).collect();
    }
    if let Some(path) = &a.cases {
        let text = read_text(path)?;
        req.cases = Some(serde_json::from_str(&text).map_err(|e| {
            CliError::input(format!(
                "{}: {}",
                path.display(),
                kinematics::workflow::plain_serde(&e.to_string())
            ))
        })?);
    }
    req.validate().map_err(|e| {
        let flag = e.split(':').next().unwrap_or("");
        match flag {
            "values" | "iterations" => CliError::input(format!("--{e}")),
            _ => CliError::input(format!(
                "{}: {e}",
                a.cases
                    .as_ref()
                    .map_or("Table 9-6".into(), |p| p.display().to_string())
            )),
        }
    })?;
    let runner = threads(a.threads)?;
    let r = identify_report(&ArmStiffness::default(), &req, &runner, &no_progress)
        .map_err(CliError::failed)?;
    if a.json {
        outln!("{}", to_json(&r));
        return Ok(());
    }
    outln!("{:<22} {:>12} {:>12}  unit", "value", "start", "identified");
    for p in &r.values {
        outln!(
            "{:<22} {:>12.4e} {:>12.4e}  {}",
            p.name,
            p.start,
            p.identified,
            p.unit
        );
    }
    outln!(
        "\n{:>4} {:>10} {:>10} {:>10}",
        "case",
        "measured",
        "before",
        "after"
    );
    for c in &r.cases {
        outln!(
            "{:>4} {:>10.3} {:>10.3} {:>10.3}",
            c.case,
            c.measured_mm,
            c.before_mm,
            c.after_mm
        );
    }
    outln!(
        "\nR (eq. 5.56): {:.4} before, {:.4} after ({} iterations; {})",
        r.residual_before,
        r.residual_after,
        r.iterations,
        if r.source == "given" {
            "your load tests"
        } else {
            "Table 9-6"
        }
    );
    if let Some(cv) = &r.cross_validation {
        out!("{}", cross_validation_text(cv));
    }
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

fn cross_validation_text(cv: &kinematics::stiffness::studies::CrossValidation) -> String {
    let mut s = format!(
        "\nEach test predicted from the values identified on the others (leave one out):\n\
         {:>4} {:>10} {:>10} {:>10}\n",
        "case", "measured", "predicted", "deviation"
    );
    for h in &cv.cases {
        match h.predicted_mm {
            Some(p) => {
                s += &format!(
                    "{:>4} {:>10.3} {:>10.3} {:>10.3}\n",
                    h.case,
                    h.measured_mm,
                    p,
                    p - h.measured_mm
                )
            }
            None => {
                s += &format!(
                    "{:>4} {:>10.3} {:>10} {:>10}  not predicted: {}\n",
                    h.case,
                    h.measured_mm,
                    "-",
                    "-",
                    h.not_predicted.as_deref().unwrap_or("")
                )
            }
        }
    }
    match (cv.residual, cv.mean_deviation_mm, cv.max_deviation_mm) {
        (Some(r), Some(mean), Some(max)) => {
            s += &format!(
                "Out of sample, {} of {} tests: R (eq. 5.56) {r:.4}, |deviation| mean {mean:.3} \
                 mm, largest {max:.3} mm\n",
                cv.predicted,
                cv.cases.len()
            )
        }
        _ => s += "No test could be predicted from the others.\n",
    }
    s
}

fn verification_text(r: &kinematics::stiffness::studies::VerificationReport) -> String {
    let mut s = format!(
        "{:>4} {:>3}  {:>24}  {:>4} {:>8}  {:>26}  {:>8}\n",
        "case", "pos", "phi0 phi1 phi4 (deg)", "load", "F (N)", "displacement x y z (mm)", "along"
    );
    for c in &r.cases {
        let j = c.joints_deg;
        let d = c.modelled_mm;
        s.push_str(&format!(
            "{:>4} {:>3}  {:>7.2} {:>7.2} {:>7.2}  {:>4} {:>8.2}  {:>8.4} {:>8.4} {:>8.4}  {:>8.4}\n",
            c.case,
            c.position,
            j[0],
            j[1],
            j[2],
            c.axis,
            c.force_n.iter().sum::<f64>(),
            d[0],
            d[1],
            d[2],
            c.along_load_mm
        ));
    }
    for n in &r.notes {
        s.push_str(&format!("note: {n}\n"));
    }
    if let Some(m) = &r.measured {
        s.push_str(&format!(
            "\nmeasured against modelled ({} cases):\n{:>4} {:>3} {:>4}  {:>26}  {:>26}  {:>8}\n",
            m.cases.len(),
            "case",
            "pos",
            "load",
            "measured x y z (mm)",
            "deviation x y z (mm)",
            "|dr|"
        ));
        for c in &m.cases {
            let (d, e) = (c.measured_mm, c.deviation_mm);
            s.push_str(&format!(
                "{:>4} {:>3} {:>4}  {:>8.4} {:>8.4} {:>8.4}  {:>8.4} {:>8.4} {:>8.4}  {:>8.4}\n",
                c.case, c.position, c.axis, d[0], d[1], d[2], e[0], e[1], e[2], c.deviation_norm_mm
            ));
        }
        s.push_str("Table 5-2 statistics (mm)    |dx|    |dy|    |dz|    |dr|\n");
        for (what, ours, thesis) in [
            ("minimum", m.stats.min_mm, m.thesis.min_mm),
            ("mean", m.stats.mean_mm, m.thesis.mean_mm),
            ("maximum", m.stats.max_mm, m.thesis.max_mm),
        ] {
            s.push_str(&format!(
                "  {what:<9} this lab    {:>7.3} {:>7.3} {:>7.3} {:>7.3}\n  {:<9} thesis      {:>7.2} {:>7.2} {:>7.2} {:>7.2}\n",
                ours[0], ours[1], ours[2], ours[3], "", thesis[0], thesis[1], thesis[2], thesis[3]
            ));
        }
        s.push_str(&format!(
            "mean deviation {:.3} mm = {:.0} % of the mean measured displacement {:.3} mm \
             (thesis: 0.13 mm, 10 %)\n",
            m.stats.mean_mm[3],
            100.0 * m.mean_deviation_share,
            m.mean_measured_mm
        ));
    }
    s
}

fn loadcases_text(r: &LoadCasesReport) -> String {
    let mut s = format!(
        "{:>4}  {:<32} {:<8} {:>4} {:>10} {:>10} {:>10}\n",
        "case", "structure", "at", "axis", "measured", "thesis", "ours"
    );
    for c in &r.cases {
        s.push_str(&format!(
            "{:>4}  {:<32} {:<8} {:>4} {:>10.3} {:>10.3} {:>10.3}\n",
            c.case, c.structure, c.at, c.axis, c.measured_mm, c.thesis_modelled_mm, c.modelled_mm
        ));
    }
    s.push_str(&format!(
        "residual R (eq. 5.56): ours {:.3}, the thesis' model {:.3}\n",
        r.residual, r.thesis_residual
    ));
    s
}

fn influence(a: InfluenceArgs) -> Result<(), CliError> {
    if let Some(path) = &a.structure {
        return structure_influence_cli(path, &a);
    }
    if !a.loads.load.is_empty() || a.loads.loads.is_some() {
        return Err(CliError::input(
            "--load and --loads go with --structure; the PARAGRIP arm's analysis draws its own \
             random forces",
        ));
    }
    let req = InfluenceRequest {
        samples: a.samples,
        force_n: a.force_n,
        seed: a.seed,
    };
    req.validate()
        .map_err(|e| CliError::input(format!("--{}", e.replace('_', "-"))))?;
    let runner = threads(a.threads)?;
    let t = Instant::now();
    let r = influence_report(&ArmStiffness::default(), &req, &runner, &no_progress)
        .ok_or_else(|| CliError::failed("the influence analysis did not finish"))?;
    if a.json {
        outln!("{}", to_json(&r));
    } else {
        out!("{}", influence_text(&r));
        eprintln!(
            "{:.2} s on {} thread(s)",
            t.elapsed().as_secs_f64(),
            runner.threads
        );
    }
    Ok(())
}

fn structure_influence_cli(path: &Path, a: &InfluenceArgs) -> Result<(), CliError> {
    let s = read_structure(path)?;
    let loads = read_loads(&a.loads)?;
    if loads.is_empty() {
        return Err(CliError::input(
            "no load: give --load NODE:FX,FY,FZ or --loads FILE",
        ));
    }
    let node_loads = resolve_loads(&s, &loads)?;
    let at = a.at.as_deref().unwrap_or(&loads[0].node);
    let at = s
        .nodes
        .iter()
        .position(|n| n.name == at)
        .ok_or_else(|| CliError::input(format!("--at: unknown node '{at}'")))?;
    let r = structure_influence(&s, &node_loads, &path.display().to_string(), at)
        .map_err(|e| CliError::failed(e.to_string()))?;
    if a.json {
        outln!("{}", to_json(&r));
        return Ok(());
    }
    let pct = |v: f64| format!("{:.1} %", 100.0 * v);
    let d = r.displacement_mm;
    out!(
        "{}: node {} moves ({:.5}, {:.5}, {:.5}) mm; each alone compliant (eq. 5.57):\n",
        r.structure,
        r.at,
        d[0],
        d[1],
        d[2]
    );
    for (title, list) in [("group", &r.groups), ("element", &r.elements)] {
        out!("  {:<22} {:>8} {:>10}\n", title, "share", "|dx_i|/|dx|");
        for g in list {
            out!("  {:<22} {:>8} {:>10.4}\n", g.name, pct(g.share), g.ratio);
        }
    }
    Ok(())
}

fn influence_text(r: &InfluenceReport) -> String {
    let pct = |v: f64| format!("{:.1} %", 100.0 * v);
    let mut s = String::new();
    for v in &r.variants {
        s.push_str(&format!(
            "{} ({} samples used, {} skipped): {}\n",
            v.variant, v.samples_used, v.samples_skipped, v.description
        ));
        s.push_str(&format!(
            "  {:<14} {:>8} {:>8}\n",
            "group", "share", "thesis"
        ));
        for g in &v.groups {
            s.push_str(&format!(
                "  {:<14} {:>8} {:>8}\n",
                g.name,
                pct(g.share),
                g.thesis_share.map(pct).unwrap_or_else(|| "-".into())
            ));
        }
        s.push_str(&format!(
            "  {:<14} {:<13} {:>8} {:>9}\n",
            "component", "group", "share", "in group"
        ));
        for c in &v.components {
            s.push_str(&format!(
                "  {:<14} {:<13} {:>8} {:>9}\n",
                c.name,
                c.group,
                pct(c.share),
                pct(c.share_in_group)
            ));
        }
    }
    s
}

//! Measurement reduction (thesis 4.3): sphere fit of the adapter LEDs, registration on the
//! reference marks, burst reduction into a campaign, drift of the reference LED. Simulated
//! data with fixed seeds; noise levels of thesis Tables 4-2 and 4-3.

use kinematics::campaign::{parse_campaign, write_campaign};
use kinematics::measure::{
    drift_csv, reduce_csv, register, register_csv, sphere_fit_csv, DriftOptions, MeasureError,
    MeasuredMark, NominalFrame, NominalMark, ReduceOptions, RigidTransform, SphereFitOptions,
};
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

fn noisy(rng: &mut StdRng, p: Vector3<f64>, sigma: f64) -> Vector3<f64> {
    if sigma == 0.0 {
        return p;
    }
    let n = Normal::new(0.0, sigma).expect("sigma > 0");
    p + Vector3::new(n.sample(rng), n.sample(rng), n.sample(rng))
}

fn led_csv(paths: &[(String, Vec<Vector3<f64>>)]) -> String {
    let mut s = String::from("led,t_s,x_mm,y_mm,z_mm\n");
    let mut t = 0.0;
    for (led, pts) in paths {
        for p in pts {
            s.push_str(&format!("{led},{t:.2},{:.5},{:.5},{:.5}\n", p.x, p.y, p.z));
            t += 0.02;
        }
    }
    s
}

/// Three LEDs on an adapter turned about the three wrist axes in turn, +-`sweep` degrees
/// each (thesis Figure 4-9), seen ~3 m from the camera.
fn adapter_paths(seed: u64, center: Vector3<f64>, sigma: f64, sweep: f64) -> String {
    let mut rng = StdRng::seed_from_u64(seed);
    let offsets = [
        Vector3::new(60.0, 10.0, 25.0),
        Vector3::new(-20.0, 70.0, 30.0),
        Vector3::new(15.0, -35.0, 75.0),
    ];
    let axes = [Vector3::z_axis(), Vector3::y_axis(), Vector3::x_axis()];
    let mut paths = Vec::new();
    for (k, v) in offsets.iter().enumerate() {
        let mut pts = Vec::new();
        for axis in &axes {
            for i in 0..=40 {
                let angle = (-sweep + 2.0 * sweep * i as f64 / 40.0).to_radians();
                let p = center + Rotation3::from_axis_angle(axis, angle) * v;
                pts.push(noisy(&mut rng, p, sigma));
            }
        }
        paths.push((format!("{}", k + 1), pts));
    }
    led_csv(&paths)
}

fn degenerate(r: Result<impl std::fmt::Debug, MeasureError>) -> String {
    match r {
        Err(MeasureError::Degenerate { message }) => message,
        other => panic!("expected a degenerate-geometry error, got {other:?}"),
    }
}

fn input_errors<T: std::fmt::Debug>(
    r: Result<T, MeasureError>,
) -> Vec<kinematics::campaign::CsvError> {
    match r {
        Err(MeasureError::Input { errors }) => errors,
        other => panic!("expected input errors, got {other:?}"),
    }
}

fn has(errors: &[kinematics::campaign::CsvError], line: usize, column: Option<&str>) -> bool {
    errors
        .iter()
        .any(|e| e.line == line && e.column.as_deref() == column)
}

#[test]
fn sphere_fit_recovers_the_wrist_centre_within_its_std() {
    let truth = Vector3::new(120.0, -340.0, 3100.0);
    let mut within_1 = 0;
    let mut total = 0;
    let mut worst: f64 = 0.0;
    let mut rms_sum = 0.0;
    let seeds = 40;
    for seed in 0..seeds {
        let text = adapter_paths(seed, truth, 0.02, 45.0);
        let r = sphere_fit_csv(&text, &SphereFitOptions::default()).expect("fits");
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
        assert_eq!(r.leds.len(), 3);
        for a in 0..3 {
            let z = (r.tcp_mm[a] - truth[a]) / r.tcp_std_mm[a];
            worst = worst.max(z.abs());
            within_1 += usize::from(z.abs() < 1.0);
            total += 1;
        }
        for led in &r.leds {
            assert!(led.arc_deg > 85.0 && led.arc_deg < 120.0, "{}", led.arc_deg);
            for a in 0..3 {
                let z = (led.center_mm[a] - truth[a]) / led.center_std_mm[a];
                assert!(z.abs() < 5.0, "LED {} axis {a}: z = {z}", led.led);
            }
        }
        rms_sum += r.rms_mm;
    }
    let coverage = within_1 as f64 / total as f64;
    eprintln!(
        "sphere fit: 1-sigma coverage {coverage:.3} over {total}, worst |z| {worst:.2}, \
         mean rms {:.4} mm",
        rms_sum / seeds as f64
    );
    // A normal error is within 1 sigma 68 % of the time.
    assert!((0.55..=0.82).contains(&coverage), "coverage {coverage}");
    assert!(worst < 4.5, "worst |z| {worst}");
    // The radial rms of isotropic 0.02 mm noise is 0.02 mm.
    let rms = rms_sum / seeds as f64;
    assert!((rms - 0.02).abs() < 0.002, "rms {rms}");
}

#[test]
fn sphere_fit_std_is_small_for_a_good_adapter_path() {
    let truth = Vector3::new(0.0, 0.0, 4000.0);
    let r = sphere_fit_csv(
        &adapter_paths(7, truth, 0.02, 45.0),
        &SphereFitOptions::default(),
    )
    .expect("fits");
    eprintln!("tcp std {:?} mm", r.tcp_std_mm);
    for s in r.tcp_std_mm {
        assert!(s > 0.0 && s < 0.02, "{s}");
    }
    assert_eq!(r.joint_radius_mm.len(), 3);
    assert!((r.joint_radius_mm[0] - Vector3::<f64>::new(60.0, 10.0, 25.0).norm()).abs() < 0.02);
}

#[test]
fn full_sphere_is_fitted_exactly() {
    let mut rng = StdRng::seed_from_u64(11);
    let c = Vector3::new(-500.0, 250.0, 3500.0);
    let pts: Vec<Vector3<f64>> = (0..500)
        .map(|_| {
            let d = loop {
                let v = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                if v.norm() > 0.1 && v.norm() <= 1.0 {
                    break v.normalize();
                }
            };
            c + d * 50.0
        })
        .collect();
    let r =
        sphere_fit_csv(&led_csv(&[("A".into(), pts)]), &SphereFitOptions::default()).expect("fits");
    let led = &r.leds[0];
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    assert!(led.arc_deg > 175.0, "{}", led.arc_deg);
    assert!((led.radius_mm - 50.0).abs() < 1e-4, "{}", led.radius_mm);
    for a in 0..3 {
        assert!((r.tcp_mm[a] - c[a]).abs() < 1e-4);
        assert!((led.center_mm[a] - c[a]).abs() < 1e-4);
    }
    assert!(led.rms_mm < 1e-4);
}

#[test]
fn thirty_degree_arc_gives_a_warning_and_an_honest_std() {
    let c = Vector3::new(100.0, 200.0, 3000.0);
    let r_true = 80.0;
    let pole = Vector3::new(0.3, -0.2, -1.0).normalize();
    let u = pole.cross(&Vector3::x()).normalize();
    let w = pole.cross(&u);
    let mut misses = 0;
    for seed in 0..10 {
        let mut rng = StdRng::seed_from_u64(100 + seed);
        let pts: Vec<Vector3<f64>> = (0..400)
            .map(|_| {
                // Uniform on a cap of 15 deg half-angle: a 30 deg arc across.
                let cos_max = 15f64.to_radians().cos();
                let ct = rng.random_range(cos_max..1.0);
                let st = (1.0 - ct * ct).sqrt();
                let ph = rng.random_range(0.0..std::f64::consts::TAU);
                let d = pole * ct + (u * ph.cos() + w * ph.sin()) * st;
                noisy(&mut rng, c + d * r_true, 0.02)
            })
            .collect();
        let r = sphere_fit_csv(&led_csv(&[("1".into(), pts)]), &SphereFitOptions::default())
            .expect("a 30 deg cap still determines a centre, loosely");
        let led = &r.leds[0];
        assert!(
            led.arc_deg > 27.0 && led.arc_deg <= 30.5,
            "arc {}",
            led.arc_deg
        );
        assert!(
            r.warnings.iter().any(|w| w.contains("deg of arc")),
            "{:?}",
            r.warnings
        );
        let std = r.tcp_std_mm;
        if seed == 0 {
            eprintln!(
                "30 deg cap: centre std {std:?} mm, arc {:.1} deg",
                led.arc_deg
            );
        }
        // The std along the cap's axis is much larger than for a wide path.
        // (0.005 mm for the +-45 deg adapter path of the same noise.)
        assert!(std.iter().any(|s| *s > 0.05), "{std:?}");
        for a in 0..3 {
            let z = (r.tcp_mm[a] - c[a]) / std[a];
            assert!(z.abs() < 5.0, "seed {seed} axis {a}: z = {z}");
            misses += usize::from(z.abs() > 2.0);
        }
    }
    assert!(misses <= 4, "{misses} of 30 beyond 2 sigma");
}

#[test]
fn collinear_path_is_refused() {
    let pts: Vec<Vector3<f64>> = (0..50)
        .map(|i| Vector3::new(10.0 + i as f64, 20.0 + 2.0 * i as f64, 3000.0 - i as f64))
        .collect();
    let m = degenerate(sphere_fit_csv(
        &led_csv(&[("7".into(), pts)]),
        &SphereFitOptions::default(),
    ));
    assert!(
        m.contains("collinear") && m.contains("LED \"7\"") && m.contains("lines 2-51"),
        "{m}"
    );
}

#[test]
fn planar_path_is_refused() {
    // One wrist axis only: each LED traces a circle, which lies on every sphere centred on
    // its axis.
    let mut rng = StdRng::seed_from_u64(3);
    let c = Vector3::new(0.0, 0.0, 3000.0);
    let v = Vector3::new(60.0, 0.0, 20.0);
    let pts: Vec<Vector3<f64>> = (0..=90)
        .map(|i| {
            let a = (-45.0 + i as f64).to_radians();
            noisy(
                &mut rng,
                c + Rotation3::from_axis_angle(&Vector3::z_axis(), a) * v,
                0.02,
            )
        })
        .collect();
    let m = degenerate(sphere_fit_csv(
        &led_csv(&[("1".into(), pts)]),
        &SphereFitOptions::default(),
    ));
    assert!(m.contains("planar") || m.contains("undetermined"), "{m}");
}

#[test]
fn sphere_fit_needs_enough_points() {
    let pts = vec![
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(-1.0, 0.0, 0.0),
    ];
    let m = degenerate(sphere_fit_csv(
        &led_csv(&[("1".into(), pts)]),
        &SphereFitOptions::default(),
    ));
    assert!(m.contains("at least 6"), "{m}");
}

#[test]
fn sphere_fit_input_errors_name_line_and_column() {
    let e = input_errors(sphere_fit_csv(
        "led,x_mm,y_mm\n1,2,3\n",
        &SphereFitOptions::default(),
    ));
    assert!(has(&e, 1, Some("z_mm")), "{e:?}");
    let text = "led,t_s,x_mm,y_mm,z_mm\n1,0,1,2,3\n1,0.02,1,abc,3\n,0.04,1,2,3\n1,x,1,2,3\n\
                1,0.1,\"1,5\",2,3\n1,0.1,1,2,1e9\n";
    let e = input_errors(sphere_fit_csv(text, &SphereFitOptions::default()));
    assert_eq!(e.len(), 5, "{e:#?}");
    assert!(has(&e, 3, Some("y_mm")));
    assert!(has(&e, 4, Some("led")));
    assert!(has(&e, 5, Some("t_s")));
    assert!(has(&e, 6, Some("x_mm")));
    assert!(has(&e, 7, Some("x_mm")));
    let comma = e.iter().find(|e| e.line == 6).map(|e| e.to_string());
    assert!(
        comma
            .as_deref()
            .is_some_and(|m| m.contains("decimal separator")),
        "{comma:?}"
    );
    let e = input_errors(sphere_fit_csv(
        "led;x_mm;y_mm;z_mm\n1;2;3;4\n",
        &SphereFitOptions::default(),
    ));
    assert!(has(&e, 1, None) && e[0].message.contains("comma"), "{e:?}");
    let e = input_errors(sphere_fit_csv("", &SphereFitOptions::default()));
    assert_eq!(e[0].to_string(), "empty file");
    let e = input_errors(sphere_fit_csv(
        "led,x_mm,y_mm,z_mm\n1,2,3\n",
        &SphereFitOptions::default(),
    ));
    assert!(has(&e, 2, None), "{e:?}");
    // CRLF, BOM and quoted fields are accepted.
    let text = "\u{feff}led,x_mm,y_mm,z_mm\r\n\"1\",1,0,0\r\n";
    let m = degenerate(sphere_fit_csv(text, &SphereFitOptions::default()));
    assert!(m.contains("1 points"), "{m}");
}

// ---------------------------------------------------------------------------------------
// Registration
// ---------------------------------------------------------------------------------------

fn random_transform(rng: &mut StdRng) -> (Matrix3<f64>, Vector3<f64>) {
    let axis = Unit::new_normalize(Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    ));
    let r = Rotation3::from_axis_angle(&axis, rng.random_range(-3.0..3.0));
    let t = Vector3::new(
        rng.random_range(-3000.0..3000.0),
        rng.random_range(-3000.0..3000.0),
        rng.random_range(-3000.0..3000.0),
    );
    (*r.matrix(), t)
}

/// Marks on a frame about 1.5 m wide, not coplanar (robot frame).
fn frame_marks(n: usize, rng: &mut StdRng) -> Vec<Vector3<f64>> {
    (0..n)
        .map(|_| {
            Vector3::new(
                rng.random_range(-800.0..800.0),
                rng.random_range(-800.0..800.0),
                rng.random_range(0.0..600.0),
            )
        })
        .collect()
}

/// Probed marks in the camera frame (the inverse transform of the nominal ones) and the
/// nominal frame.
fn marks_for(
    nominal: &[Vector3<f64>],
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    sigma: f64,
    rng: &mut StdRng,
) -> (Vec<MeasuredMark>, NominalFrame) {
    let measured = nominal
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let a = noisy(rng, r.transpose() * (b - t), sigma);
            MeasuredMark {
                mark: format!("M{}", i + 1),
                line: i + 2,
                position_mm: [a.x, a.y, a.z],
            }
        })
        .collect();
    let frame = NominalFrame {
        frame: Some("0".into()),
        marks: nominal
            .iter()
            .enumerate()
            .map(|(i, b)| NominalMark {
                mark: format!("M{}", i + 1),
                position_mm: [b.x, b.y, b.z],
            })
            .collect(),
    };
    (measured, frame)
}

#[test]
fn registration_recovers_a_known_transform_exactly() {
    for seed in 0..10 {
        let mut rng = StdRng::seed_from_u64(seed);
        let (r, t) = random_transform(&mut rng);
        for n in [3, 4, 8] {
            let nominal = frame_marks(n, &mut rng);
            let (measured, frame) = marks_for(&nominal, &r, &t, 0.0, &mut rng);
            let rep = register(&measured, &frame).expect("registers");
            for i in 0..3 {
                for j in 0..3 {
                    assert!((rep.rotation[i][j] - r[(i, j)]).abs() < 1e-12);
                }
                assert!((rep.translation_mm[i] - t[i]).abs() < 1e-8);
            }
            assert!(rep.rms_mm < 1e-9, "{}", rep.rms_mm);
            assert_eq!(rep.marks.len(), n);
            let back = rep.transform().apply(measured[0].position_mm);
            assert!((Vector3::from(back) - nominal[0]).norm() < 1e-9);
        }
    }
}

#[test]
fn registration_residuals_match_the_noise() {
    let sigma = 0.02;
    let mut sum = 0.0;
    let mut rms_sum = 0.0;
    let runs = 30;
    let n = 12;
    for seed in 0..runs {
        let mut rng = StdRng::seed_from_u64(1000 + seed);
        let (r, t) = random_transform(&mut rng);
        let nominal = frame_marks(n, &mut rng);
        let (measured, frame) = marks_for(&nominal, &r, &t, sigma, &mut rng);
        let rep = register(&measured, &frame).expect("registers");
        sum += rep.sigma_mm.expect("12 marks leave 30 degrees of freedom");
        rms_sum += rep.rms_mm;
        assert!(rep.warnings.is_empty(), "{:?}", rep.warnings);
    }
    let sigma_hat = sum / runs as f64;
    let rms = rms_sum / runs as f64;
    // E|residual|^2 per mark = 3 sigma^2 (3n - 6) / (3n).
    let expected_rms = sigma * (3.0 * (3.0 * n as f64 - 6.0) / (3.0 * n as f64)).sqrt();
    eprintln!(
        "registration: sigma estimate {sigma_hat:.4} mm (true {sigma}), rms {rms:.4} mm \
         (expected {expected_rms:.4})"
    );
    assert!((sigma_hat - sigma).abs() < 0.1 * sigma, "{sigma_hat}");
    assert!((rms - expected_rms).abs() < 0.1 * expected_rms, "{rms}");
}

#[test]
fn mirrored_marks_are_refused() {
    let mut rng = StdRng::seed_from_u64(5);
    let (r, t) = random_transform(&mut rng);
    let nominal = frame_marks(6, &mut rng);
    let (measured, mut frame) = marks_for(&nominal, &r, &t, 0.01, &mut rng);
    // A left-handed nominal frame: y flipped.
    for m in &mut frame.marks {
        m.position_mm[1] = -m.position_mm[1];
    }
    let m = degenerate(register(&measured, &frame));
    assert!(m.contains("mirrored"), "{m}");
}

#[test]
fn collinear_marks_are_refused() {
    let mut rng = StdRng::seed_from_u64(6);
    let (r, t) = random_transform(&mut rng);
    let nominal: Vec<Vector3<f64>> = (0..4)
        .map(|i| Vector3::new(300.0 * i as f64, 150.0 * i as f64, 5.0 * (i % 2) as f64))
        .collect();
    let (measured, frame) = marks_for(&nominal, &r, &t, 0.0, &mut rng);
    let m = degenerate(register(&measured, &frame));
    assert!(m.contains("collinear"), "{m}");
    let m = degenerate(register(&measured[..2], &frame));
    assert!(m.contains("at least 3"), "{m}");
}

#[test]
fn three_coplanar_marks_register_with_a_warning() {
    let mut rng = StdRng::seed_from_u64(8);
    let (r, t) = random_transform(&mut rng);
    let nominal = vec![
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(1200.0, 0.0, 0.0),
        Vector3::new(0.0, 900.0, 0.0),
    ];
    let (measured, frame) = marks_for(&nominal, &r, &t, 0.0, &mut rng);
    let rep = register(&measured, &frame).expect("registers");
    assert!(rep.rms_mm < 1e-9);
    assert!(rep.warnings.iter().any(|w| w.contains("coplanar")));
}

#[test]
fn marks_and_nominal_frame_errors_name_line_and_column() {
    let frame: NominalFrame = serde_json::from_str(
        r#"{"marks": [{"mark": "M1", "position_mm": [0, 0, 0]},
                      {"mark": "M2", "position_mm": [1000, 0, 0]},
                      {"mark": "M3", "position_mm": [0, 800, 0]}]}"#,
    )
    .expect("valid frame");
    let text = "mark,x_mm,y_mm,z_mm\nM1,0,0,0\nM2,1000,0,0\nM9,0,800,0\nM1,1,2,3\nM3,1,x,3\n";
    let e = input_errors(register_csv(text, &frame));
    assert!(has(&e, 5, Some("mark")), "{e:?}");
    assert!(has(&e, 6, Some("y_mm")), "{e:?}");
    let e = input_errors(register_csv(
        "mark,x_mm,y_mm,z_mm\nM1,0,0,0\nM2,1000,0,0\nM9,0,800,0\n",
        &frame,
    ));
    assert!(has(&e, 4, Some("mark")), "{e:?}");
    assert!(e[0].message.contains("not in the nominal frame"));

    // The nominal frame is checked while it is read, so the JSON reader places the problem.
    let dup = "{\"marks\": [\n  {\"mark\": \"M1\", \"position_mm\": [0, 0, 0]},\n  \
               {\"mark\": \"M1\", \"position_mm\": [1, 0, 0]}\n]}";
    let err = serde_json::from_str::<NominalFrame>(dup).expect_err("duplicate");
    assert!(
        err.to_string()
            .contains("entry 2: mark \"M1\" is listed twice"),
        "{err}"
    );
    // serde_json places it just after the entry (line 3).
    assert!((3..=4).contains(&err.line()), "{err}");
    assert!(err.column() > 0);
    let bad: Result<NominalFrame, _> =
        serde_json::from_str("{\"marks\": [{\"mark\": \"M1\", \"position_mm\": [0, 0]}]}");
    assert!(bad.is_err());

    // A transform read back must be a proper rotation.
    let ok: RigidTransform = serde_json::from_str(
        r#"{"rotation": [[1,0,0],[0,1,0],[0,0,1]], "translation_mm": [1,2,3], "rms_mm": 0}"#,
    )
    .expect("identity");
    assert_eq!(ok.apply([0.0; 3]), [1.0, 2.0, 3.0]);
    let err = serde_json::from_str::<RigidTransform>(
        r#"{"rotation": [[1,0,0],[0,1,0],[0,0,-1]], "translation_mm": [0,0,0]}"#,
    )
    .expect_err("a reflection");
    assert!(err.to_string().contains("proper rotation"), "{err}");
}

// ---------------------------------------------------------------------------------------
// Burst reduction and drift
// ---------------------------------------------------------------------------------------

const RAW_HEADER: &str = "arm,pose,cycle,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,t_s,sample";

/// The reference LED measured in 1 s bursts at 50 Hz every `every_s` for `hours`, drifting
/// linearly at `rate` mm/h, noise of thesis Table 4-3; the 10th sample of every 4th burst
/// is disturbed (a reflection or a hidden LED) when `disturb`.
fn reference_bursts(
    seed: u64,
    hours: f64,
    every_s: f64,
    rate: [f64; 3],
    disturb: bool,
) -> (String, usize) {
    let mut rng = StdRng::seed_from_u64(seed);
    let sigma = [0.014, 0.002, 0.004];
    let normal: Vec<Normal<f64>> = sigma
        .iter()
        .map(|s| Normal::new(0.0, *s).expect("sigma"))
        .collect();
    let p0 = [503.8688, 1.5751, 501.8868];
    let mut s = format!("{RAW_HEADER}\n");
    let bursts = (hours * 3600.0 / every_s) as usize + 1;
    let mut disturbed = 0;
    for b in 0..bursts {
        let t_start = b as f64 * every_s;
        for k in 0..50 {
            let t = t_start + k as f64 / 50.0;
            let mut p = [0.0; 3];
            for a in 0..3 {
                p[a] = p0[a] + rate[a] * t / 3600.0 + normal[a].sample(&mut rng);
            }
            if disturb && b % 4 == 0 && k == 10 {
                p[0] += 0.5;
                disturbed += 1;
            }
            s.push_str(&format!(
                "1,REF{b:03},1,reference,0,107.505466,15.881689,{:.5},{:.5},{:.5},{t:.3},{k}\n",
                p[0], p[1], p[2]
            ));
        }
    }
    (s, disturbed)
}

#[test]
fn reduction_and_drift_recover_the_drift_rate() {
    // Thesis measurement 1: 0.04, 0.01, 0.04 mm in 3 h.
    let rate = [0.04 / 3.0, 0.01 / 3.0, 0.04 / 3.0];
    let (raw, disturbed) = reference_bursts(42, 3.0, 300.0, rate, true);
    let reduced = reduce_csv(&raw, &ReduceOptions::default()).expect("reduces");
    let rep = &reduced.report;
    assert_eq!(reduced.campaign.rows.len(), 37);
    assert_eq!(rep.samples, 37 * 50);
    // The disturbed samples and (almost) nothing else are flagged.
    let flagged: usize = rep.poses.iter().map(|p| p.outlier_lines.len()).sum();
    assert_eq!(flagged, rep.outliers);
    for (i, p) in rep.poses.iter().enumerate() {
        if i % 4 == 0 {
            assert!(p.outlier_lines.contains(&(p.lines[0] + 10)), "{p:?}");
        }
    }
    assert!(
        rep.outliers >= disturbed && rep.outliers <= disturbed + rep.samples / 100,
        "{} outliers for {disturbed} disturbed samples",
        rep.outliers
    );
    eprintln!(
        "reduction: pooled std {:?} mm (Table 4-3: 0.014, 0.002, 0.004), {} outliers",
        rep.pooled_std_mm, rep.outliers
    );
    for (s, truth) in rep.pooled_std_mm.iter().zip([0.014, 0.002, 0.004]) {
        assert!((s - truth).abs() < 0.1 * truth, "{s} vs {truth}");
    }

    // The reduced campaign is a valid campaign file with the spread kept as metadata.
    let csv = write_campaign(&reduced.campaign);
    let back = parse_campaign(&csv).expect("the reduced campaign reads back");
    assert_eq!(back.rows.len(), 37);
    assert!(back.extra_columns.contains(&"x_std_mm".to_string()));
    assert!(!csv.lines().next().unwrap_or("").contains("sample,"));
    assert!((back.rows[1].t_s.unwrap_or(0.0) - 300.49).abs() < 1e-9);

    // Drift from the reduced campaign (t_s, x_mm, y_mm, z_mm are its columns).
    let d = drift_csv(&csv, &DriftOptions::default()).expect("drift");
    eprintln!(
        "drift (reduced): rate {:?} +- {:?} mm/h, drift {:?} mm, max deviation {:?} mm",
        d.rate_mm_per_h, d.rate_std_mm_per_h, d.drift_mm, d.max_deviation_mm
    );
    for (a, truth) in rate.iter().enumerate() {
        let err = d.rate_mm_per_h[a] - truth;
        assert!(err.abs() < 4.0 * d.rate_std_mm_per_h[a], "axis {a}: {err}");
        assert!(err.abs() < 0.002, "axis {a}: {err}");
    }
    assert!((d.duration_h - 3.0).abs() < 0.01);
    assert_eq!(d.series.len(), 37);
    assert!((d.drift_mm[0] - 0.04).abs() < 0.006, "{:?}", d.drift_mm);

    // And from the raw samples directly (a 50 Hz log of the LED).
    let d = drift_csv(&raw, &DriftOptions::default()).expect("drift");
    for (a, truth) in rate.iter().enumerate() {
        let err = d.rate_mm_per_h[a] - truth;
        assert!(err.abs() < 0.003, "raw axis {a}: {err}");
    }
    assert!(d.series.len() <= 500);
}

#[test]
fn seven_hour_drift_in_x() {
    // Thesis measurement 2: 0.12 mm in 7 h in x.
    let rate = [0.12 / 7.0, 0.01 / 7.0, 0.04 / 7.0];
    let (raw, _) = reference_bursts(7, 7.0, 600.0, rate, true);
    let reduced = reduce_csv(&raw, &ReduceOptions::default()).expect("reduces");
    let d = drift_csv(&write_campaign(&reduced.campaign), &DriftOptions::default()).expect("drift");
    assert!((d.drift_mm[0] - 0.12).abs() < 0.01, "{:?}", d.drift_mm);
    assert!(d.max_deviation_mm[0] > 0.1);
}

#[test]
fn reduction_applies_the_registration() {
    // No disturbed samples: the robust flagging is per axis, so it depends on the frame.
    let (raw, _) = reference_bursts(1, 0.1, 120.0, [0.0; 3], false);
    // Flagging off: a rare natural "outlier" on one axis is not one in a rotated frame.
    let opts = ReduceOptions {
        mad_k: 100.0,
        ..Default::default()
    };
    let plain = reduce_csv(&raw, &opts).expect("reduces");
    let r = Rotation3::from_euler_angles(0.1, -0.2, 0.3);
    let t = RigidTransform::from_matrix(r.matrix(), &Vector3::new(10.0, -20.0, 30.0));
    let moved = reduce_csv(
        &raw,
        &ReduceOptions {
            transform: Some(t),
            ..opts
        },
    )
    .expect("reduces");
    for (a, b) in plain.campaign.rows.iter().zip(&moved.campaign.rows) {
        let expected = t.apply(a.position_mm);
        for (got, want) in b.position_mm.iter().zip(expected) {
            assert!((got - want).abs() < 1e-5);
        }
    }
}

#[test]
fn raw_burst_errors_name_line_and_column() {
    let good = "1,P1,1,identification,-40,130,35,226.8,-187.9,627.9,0.00,0";
    let text = format!(
        "{RAW_HEADER}\n{good}\n\
         1,P1,1,identification,-40,400,35,226.8,-187.9,627.9,0.02,1\n\
         1,P1,1,identification,-40,130,35,226.8,-187.9,627.9,0.04,0\n\
         1,P1,1,reference,-40,130,35,226.8,-187.9,627.9,0.06,3\n\
         1,P1,1,identification,-40,130,35,226.8,-187.9,627.9,0.08,x\n"
    );
    let e = input_errors(reduce_csv(&text, &ReduceOptions::default()));
    eprintln!("{e:#?}");
    assert!(has(&e, 3, Some("phi1_deg")), "{e:?}");
    assert!(has(&e, 4, Some("sample")), "{e:?}");
    assert!(has(&e, 6, Some("sample")), "{e:?}");
    // The role check runs on rows that read well.
    let text =
        format!("{RAW_HEADER}\n{good}\n1,P1,1,reference,-40,130,35,226.8,-187.9,627.9,0.06,3\n");
    let e = input_errors(reduce_csv(&text, &ReduceOptions::default()));
    assert!(has(&e, 3, Some("role")), "{e:?}");
    // Header problems once, on the header line.
    let text = "arm,pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm\n\
                1,P,reference,1,2,3,4,5\n1,P,reference,1,2,3,4,5\n";
    let e = input_errors(reduce_csv(text, &ReduceOptions::default()));
    assert!(has(&e, 1, Some("z_mm")), "{e:?}");
    assert!(has(&e, 1, Some("sample")), "{e:?}");
    assert_eq!(e.len(), 2, "{e:?}");
    let text = format!("{RAW_HEADER},x_std_mm\n{good},1\n");
    let e = input_errors(reduce_csv(&text, &ReduceOptions::default()));
    assert!(has(&e, 1, Some("x_std_mm")), "{e:?}");
}

#[test]
fn drift_needs_time() {
    let text = "t_s,x_mm,y_mm,z_mm\n5,1,2,3\n5,1,2,3\n5,1,2,3\n";
    let m = degenerate(drift_csv(text, &DriftOptions::default()));
    assert!(m.contains("does not vary"), "{m}");
    let m = degenerate(drift_csv(
        "t_s,x_mm,y_mm,z_mm\n1,1,2,3\n",
        &DriftOptions::default(),
    ));
    assert!(m.contains("at least 3"), "{m}");
    let e = input_errors(drift_csv(
        "t_s,x_mm,y_mm,z_mm\n1,1,2,3\nnan,1,2,3\n",
        &DriftOptions::default(),
    ));
    assert!(has(&e, 3, Some("t_s")), "{e:?}");
}

//! Stiffness model benchmarks: one PARAGRIP arm pose (assembly, solve, 3 load iterations),
//! target < 100 us; the gravity map of 10,327 poses on every core (the machine of the issue
//! has 2), target < 1 s; a 10,000-DOF frame (sparse Cholesky), target < 1 s.

use criterion::{criterion_group, criterion_main, Criterion};
use kinematics::stiffness::arm::{gravity_sag, ArmStiffness};
use kinematics::stiffness::elements::Section;
use kinematics::stiffness::spec::{ElementKind, ElementSpec, Fixed, NodeSpec, StructureSpec};
use kinematics::stiffness::studies::{gravity_map, no_progress, GravityMapRequest};
use kinematics::stiffness::{NodeLoad, SolveOptions};
use nalgebra::Vector3;

fn arm_pose(c: &mut Criterion) {
    let arm = ArmStiffness::default();
    let q = [10f64.to_radians(), 100f64.to_radians(), 10f64.to_radians()];
    c.bench_function(
        "arm pose gravity sag (assembly, solve, 3 iterations)",
        |b| b.iter(|| gravity_sag(&arm, &q).unwrap()),
    );
}

/// A 3D grid frame of `n x n x levels` nodes with beams along x, y and z.
pub fn grid_frame(n: usize, levels: usize) -> StructureSpec {
    let name = |i: usize, j: usize, k: usize| format!("n{i}_{j}_{k}");
    let mut nodes = Vec::new();
    let mut elements = Vec::new();
    for k in 0..levels {
        for j in 0..n {
            for i in 0..n {
                nodes.push(NodeSpec {
                    name: name(i, j, k),
                    position: [i as f64, j as f64, 3.0 * k as f64],
                    fixed: Fixed::All(k == 0),
                });
                let mut beam = |a: String, b: String| {
                    elements.push(ElementSpec {
                        name: format!("{a}-{b}"),
                        group: None,
                        nodes: [a, b],
                        position: None,
                        rotation: None,
                        kind: ElementKind::Beam {
                            e: 210e9,
                            g: 81e9,
                            section: Section::Rectangular {
                                b: 0.1,
                                h: 0.2,
                                t: 0.005,
                            },
                            length: None,
                            shear_factor: None,
                            euler_bernoulli: false,
                        },
                    })
                };
                if i + 1 < n {
                    beam(name(i, j, k), name(i + 1, j, k));
                }
                if j + 1 < n {
                    beam(name(i, j, k), name(i, j + 1, k));
                }
                if k + 1 < levels {
                    beam(name(i, j, k), name(i, j, k + 1));
                }
            }
        }
    }
    StructureSpec { nodes, elements }
}

mod common;

use common::Scoped;

fn gravity_map_10k(c: &mut Criterion) {
    let arm = ArmStiffness::default();
    let req = GravityMapRequest {
        grid: 23,
        ..GravityMapRequest::default()
    };
    let threads = Scoped(std::thread::available_parallelism().map_or(1, |n| n.get()));
    let poses = gravity_map(&arm, &req, &threads, &no_progress)
        .unwrap()
        .poses
        .len();
    let mut g = c.benchmark_group("gravity map");
    g.sample_size(10);
    g.bench_function(
        format!("{poses} poses (grid 23) on {} threads", threads.0),
        |b| b.iter(|| gravity_map(&arm, &req, &threads, &no_progress).unwrap()),
    );
    g.finish();
}

fn frame_10k(c: &mut Criterion) {
    // 21 x 21 nodes per level, 5 levels: 4 free levels x 441 nodes x 6 = 10,584 DOF.
    let s = grid_frame(21, 5).build().unwrap();
    let top = s.nodes.len() - 1;
    let loads = [NodeLoad::force(top, Vector3::new(1e3, 2e3, -5e3))];
    let opts = SolveOptions::default();
    let dofs = s.solve(&loads, &opts).unwrap().dofs;
    let mut g = c.benchmark_group("frame");
    g.sample_size(10);
    g.bench_function(
        format!("frame {dofs} DOF (assembly + sparse cholesky)"),
        |b| b.iter(|| s.solve(&loads, &opts).unwrap()),
    );
    g.finish();
}

criterion_group!(benches, arm_pose, gravity_map_10k, frame_10k);
criterion_main!(benches);

//! The price of automatic differentiation: the closed loop (generic [`Simulator`],
//! [`CentralizedController`], unicycles, dt = T = 0.01 s, RK4, saturation) of user
//! formations that write only `forward`/`inverse` — the examples' [`Triangle`] and the
//! n-robot [`Offsets`] below, whose J̄ r and J̄̇ z² come from dual numbers (28)-(29) —
//! beside the built-in [`Chain`] with hand-written derivatives, at the same n.
//! One iteration is 100 control periods (1 s simulated).
//!
//! `cargo bench -p formation-examples --bench autodiff -- --warm-up-time 1 --measurement-time 3`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use formation_bench::{Workload, bench_robot, initial_layout};
use formation_core::{
    CentralizedController, Component, ComponentKind, ControlMode, FormationError, FormationMap,
    Gains, NoObserver, PerComponent, Profile, Real, SimConfig, Simulator,
};
use formation_examples::Triangle;
use formations::Chain;
use std::hint::black_box;

/// Periods per iteration.
const STEPS: usize = 100;

/// A user's n-robot formation with only `forward` and `inverse`: the centroid and every
/// robot's position relative to robot 1,
/// `z¹ = [c_x, c_y, x2 − x1, y2 − y1, …, xn − x1, yn − y1]` (m), defined everywhere.
/// Inverse: `h¹ = c − (Σ_{j≥2} r_j)/n`, `h^j = h¹ + r_j`.
#[derive(Debug, Clone, Copy)]
struct Offsets(usize);

impl FormationMap for Offsets {
    fn robot_count(&self) -> usize {
        self.0
    }

    fn components(&self) -> Vec<Component> {
        (0..2 * self.0)
            .map(|k| Component::new(format!("z{k}"), ComponentKind::Position))
            .collect()
    }

    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
        FormationError::check_finite("ξ", xi)?;
        let n = self.0;
        let (mut cx, mut cy) = (xi[0], xi[1]);
        for j in 1..n {
            cx += xi[2 * j];
            cy += xi[2 * j + 1];
            z[2 * j] = xi[2 * j] - xi[0];
            z[2 * j + 1] = xi[2 * j + 1] - xi[1];
        }
        let inv = T::cst(1.0 / n as f64);
        z[0] = cx * inv;
        z[1] = cy * inv;
        Ok(())
    }

    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
        FormationError::check_finite("z¹", z)?;
        let n = self.0;
        let (mut sx, mut sy) = (T::cst(0.0), T::cst(0.0));
        for j in 1..n {
            sx += z[2 * j];
            sy += z[2 * j + 1];
        }
        let inv = T::cst(1.0 / n as f64);
        xi[0] = z[0] - sx * inv;
        xi[1] = z[1] - sy * inv;
        for j in 1..n {
            xi[2 * j] = xi[0] + z[2 * j];
            xi[2 * j + 1] = xi[1] + z[2 * j + 1];
        }
        Ok(())
    }
}

fn constant(value: f64, rate: f64) -> Profile {
    Profile::ConstantRate { value, rate }
}

/// The closed loop of `formation` with `desired` and gains K1 = 0.25, K2 = 1 on every
/// component, for [`STEPS`] periods.
fn simulator<F: FormationMap>(
    formation: F,
    desired: PerComponent,
) -> Simulator<robots::Unicycle, F> {
    let work = Workload::default();
    let (n, m) = (formation.robot_count(), formation.dim());
    let ctrl = CentralizedController::new(
        vec![bench_robot(&work); n],
        formation,
        Gains::Diagonal(vec![0.25; m]),
        Gains::Diagonal(vec![1.0; m]),
        Box::new(desired),
    )
    .unwrap();
    Simulator::new(
        ctrl,
        SimConfig {
            control_period: 0.01,
            dt: 0.01,
            duration: STEPS as f64 * 0.01,
            mode: ControlMode::Sampled,
            saturate: true,
        },
    )
    .unwrap()
}

fn run<F: FormationMap>(sim: &mut Simulator<robots::Unicycle, F>, init: &[f64]) {
    sim.run(black_box(init), &mut NoObserver).unwrap();
}

/// The triangle (automatic) beside a 3-robot chain (hand-written).
fn triangle(c: &mut Criterion) {
    let work = Workload::default();
    let mut g = c.benchmark_group("autodiff/triangle_vs_chain3");
    g.sample_size(10);
    let init = [
        0.0, 0.0, 0.3, 0.0, 0.0, //
        1.2, 0.1, -0.2, 0.0, 0.0, //
        0.5, 1.0, 1.0, 0.0, 0.0,
    ];
    let pi = std::f64::consts::PI;
    let desired = PerComponent(vec![
        constant(0.6, 0.05),
        constant(0.35, 0.0),
        constant(0.0, 0.0),
        constant(1.2, 0.0),
        constant(1.2, 0.0),
        constant(pi / 3.0, 0.0),
    ]);
    let mut sim = simulator(Triangle { zeta: -pi }, desired);
    g.bench_function("triangle (forward/inverse only)", |b| {
        b.iter(|| run(&mut sim, &init))
    });
    let mut sim = simulator(Chain::new(3, 0.0).unwrap(), work.desired(3));
    let init = initial_layout(3, &work);
    g.bench_function("chain (hand-written)", |b| b.iter(|| run(&mut sim, &init)));
    g.finish();
}

/// The n-robot offsets formation (automatic) beside the n-robot chain (hand-written).
fn offsets(c: &mut Criterion) {
    let work = Workload::default();
    let mut g = c.benchmark_group("autodiff/offsets_vs_chain");
    g.sample_size(10);
    for n in [3usize, 10, 100] {
        let init = initial_layout(n, &work);
        let mut desired = vec![
            constant(0.5 + 0.6 * (n - 1) as f64, 0.05),
            constant(0.0, 0.0),
        ];
        for j in 1..n {
            desired.extend([constant(1.2 * j as f64, 0.0), constant(0.0, 0.0)]);
        }
        let mut sim = simulator(Offsets(n), PerComponent(desired));
        g.bench_with_input(
            BenchmarkId::new("offsets (forward/inverse only)", n),
            &n,
            |b, _| b.iter(|| run(&mut sim, &init)),
        );
        let mut sim = simulator(Chain::new(n, 0.0).unwrap(), work.desired(n));
        g.bench_with_input(BenchmarkId::new("chain (hand-written)", n), &n, |b, _| {
            b.iter(|| run(&mut sim, &init))
        });
    }
    g.finish();
}

criterion_group!(benches, triangle, offsets);
criterion_main!(benches);

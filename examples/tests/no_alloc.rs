//! Zero allocations per step on the generic path with a user's formation (the triangle,
//! which writes only `forward`/`inverse`: its J̄ r and J̄̇ z² come from dual numbers) and a
//! user's robot (the wheel-speed unicycle): the controller step allocates nothing after
//! warm-up, and a simulation's allocations do not grow with its length. A counting global
//! allocator (per thread) proves it.

/// The workspace's one counting allocator, shared, not copied.
#[path = "../../tests/tests/common/alloc.rs"]
#[allow(dead_code)]
mod alloc;

use alloc::{Counting, allocations};
use formation_core::{
    CentralizedController, CommandLimits, FormationMap, Gains, NoObserver, PerComponent, Profile,
    SimConfig, Simulator,
};
use formation_examples::{Triangle, WheelUnicycle, Wheels};

#[global_allocator]
static GLOBAL: Counting = Counting;

fn robot() -> WheelUnicycle {
    let wheels = Wheels {
        radius: 0.0975,
        track: 0.33,
        tau_right: 0.12,
        tau_left: 0.15,
        max_wheel_speed: f64::INFINITY,
    };
    WheelUnicycle::new(wheels, 0.12, CommandLimits::speeds(0.75, 1.745)).unwrap()
}

/// Three robots near a triangle, at rest (state `[x, y, ψ, u, ω]` per robot).
fn states() -> Vec<f64> {
    vec![
        0.0, 0.0, 0.3, 0.0, 0.0, 1.1, 0.1, 0.2, 0.0, 0.0, 0.4, 0.9, -0.1, 0.0, 0.0,
    ]
}

fn controller() -> CentralizedController<WheelUnicycle, Triangle> {
    let map = Triangle { zeta: 0.0 };
    let xi = [0.05, -0.05, 1.0, 0.0, 0.5, 0.95];
    let mut z = vec![0.0; 6];
    map.forward(&xi, &mut z).unwrap();
    let desired = PerComponent(
        z.iter()
            .enumerate()
            .map(|(k, &v)| Profile::ConstantRate {
                value: v,
                rate: if k == 0 { 0.05 } else { 0.0 },
            })
            .collect(),
    );
    CentralizedController::new(
        vec![robot(); 3],
        map,
        Gains::Diagonal(vec![0.3; 6]),
        Gains::Diagonal(vec![1.1; 6]),
        Box::new(desired),
    )
    .unwrap()
}

#[test]
fn a_user_formation_and_robot_step_without_allocating() {
    let mut c = controller();
    let x = states();
    c.step(0.0, &x).unwrap(); // warm-up: the dual-number workspace sizes itself
    let before = allocations();
    let mut acc = 0.0;
    for k in 1..200 {
        acc += c.step(0.01 * k as f64, &x).unwrap()[0].u_ref;
    }
    let n = allocations() - before;
    assert!(acc.is_finite());
    assert_eq!(n, 0, "{n} allocations in 199 steps");
}

#[test]
fn a_user_formation_and_robot_simulate_with_set_up_allocations_only() {
    let count = |duration: f64| {
        let mut sim = Simulator::new(
            controller(),
            SimConfig {
                control_period: 0.05,
                dt: 0.01,
                duration,
                mode: formation_core::ControlMode::Sampled,
                saturate: true,
            },
        )
        .unwrap();
        let before = allocations();
        sim.run(&states(), &mut NoObserver).unwrap();
        allocations() - before
    };
    let (short, long) = (count(0.5), count(20.0));
    assert_eq!(
        short, long,
        "10 periods: {short} allocations, 400 periods: {long}"
    );
}

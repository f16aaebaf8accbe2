//! The control loop does not allocate per call: a counting global allocator
//! watches a thousand periods of the paper's controller, with bad periods among them.

use formation_core::Telemetry;
use formation_scenario::Scenario;
use formation_scenario::control::control_loop;

mod common;
use common::alloc::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn no_allocation_per_period() {
    let sc = Scenario::paper();
    let mut c = control_loop(&sc).unwrap();
    let mut states = [
        Telemetry {
            x: 0.0,
            y: -0.3,
            psi: 0.0,
            u: 0.0,
            w: 0.0,
            v: 0.0,
        },
        Telemetry {
            x: -1.0,
            y: 1.5,
            psi: 0.0,
            u: 0.0,
            w: 0.0,
            v: 0.0,
        },
    ];
    let mut sum = 0.0;
    let mut errors = 0;
    let before = allocations();
    for k in 0..1000 {
        let t = k as f64 * 0.1;
        states[0].x = 0.05 * t;
        states[1].psi = (0.01 * t).sin();
        if k % 100 == 7 {
            // a bad period: a missing robot, then the period is dropped
            c.begin(t).unwrap();
            c.measure(0, &states[0]).unwrap();
            errors += c.compute().is_err() as usize;
            c.abort();
            continue;
        }
        let cmds = c.update(t, &states).unwrap();
        sum += cmds[0].u_ref + cmds[1].w_ref;
    }
    let n = allocations() - before;
    assert!(sum.is_finite());
    assert_eq!(errors, 10);
    assert_eq!(n, 0, "{n} allocations in 1000 control periods");
    // the counter does count (so the zero above is not vacuous)
    let before = allocations();
    let v: Vec<u8> = std::hint::black_box(Vec::with_capacity(64));
    assert!(allocations() > before);
    drop(v);
}

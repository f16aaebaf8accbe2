//! The simulator's control stage is a `ControlLoop`: fed what the simulator measured
//! (noise, delay and plant mismatch included), a loop built from the same scenario gives
//! the simulator's commands; the loop's refusals become the run's errors; observers stop
//! a run with a typed error.

use formation_core::{
    Command, CommandLimits, ControlLoopError, ControlMode, NoObserver, Observer, ObserverError,
    Profile, SimError, Simulator, Snapshot, Telemetry,
};
use formation_scenario::Scenario;
use formation_scenario::control::control_loop;
use formation_scenario::scenario::DesiredSpec;

/// One period as the simulator saw it.
struct Period {
    t: f64,
    telemetry: Vec<Telemetry>,
    measured: Vec<Telemetry>,
    commands: Vec<Command>,
    saturated: Vec<bool>,
}

/// Every period of a run.
#[derive(Default)]
struct Tape(Vec<Period>);

impl Observer for Tape {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), ObserverError> {
        self.0.push(Period {
            t: s.t,
            telemetry: s.telemetry.to_vec(),
            measured: s.measured.to_vec(),
            commands: s.commands.to_vec(),
            saturated: s.saturated.to_vec(),
        });
        Ok(())
    }
}

fn load(name: &str) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    Scenario::load(&path).unwrap()
}

fn tape(sc: &Scenario) -> Tape {
    let (mut sim, x0) = sc.build().unwrap();
    let mut tape = Tape::default();
    sim.run(&x0, &mut tape).unwrap();
    tape
}

/// The paper's experiment under uncertainty (plant mismatch, slip and tool forces,
/// noise, one period of delay): the measurements the simulator's control loop saw, fed
/// to the scenario's `ControlLoop` (the one `formation control` runs), give the
/// simulator's commands and saturation flags bit for bit (no rate limits, so the loop's
/// measured elapsed time plays no part). The true telemetry would not.
#[test]
fn a_loop_fed_the_simulated_measurements_sends_the_simulators_commands_bit_for_bit() {
    let sc = load("paper-uncertain.ron");
    let u = sc.uncertainty.as_ref().unwrap();
    assert!(u.delay == 1 && !u.noise.is_off() && u.plant.is_some());
    let tape = tape(&sc);
    assert_eq!(tape.0.len(), 301);
    let mut control = control_loop(&sc).unwrap();
    let mut saturated = 0;
    for p in &tape.0 {
        let out = control.update(p.t, &p.measured).unwrap();
        assert_eq!(out, &p.commands[..], "t = {}", p.t);
        assert_eq!(control.saturated(), &p.saturated[..], "t = {}", p.t);
        saturated += p.saturated.iter().filter(|s| **s).count();
    }
    assert!(saturated > 0, "the limits were compared");
    // the measurement is the true telemetry, noisy, one period late
    for w in tape.0.windows(2) {
        for (m, truth) in w[1].measured.iter().zip(&w[0].telemetry) {
            assert!((m.x - truth.x).abs() <= 0.005 + 1e-12, "t = {}", w[1].t);
            assert!((m.psi - truth.psi).abs() <= 0.01 + 1e-12, "t = {}", w[1].t);
        }
    }
    assert!(
        tape.0
            .iter()
            .any(|p| p.measured.iter().zip(&p.telemetry).any(|(m, t)| m.x != t.x)),
        "the noise acts"
    );
    // and the true telemetry gives other commands
    let mut control = control_loop(&sc).unwrap();
    let differs = tape.0.iter().any(|p| {
        let out = control.update(p.t, &p.telemetry).unwrap();
        out.iter()
            .zip(&p.commands)
            .any(|(a, b)| (a.u_ref - b.u_ref).abs() > 1e-6)
    });
    assert!(differs, "the replay can tell measured from true states");
}

/// Without noise and delay the simulator measures the true telemetry; in continuous mode
/// too (the control law is then evaluated at every integrator stage).
#[test]
fn without_noise_the_loop_measures_the_true_telemetry() {
    for mode in [ControlMode::Sampled, ControlMode::Continuous] {
        let mut sc = Scenario::paper();
        sc.control_mode = mode;
        let tape = tape(&sc);
        assert_eq!(tape.0.len(), 301);
        for p in &tape.0 {
            assert_eq!(p.measured, p.telemetry, "{mode:?}, t = {}", p.t);
        }
    }
}

/// The limits applied are the plant's: a plant with tighter speed limits than the
/// controller's models gets commands within them, flagged as clipped.
#[test]
fn the_plants_limits_are_applied() {
    let sc = Scenario::paper();
    let (_, x0) = sc.build().unwrap();
    let tight = CommandLimits::speeds(0.2, 0.5);
    let plant: Vec<robots::AnyRobot> = (0..2)
        .map(|i| {
            let u = sc.unicycle(i).unwrap();
            robots::Unicycle::new(*u.theta(), u.a(), tight)
                .unwrap()
                .into()
        })
        .collect();
    let sim = Simulator::new(sc.centralized_controller().unwrap(), sc.sim_config()).unwrap();
    assert_eq!(sim.control_loop().limits()[0].u_max, 0.75);
    let mut sim = sim.with_plant(plant).unwrap();
    assert_eq!(sim.control_loop().limits(), &[tight, tight]);
    let mut tape = Tape::default();
    sim.run(&x0, &mut tape).unwrap();
    let mut clipped = 0;
    for p in &tape.0 {
        for (c, s) in p.commands.iter().zip(&p.saturated) {
            assert!(c.u_ref.abs() <= 0.2 && c.w_ref.abs() <= 0.5, "t = {}", p.t);
            clipped += usize::from(*s);
        }
    }
    assert!(clipped > 10, "{clipped}");
}

/// The desired trajectory's finiteness is checked in one place, the controller's step:
/// the control loop refuses the period (and is unchanged), the simulator stops with the
/// same time and component.
#[test]
fn an_overflowing_desired_trajectory_is_refused_by_the_loop_and_the_simulator_alike() {
    let mut sc = Scenario::paper();
    let DesiredSpec::PerComponent(p) = &mut sc.desired else {
        panic!("the paper's desired trajectory is per component")
    };
    // x1 = 0.5 + 1e307 t overflows to inf after t = 17.97 s
    p[1] = Profile::ConstantRate {
        value: 0.5,
        rate: 1e307,
    };
    let mut control = control_loop(&sc).unwrap();
    let at = |x: f64, y: f64| Telemetry {
        x,
        y,
        ..Telemetry::default()
    };
    let robots = [at(0.0, -0.3), at(-1.0, 1.5)];
    control.update(17.9, &robots).unwrap();
    let before = control.commands().to_vec();
    let e = control.update(18.0, &robots).unwrap_err();
    match &e {
        ControlLoopError::DesiredNotFinite {
            t,
            what,
            component: 2,
            value,
        } => assert!(*t == 18.0 && *what == "z¹_d" && value.is_infinite(), "{e}"),
        other => panic!("{other:?}"),
    }
    assert!(
        e.to_string().contains("desired trajectory is not finite"),
        "{e}"
    );
    assert_eq!(
        control.commands(),
        &before[..],
        "a refused period sends nothing"
    );
    assert_eq!(control.time(), 17.9);
    // the desired sample comes first even where the map refuses the robots (coincident)
    let coincident = [at(0.0, 0.0), at(0.0, 0.0)];
    match control.update(18.0, &coincident).unwrap_err() {
        ControlLoopError::DesiredNotFinite { component: 2, .. } => {}
        other => panic!("{other:?}"),
    }
    // and the map's error is the error when the sample is finite
    assert!(matches!(
        control.update(17.95, &coincident).unwrap_err(),
        ControlLoopError::Formation { .. }
    ));

    let (mut sim, x0) = sc.build().unwrap();
    let mut tape = Tape::default();
    match sim.run(&x0, &mut tape).unwrap_err() {
        SimError::DesiredNotFinite {
            t,
            what: "z¹_d",
            component: 2,
            ..
        } => assert!((t - 18.0).abs() < 1e-9),
        other => panic!("{other:?}"),
    }
    assert_eq!(tape.0.len(), 180, "periods 0 .. 17.9 s were observed");
}

/// A command that is not finite (a measured ω of 1e160) never reaches the plant: the run
/// stops at once with the robot and the component named, in both control modes.
#[test]
fn a_command_that_is_not_finite_stops_the_run_before_it_is_sent() {
    for mode in [ControlMode::Sampled, ControlMode::Continuous] {
        let mut sc = Scenario::paper();
        sc.control_mode = mode;
        let (mut sim, mut x0) = sc.build().unwrap();
        x0[4] = 1e160; // robot 1's ω
        let mut tape = Tape::default();
        let e = sim.run(&x0, &mut tape).unwrap_err();
        match &e {
            SimError::NonFiniteCommand { t, robot: 1, .. } => assert_eq!(*t, 0.0),
            other => panic!("{mode:?}: {other:?}"),
        }
        assert!(e.to_string().contains("robot 1"), "{e}");
        assert!(tape.0.is_empty(), "nothing was sent, nothing observed");
    }
}

/// Stops after a number of periods, either as an interrupt or as a failure.
struct StopAfter {
    periods: usize,
    interrupt: bool,
}

impl Observer for StopAfter {
    fn observe(&mut self, _: &Snapshot<'_>) -> Result<(), ObserverError> {
        if self.periods > 0 {
            self.periods -= 1;
            return Ok(());
        }
        Err(if self.interrupt {
            ObserverError::Interrupted
        } else {
            ObserverError::failed(std::io::Error::other("disk full"))
        })
    }
}

/// An observer's error stops the run as a typed `SimError::Observer`: an interrupt is
/// matched as a variant, a failure keeps its source error.
#[test]
fn an_observer_stops_a_run_with_a_typed_error() {
    let sc = Scenario::paper();
    let (mut sim, x0) = sc.build().unwrap();
    let mut stop = StopAfter {
        periods: 5,
        interrupt: true,
    };
    match sim.run(&x0, &mut stop).unwrap_err() {
        SimError::Observer {
            t,
            source: ObserverError::Interrupted,
        } => assert!((t - 0.5).abs() < 1e-12),
        other => panic!("{other:?}"),
    }
    let mut stop = StopAfter {
        periods: 0,
        interrupt: false,
    };
    let e = sim.run(&x0, &mut stop).unwrap_err();
    assert!(e.to_string().contains("disk full"), "{e}");
    let SimError::Observer {
        source: ObserverError::Failed(source),
        ..
    } = &e
    else {
        panic!("{e:?}")
    };
    let io = source.downcast_ref::<std::io::Error>().unwrap();
    assert_eq!(io.kind(), std::io::ErrorKind::Other);
    // and the simulator runs again from scratch afterwards
    assert!(sim.run(&x0, &mut NoObserver).is_ok());
}

/// A sensor that breaks at period 3: robot 2's x becomes NaN.
struct Broken;

impl formation_core::SensorNoise for Broken {
    fn corrupt(&mut self, period: usize, robot: usize, telemetry: &mut Telemetry) {
        if period == 3 && robot == 1 {
            telemetry.x = f64::NAN;
        }
    }
}

/// A measurement that is not finite is refused by the control loop, as on a real robot:
/// the run stops at that period, naming the robot and the field.
#[test]
fn a_measurement_that_is_not_finite_stops_the_run() {
    let sc = Scenario::paper();
    let (sim, x0) = sc.build().unwrap();
    let mut sim = sim.with_noise(Box::new(Broken));
    let mut tape = Tape::default();
    let e = sim.run(&x0, &mut tape).unwrap_err();
    match &e {
        SimError::Control {
            t,
            source:
                ControlLoopError::NonFinite {
                    index: 1,
                    field: "x",
                    ..
                },
        } => assert!((t - 0.3).abs() < 1e-12),
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("robot 2: measured x = NaN"), "{e}");
    assert_eq!(tape.0.len(), 3);
}

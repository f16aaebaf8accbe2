//! Formation maps and robot models with one deliberate defect, to check that the
//! conformance checks catch it: a map `F` that answers like `F` except for its
//! [`Defect`], a robot `R` that answers like `R` except for its [`RobotDefect`].

use formation_core::nalgebra::Vector2;
use formation_core::{
    Command, CommandLimits, Component, Dynamics, FormationError, FormationMap, Output,
    OutputLinearization, Real, StateSpace, Telemetry, TelemetryMap, Workspace,
};

/// What is wrong with a [`Mutant`].
#[derive(Clone, Copy, Debug)]
pub enum Defect {
    /// J̄̇z² has component `component` (every component if `None`) multiplied by
    /// `factor`.
    ScaledJbarDotZ2 {
        /// The wrong component, or all of them.
        component: Option<usize>,
        /// The factor it is off by.
        factor: f64,
    },
    /// `inverse` accepts every z¹: where `F` rejects one it answers `Ok` (ξ left as
    /// it was) instead of the error.
    InverseAcceptsAll,
    /// `inverse` panics where `z¹[component] > above` (for every scalar type).
    InversePanicsBeyond {
        /// The component tested.
        component: usize,
        /// The threshold.
        above: f64,
    },
    /// `forward` writes NaN into `z¹[component]` (and answers `Ok`).
    ForwardNan {
        /// The component made NaN.
        component: usize,
    },
    /// `forward` writes only the first `dim − 1` entries of `z¹`: a map that gets its own
    /// output length wrong.
    ForwardShort,
    /// The hand-written `jbar_dot_z2` indexes one past the end of its output.
    JbarDotZ2OutOfBounds,
}

/// `map` with `defect`. Only `robot_count`, `components`, `forward`, `inverse` and
/// `jbar_dot_z2` are forwarded; the rest are the trait's derived defaults.
#[derive(Clone, Copy, Debug)]
pub struct Mutant<F> {
    /// The correct map.
    pub map: F,
    /// What this copy gets wrong.
    pub defect: Defect,
}

impl<F> Mutant<F> {
    /// `map` with `defect`.
    pub fn new(map: F, defect: Defect) -> Self {
        Mutant { map, defect }
    }
}

impl<F: FormationMap> FormationMap for Mutant<F> {
    fn robot_count(&self) -> usize {
        self.map.robot_count()
    }
    fn components(&self) -> Vec<Component> {
        self.map.components()
    }
    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
        match self.defect {
            Defect::ForwardNan { component } => {
                self.map.forward(xi, z)?;
                z[component] = T::cst(f64::NAN);
                Ok(())
            }
            Defect::ForwardShort => {
                let mut all = z.to_vec();
                self.map.forward(xi, &mut all)?;
                let short = z.len() - 1;
                z[..short].copy_from_slice(&all[..short]);
                Ok(())
            }
            _ => self.map.forward(xi, z),
        }
    }
    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
        if let Defect::InversePanicsBeyond { component, above } = self.defect {
            let v = z[component].re();
            if v > above {
                panic!("inverse: z¹[{component}] = {v} is beyond {above}");
            }
        }
        match (self.map.inverse(z, xi), self.defect) {
            (Err(_), Defect::InverseAcceptsAll) => Ok(()),
            (r, _) => r,
        }
    }
    fn jbar_dot_z2(
        &self,
        z1: &[f64],
        z2: &[f64],
        out: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        self.map.jbar_dot_z2(z1, z2, out, ws)?;
        if let Defect::JbarDotZ2OutOfBounds = self.defect {
            let past = out.len();
            out[past] = 0.0;
        }
        if let Defect::ScaledJbarDotZ2 { component, factor } = self.defect {
            match component {
                Some(i) => out[i] *= factor,
                None => out.iter_mut().for_each(|v| *v *= factor),
            }
        }
        Ok(())
    }
}

/// What is wrong with a [`RobotMutant`].
#[derive(Clone, Copy, Debug)]
pub enum RobotDefect {
    /// `linearizing_input` panics where the heading ψ exceeds `heading` \[rad\].
    LinearizingPanicsBeyond {
        /// The threshold.
        heading: f64,
    },
    /// `derivative` writes NaN into `Ẋ[component]`.
    DerivativeNan {
        /// The component made NaN.
        component: usize,
    },
    /// `derivative` adds `2δ` instead of `δ`.
    DoubleDelta,
    /// `output` reports `ḣ` 1 % too fast.
    FastOutputRate,
    /// `lateral()` is false, but `linearizing_input` asks for `v_ref = υ_x`.
    LateralLeak,
    /// `state_from_telemetry` writes only the pose `x, y, ψ`.
    ShortStateFromTelemetry,
}

/// `robot` with `defect`; every method is forwarded except the defective one.
#[derive(Clone, Copy, Debug)]
pub struct RobotMutant<R> {
    /// The correct model.
    pub robot: R,
    /// What this copy gets wrong.
    pub defect: RobotDefect,
}

impl<R: StateSpace> StateSpace for RobotMutant<R> {
    fn name(&self) -> &str {
        "mutant"
    }
    fn state_dim(&self) -> usize {
        self.robot.state_dim()
    }
}

impl<R: Dynamics> Dynamics for RobotMutant<R> {
    fn derivative(&self, state: &[f64], command: Command, delta: &[f64], out: &mut [f64]) {
        self.robot.derivative(state, command, delta, out);
        match self.defect {
            RobotDefect::DerivativeNan { component } => out[component] = f64::NAN,
            RobotDefect::DoubleDelta => out.iter_mut().zip(delta).for_each(|(o, d)| *o += d),
            _ => {}
        }
    }
}

impl<R: OutputLinearization> OutputLinearization for RobotMutant<R> {
    fn output(&self, state: &[f64]) -> Output {
        let mut o = self.robot.output(state);
        if let RobotDefect::FastOutputRate = self.defect {
            o.h_dot *= 1.01;
        }
        o
    }
    fn linearizing_input(&self, state: &[f64], upsilon: Vector2<f64>) -> Command {
        if let RobotDefect::LinearizingPanicsBeyond { heading } = self.defect
            && state[2] > heading
        {
            panic!("linearizing_input: ψ = {} is beyond {heading}", state[2]);
        }
        let mut c = self.robot.linearizing_input(state, upsilon);
        if let RobotDefect::LateralLeak = self.defect {
            c.v_ref = upsilon.x;
        }
        c
    }
    fn limits(&self) -> &CommandLimits {
        self.robot.limits()
    }
}

impl<R: TelemetryMap> TelemetryMap for RobotMutant<R> {
    fn telemetry(&self, state: &[f64]) -> Telemetry {
        self.robot.telemetry(state)
    }
    fn state_from_telemetry(&self, telemetry: &Telemetry, out: &mut [f64]) {
        if let RobotDefect::ShortStateFromTelemetry = self.defect {
            out[..3].copy_from_slice(&[telemetry.x, telemetry.y, telemetry.psi]);
        } else {
            self.robot.state_from_telemetry(telemetry, out);
        }
    }
    fn lateral(&self) -> bool {
        self.robot.lateral()
    }
}

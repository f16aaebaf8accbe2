//! Groups of [`LANES`] values and the instruction set they run with: the vectorized hot
//! loops of the framework (a robot model's [`fleet_derivative`](crate::Dynamics::fleet_derivative),
//! the benchmark's fused kernel) are plain loops over `[f64; LANES]` that the compiler
//! turns into vector instructions, compiled three times (baseline, AVX2 + FMA, AVX-512)
//! by [`isa_variants!`](crate::isa_variants) and chosen at run time by
//! [`dispatch!`](crate::dispatch) from [`Isa::detect`].
//!
//! The three builds compute bit for bit the same values: Rust never contracts `a * b + c`
//! into a fused multiply-add on its own, so enabling FMA changes only the width of the
//! instructions, not the rounding.

/// Values per group: one AVX-512 vector of `f64`, two AVX2 vectors.
pub const LANES: usize = 8;
const _: () = assert!(LANES.is_power_of_two(), "lane sums halve the group");

/// A group of [`LANES`] values.
pub type Lane = [f64; LANES];

/// Below this many values a loop takes the baseline code ([`Isa::for_len`]).
pub const SHORT: usize = LANES;

/// The instruction set the kernels run with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    /// The baseline of the target (SSE2 on x86-64).
    Portable,
    /// AVX2 and FMA: a group of [`LANES`] values is two 4-wide vectors.
    Avx2,
    /// AVX-512 (F, DQ) with FMA: a group is one 8-wide vector.
    Avx512,
}

impl Isa {
    /// The widest set this CPU has, capped by the environment variable `FORMATION_SIMD`
    /// (`portable`, `avx2` or `avx512`; unset or anything else: no cap), detected once per
    /// process and then a single load.
    #[inline]
    pub fn detect() -> Self {
        static DETECTED: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *DETECTED.get_or_init(|| {
            let cap = std::env::var("FORMATION_SIMD").ok();
            Self::hardware().min(Self::parse_cap(cap.as_deref()))
        })
    }

    /// The cap named by a `FORMATION_SIMD` value (no cap for `None` or an unknown name).
    fn parse_cap(value: Option<&str>) -> Self {
        match value.map(str::to_ascii_lowercase).as_deref() {
            Some("portable") => Isa::Portable,
            Some("avx2") => Isa::Avx2,
            _ => Isa::Avx512,
        }
    }

    /// [`detect`](Self::detect) for a loop over `len` values, or
    /// [`Portable`](Self::Portable) below [`SHORT`] values: the baseline function is
    /// inlined into its caller, where a call into the wider code costs more than its
    /// vectors save (measured on a 2-robot team's control loop, whose slices hold 2 to
    /// 4 values).
    #[inline(always)]
    pub fn for_len(len: usize) -> Self {
        if len < SHORT {
            Isa::Portable
        } else {
            Self::detect()
        }
    }

    /// The widest set this CPU has (detected once per process).
    #[inline]
    pub fn hardware() -> Self {
        static HARDWARE: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *HARDWARE.get_or_init(Self::probe)
    }

    fn probe() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx512f") && has!("avx512dq") && has!("avx2") && has!("fma") {
                return Isa::Avx512;
            }
            if has!("avx2") && has!("fma") {
                return Isa::Avx2;
            }
        }
        Isa::Portable
    }
}

/// Calls `$avx512` or `$avx2` (wrappers of `$plain` made by `isa_variants!`) as the
/// [`Isa`] `$isa` says, else `$plain` (the same code for the baseline), with the same
/// arguments. `$isa` is clamped to [`Isa::hardware`], so an instruction set the CPU does
/// not have is never called.
#[macro_export]
macro_rules! dispatch {
    ($isa:expr, $plain:ident, $avx2:ident, $avx512:ident, ($($arg:expr),* $(,)?)) => {{
        #[cfg(target_arch = "x86_64")]
        let out = match $crate::simd::Isa::min($isa, $crate::simd::Isa::hardware()) {
            // SAFETY: clamped to `Isa::hardware`, which found those features at run time.
            $crate::simd::Isa::Avx512 => unsafe { $avx512($($arg),*) },
            $crate::simd::Isa::Avx2 => unsafe { $avx2($($arg),*) },
            $crate::simd::Isa::Portable => $plain($($arg),*),
        };
        #[cfg(not(target_arch = "x86_64"))]
        let out = {
            let _ = $isa;
            $plain($($arg),*)
        };
        out
    }};
}

/// The two wrappers of `$plain` that [`dispatch!`] calls: the same body compiled with
/// AVX2 and FMA (`$avx2`) and with AVX-512 (`$avx512`). `$plain` should be
/// `#[inline(always)]` so that its body is compiled inside each wrapper.
///
/// With generic arguments on the wrappers (`f, f_avx2::<A, 4>, f_avx512::<A, 8>, (...)`)
/// each wrapper calls `$plain` with its own: a kernel whose best group width differs by
/// instruction set.
#[macro_export]
macro_rules! isa_variants {
    ($plain:ident, $avx2:ident::<$($g2:tt),*>, $avx512:ident::<$($g5:tt),*>,
     ($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        fn $avx2($($arg: $ty),*) $(-> $ret)? {
            $plain::<$($g2),*>($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f,avx512dq,avx2,fma")]
        fn $avx512($($arg: $ty),*) $(-> $ret)? {
            $plain::<$($g5),*>($($arg),*)
        }
    };
    ($plain:ident $(::<$($gen:ty),*>)?, $avx2:ident, $avx512:ident,
     ($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        fn $avx2($($arg: $ty),*) $(-> $ret)? {
            $plain $(::<$($gen),*>)? ($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f,avx512dq,avx2,fma")]
        fn $avx512($($arg: $ty),*) $(-> $ret)? {
            $plain $(::<$($gen),*>)? ($($arg),*)
        }
    };
}

/// `s[g..g + LANES]` as a group.
///
/// # Panics
/// If `s` has fewer than `g + LANES` values.
#[inline(always)]
pub fn load(s: &[f64], g: usize) -> Lane {
    s[g..g + LANES].try_into().expect("a whole group")
}

/// Writes the group `v` to `s[g..g + LANES]`.
///
/// # Panics
/// If `s` has fewer than `g + LANES` values.
#[inline(always)]
pub fn store(s: &mut [f64], g: usize, v: &Lane) {
    s[g..g + LANES].copy_from_slice(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_environment_caps_the_instruction_set() {
        assert_eq!(Isa::parse_cap(Some("portable")), Isa::Portable);
        assert_eq!(Isa::parse_cap(Some("AVX2")), Isa::Avx2);
        assert_eq!(Isa::parse_cap(Some("avx512")), Isa::Avx512);
        assert_eq!(Isa::parse_cap(None), Isa::Avx512);
        assert!(Isa::detect() <= Isa::hardware());
    }
}

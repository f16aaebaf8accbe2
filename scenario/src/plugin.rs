//! A user's own formations and robot models *beside* the built-in ones in one scenario
//! format: [`Plugin<B, U>`] reads an enum value of RON such as `Chain(robots: 5)` or
//! `Triangle(zeta: 0.0)` by its variant name, as the built-in `B` when the name is one of
//! `B`'s variants and as the user's `U` otherwise. The same holds for a scenario's
//! `safety.filter` (`Plugin<FilterSpec, MyFilter>`, see [`crate::safety`]).
//!
//! ```
//! use formation_scenario::plugin::Plugin;
//! use formation_scenario::scenario::{ModelSpec, Scenario};
//! use formations::FormationSpec;
//! # use formation_core::{ParameterError, error::require_finite};
//! # use formation_scenario::scenario::FormationSource;
//! # use serde::{Deserialize, Serialize};
//! # #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
//! # pub enum MySpec { Mine { zeta: f64 } }
//! # impl FormationSource for MySpec {
//! #     type Map = formations::PaperPair;
//! #     fn validate(&self) -> Result<(), ParameterError> { Ok(()) }
//! #     fn build(&self) -> formations::PaperPair { formations::PaperPair { zeta: 0.0 } }
//! # }
//! // `formation:` may be any built-in formation or a `MySpec`; `model:` any built-in model
//! type MyScenario = Scenario<Plugin<FormationSpec, MySpec>, ModelSpec>;
//! let paper = MyScenario::parse(formation_scenario::scenario::PAPER_SCENARIO, "paper.ron", None);
//! assert!(matches!(paper.unwrap().formation, Plugin::Builtin(FormationSpec::PaperPair { .. })));
//! ```
//!
//! # How it reads
//! Its [`Deserialize`] asks the format for an enum, reads the variant's name, and hands
//! the rest of the value (the variant's contents, still unread) to `B`'s or `U`'s own
//! `Deserialize` through a small adaptor that replays the name. The contents are parsed
//! by the format as before, so a syntax error, a missing or unknown field
//! (`deny_unknown_fields`) or a mistyped value inside them keeps its message and its
//! `line:column`. A name that is neither `B`'s nor `U`'s is an error listing both sets
//! of variant names.
//!
//! # Requirements
//! `B` and `U` are enums whose `Deserialize` asks for an enum with their variant names
//! (`#[derive(Deserialize)]` on an enum does; a `Plugin` does not, so plug-ins do not
//! nest). A variant name both have is read as the built-in one; [`Plugin::shadowed`]
//! lists such names so a test can forbid them.

use crate::scenario::{BuiltRobot, FilterSource, FormationSource, RobotContext, RobotSource};
use formation_core::{
    Component, FormationError, FormationMap, ParameterError, Real, SafetyFilter, Workspace,
};
use formations::FormationSpec;
use serde::de::{self, DeserializeSeed, Deserializer, EnumAccess, IntoDeserializer, Visitor};
use serde::{Deserialize, Serialize, Serializer};
use std::any::TypeId;
use std::collections::HashMap;
use std::fmt;
use std::marker::PhantomData;
use std::sync::{Mutex, PoisonError};

/// A built-in description `B` or a user's `U`, read by variant name (see the
/// [module documentation](self)).
#[derive(Clone, PartialEq)]
pub enum Plugin<B, U> {
    /// A built-in one (its variant name is one of `B`'s).
    Builtin(B),
    /// The user's own.
    User(U),
}

impl<B: fmt::Debug, U: fmt::Debug> fmt::Debug for Plugin<B, U> {
    /// As the value inside, so messages read as they do for `B` or `U` alone.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Plugin::Builtin(b) => b.fmt(f),
            Plugin::User(u) => u.fmt(f),
        }
    }
}

impl<B: Serialize, U: Serialize> Serialize for Plugin<B, U> {
    /// As the value inside (the variant name says which it is).
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Plugin::Builtin(b) => b.serialize(s),
            Plugin::User(u) => u.serialize(s),
        }
    }
}

/// The variant names of the enum `T` as its `Deserialize` gives them to
/// `deserialize_enum` (empty if `T` does not ask for an enum). Asked once per type.
pub fn variant_names<T: for<'de> Deserialize<'de> + 'static>() -> &'static [&'static str] {
    static CACHE: Mutex<Option<HashMap<TypeId, &'static [&'static str]>>> = Mutex::new(None);
    let lock = || CACHE.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(&names) = lock().as_ref().and_then(|c| c.get(&TypeId::of::<T>())) {
        return names;
    }
    // asked without the lock held, whatever `T::deserialize` does
    let mut names: &'static [&'static str] = &[];
    let _ = T::deserialize(Introspect(&mut names));
    lock()
        .get_or_insert_with(HashMap::new)
        .insert(TypeId::of::<T>(), names);
    names
}

/// A deserializer that records the variant names asked for and fails.
struct Introspect<'a>(&'a mut &'static [&'static str]);

impl<'de> Deserializer<'de> for Introspect<'_> {
    type Error = de::value::Error;
    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
        Err(de::Error::custom("not an enum"))
    }
    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        variants: &'static [&'static str],
        _: V,
    ) -> Result<V::Value, Self::Error> {
        *self.0 = variants;
        Err(de::Error::custom("introspected"))
    }
    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
        byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map struct
        identifier ignored_any
    }
}

/// `` `A`, `B` and `C` `` (or "none").
fn list(names: &[&str]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("`{n}`")).collect();
    match quoted.split_last() {
        None => "none".to_string(),
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
    }
}

impl<B, U> Plugin<B, U>
where
    B: for<'de> Deserialize<'de> + 'static,
    U: for<'de> Deserialize<'de> + 'static,
{
    /// The built-in variant names (`B`'s).
    pub fn builtin_variants() -> &'static [&'static str] {
        variant_names::<B>()
    }

    /// The user's variant names (`U`'s).
    pub fn user_variants() -> &'static [&'static str] {
        variant_names::<U>()
    }

    /// The user's variant names that a built-in one hides (read as the built-in).
    pub fn shadowed() -> Vec<&'static str> {
        let b = Self::builtin_variants();
        Self::user_variants()
            .iter()
            .copied()
            .filter(|n| b.contains(n))
            .collect()
    }

    /// The message for a variant name that is neither `B`'s nor `U`'s.
    pub fn unknown_variant_message(found: &str) -> String {
        format!(
            "Unexpected variant named `{found}`, expected a built-in one ({}) or one of this program's own ({})",
            list(Self::builtin_variants()),
            list(Self::user_variants())
        )
    }
}

impl<'de, B, U> Deserialize<'de> for Plugin<B, U>
where
    B: for<'a> Deserialize<'a> + 'static,
    U: for<'a> Deserialize<'a> + 'static,
{
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        // the formats read here (RON, JSON) take the name from the input and leave the
        // check of it to the visitor: it is checked against both sides below
        d.deserialize_enum("", &[], PluginVisitor(PhantomData))
    }
}

struct PluginVisitor<B, U>(PhantomData<(B, U)>);

impl<'de, B, U> Visitor<'de> for PluginVisitor<B, U>
where
    B: for<'a> Deserialize<'a> + 'static,
    U: for<'a> Deserialize<'a> + 'static,
{
    type Value = Plugin<B, U>;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "one of the variants {} or {}",
            list(Plugin::<B, U>::builtin_variants()),
            list(Plugin::<B, U>::user_variants())
        )
    }
    fn visit_enum<A: EnumAccess<'de>>(self, data: A) -> Result<Self::Value, A::Error> {
        let (VariantName(name), variant) = data.variant::<VariantName>()?;
        let replay = Replay {
            name: name.clone(),
            variant,
        };
        if Plugin::<B, U>::builtin_variants().contains(&name.as_str()) {
            B::deserialize(replay).map(Plugin::Builtin)
        } else if Plugin::<B, U>::user_variants().contains(&name.as_str()) {
            U::deserialize(replay).map(Plugin::User)
        } else {
            Err(de::Error::custom(Plugin::<B, U>::unknown_variant_message(
                &name,
            )))
        }
    }
}

/// An enum variant's name, read as an identifier.
struct VariantName(String);

impl<'de> Deserialize<'de> for VariantName {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct NameVisitor;
        impl Visitor<'_> for NameVisitor {
            type Value = VariantName;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a variant name")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<VariantName, E> {
                Ok(VariantName(v.to_owned()))
            }
        }
        d.deserialize_identifier(NameVisitor)
    }
}

/// A deserializer of one enum value whose variant name was already read: it gives the
/// name back to whoever asks for the variant, and the format's own access to the
/// variant's contents (unread), so they are parsed by the format itself.
struct Replay<A> {
    name: String,
    variant: A,
}

impl<'de, A: de::VariantAccess<'de>> Deserializer<'de> for Replay<A> {
    type Error = A::Error;
    fn deserialize_any<W: Visitor<'de>>(self, visitor: W) -> Result<W::Value, Self::Error> {
        visitor.visit_enum(self)
    }
    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
        byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map struct
        enum identifier ignored_any
    }
}

impl<'de, A: de::VariantAccess<'de>> EnumAccess<'de> for Replay<A> {
    type Error = A::Error;
    type Variant = A;
    fn variant_seed<S: DeserializeSeed<'de>>(self, seed: S) -> Result<(S::Value, A), Self::Error> {
        let name: de::value::StringDeserializer<A::Error> = self.name.into_deserializer();
        Ok((seed.deserialize(name)?, self.variant))
    }
}

/// The map of a [`Plugin`] formation: the built-in's or the user's, dispatching
/// statically (every method, the hand-written Jacobians of either side included).
#[derive(Debug, Clone, PartialEq)]
pub enum PluginMap<B, U> {
    /// A built-in formation's map.
    Builtin(B),
    /// The user's map.
    User(U),
}

macro_rules! dispatch {
    ($self:ident, $f:ident => $e:expr) => {
        match $self {
            PluginMap::Builtin($f) => $e,
            PluginMap::User($f) => $e,
        }
    };
}

impl<B: FormationMap, U: FormationMap> FormationMap for PluginMap<B, U> {
    fn robot_count(&self) -> usize {
        dispatch!(self, f => f.robot_count())
    }
    fn components(&self) -> Vec<Component> {
        dispatch!(self, f => f.components())
    }
    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
        dispatch!(self, f => f.forward(xi, z))
    }
    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
        dispatch!(self, f => f.inverse(z, xi))
    }
    fn check_inverse(&self, z: &[f64], xi: &mut [f64]) -> Result<(), FormationError> {
        dispatch!(self, f => f.check_inverse(z, xi))
    }
    fn dim(&self) -> usize {
        dispatch!(self, f => f.dim())
    }
    fn state(
        &self,
        xi: &[f64],
        xi_dot: &[f64],
        z1: &mut [f64],
        z2: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        dispatch!(self, f => f.state(xi, xi_dot, z1, z2, ws))
    }
    fn jbar_mul(
        &self,
        z1: &[f64],
        r: &[f64],
        out: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        dispatch!(self, f => f.jbar_mul(z1, r, out, ws))
    }
    fn jbar_dot_z2(
        &self,
        z1: &[f64],
        z2: &[f64],
        out: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        dispatch!(self, f => f.jbar_dot_z2(z1, z2, out, ws))
    }
    fn acceleration(
        &self,
        z1: &[f64],
        z2: &[f64],
        r: &[f64],
        mu: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        dispatch!(self, f => f.acceleration(z1, z2, r, mu, ws))
    }
}

impl<B: FormationSource, U: FormationSource> FormationSource for Plugin<B, U> {
    type Map = PluginMap<B::Map, U::Map>;
    fn validate(&self) -> Result<(), ParameterError> {
        match self {
            Plugin::Builtin(b) => b.validate(),
            Plugin::User(u) => u.validate(),
        }
    }
    fn build(&self) -> Self::Map {
        match self {
            Plugin::Builtin(b) => PluginMap::Builtin(b.build()),
            Plugin::User(u) => PluginMap::User(u.build()),
        }
    }
    fn builtin(&self) -> Option<FormationSpec> {
        match self {
            Plugin::Builtin(b) => b.builtin(),
            Plugin::User(u) => u.builtin(),
        }
    }
    fn robot_count(&self) -> Option<usize> {
        match self {
            Plugin::Builtin(b) => b.robot_count(),
            Plugin::User(u) => u.robot_count(),
        }
    }
}

impl<B: Default, U> Default for Plugin<B, U> {
    /// The built-in default (for a filter: the one of `safety: Some(())`).
    fn default() -> Self {
        Plugin::Builtin(B::default())
    }
}

impl<B: FilterSource, U: FilterSource> FilterSource for Plugin<B, U> {
    fn build(&self) -> Result<Option<Box<dyn SafetyFilter>>, ParameterError> {
        match self {
            Plugin::Builtin(b) => b.build(),
            Plugin::User(u) => u.build(),
        }
    }
    fn name(&self) -> String {
        match self {
            Plugin::Builtin(b) => b.name(),
            Plugin::User(u) => u.name(),
        }
    }
}

impl<B: RobotSource, U: RobotSource> RobotSource for Plugin<B, U> {
    fn build(&self, ctx: &RobotContext<'_>) -> Result<BuiltRobot, ParameterError> {
        match self {
            Plugin::Builtin(b) => b.build(ctx),
            Plugin::User(u) => u.build(ctx),
        }
    }
    fn footprint(&self) -> Option<f64> {
        match self {
            Plugin::Builtin(b) => b.footprint(),
            Plugin::User(u) => u.footprint(),
        }
    }
    fn help() -> String {
        B::help() + &U::help()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    enum Builtin {
        Chain { robots: usize },
        Pair,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    enum Mine {
        Triangle {
            #[serde(default)]
            zeta: f64,
        },
        Pair,
        Wrapped(f64),
    }

    type Both = Plugin<Builtin, Mine>;

    #[derive(Debug, Deserialize)]
    struct Holder {
        #[allow(dead_code)]
        before: u32,
        value: Both,
    }

    fn parse(text: &str) -> Result<Both, ron::error::SpannedError> {
        ron::from_str::<Holder>(text).map(|h| h.value)
    }

    #[test]
    fn variant_names_are_read_from_the_derived_deserialize() {
        assert_eq!(Both::builtin_variants(), ["Chain", "Pair"]);
        assert_eq!(Both::user_variants(), ["Triangle", "Pair", "Wrapped"]);
        assert_eq!(Both::shadowed(), ["Pair"]);
        assert!(variant_names::<u32>().is_empty());
    }

    #[test]
    fn each_name_goes_to_its_side() {
        assert_eq!(
            parse("(before: 1, value: Chain(robots: 3))").unwrap(),
            Plugin::Builtin(Builtin::Chain { robots: 3 })
        );
        assert_eq!(
            parse("(before: 1, value: Triangle())").unwrap(),
            Plugin::User(Mine::Triangle { zeta: 0.0 })
        );
        assert_eq!(
            parse("(before: 1, value: Wrapped(2.5))").unwrap(),
            Plugin::User(Mine::Wrapped(2.5))
        );
        // a name both have is the built-in one
        assert_eq!(
            parse("(before: 1, value: Pair)").unwrap(),
            Plugin::Builtin(Builtin::Pair)
        );
    }

    #[test]
    fn errors_inside_a_variant_keep_their_message_and_position() {
        // the same text read as the user's type alone and through the plug-in
        let alone = |t: &str| {
            #[derive(Debug, Deserialize)]
            #[allow(dead_code)]
            struct H {
                before: u32,
                value: Mine,
            }
            ron::from_str::<H>(t).unwrap_err()
        };
        for text in [
            "(before: 1,\n value: Triangle(zeta: 1.0, eta: 2.0))",
            "(before: 1,\n value: Triangle(zeta: \"x\"))",
            "(before: 1,\n value: Triangle(zeta: 1.0",
        ] {
            let want = alone(text);
            let got = parse(text).unwrap_err();
            assert_eq!(got.to_string(), want.to_string(), "{text}");
            assert_eq!(got.span.start.line, 2, "{text}: {got}");
        }
        let e = parse("(before: 1,\n value: Triangle(zeta: 1.0, eta: 2.0))").unwrap_err();
        assert!(e.to_string().contains("`eta`"), "{e}");
    }

    #[test]
    fn an_unknown_name_lists_both_sets_at_its_position() {
        let text = "(before: 1,\n   value: Diamond(robots: 4))";
        let e = parse(text).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains(
                "Unexpected variant named `Diamond`, expected a built-in one (`Chain` or `Pair`) or one of this program's own (`Triangle`, `Pair` or `Wrapped`)"
            ),
            "{msg}"
        );
        // where the built-in enum alone reports its unknown variant
        let alone = ron::from_str::<Builtin>("\n   Diamond(robots: 4)").unwrap_err();
        assert_eq!(e.span.start.line, 2, "{msg}");
        assert_eq!(
            e.span.start.col,
            alone.span.start.col + "value: ".len(),
            "{msg} / {alone}"
        );
    }

    #[test]
    fn it_serializes_as_the_value_inside() {
        let v: Both = Plugin::User(Mine::Triangle { zeta: 0.5 });
        let text = ron::to_string(&v).unwrap();
        assert_eq!(text, ron::to_string(&Mine::Triangle { zeta: 0.5 }).unwrap());
        assert_eq!(format!("{v:?}"), "Triangle { zeta: 0.5 }");
    }
}

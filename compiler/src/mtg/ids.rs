//! The AMORPHEUS limb-type table (facts 7.4): a 4-wide one-hot per body name,
//! used by the `id` feature of the `amorpheus` and `*_id` observation configs.
//!
//! The table is data: [`AMORPHEUS_IDS`] lists every name rule, in lookup order.
//! mxt adds one rule of its own for MuJoCo unimal names (`torso/0`, `limb/k`),
//! which the original never saw because it read Brax conversions of them.

use serde::{Deserialize, Serialize};

/// A limb type of the AMORPHEUS table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimbClass {
    /// (1, 0, 0, 0).
    Root,
    /// (0, 1, 0, 0).
    Thigh,
    /// (0, 0, 1, 0).
    Leg,
    /// (0, 0, 0, 1).
    Foot,
    /// (0, 0, 0, 0): goals, objects, `d4_limb_*`, `limb_end_*`.
    Zeros,
}

impl LimbClass {
    /// The one-hot vector of this class.
    pub fn one_hot(self) -> [f64; 4] {
        match self {
            LimbClass::Root => [1.0, 0.0, 0.0, 0.0],
            LimbClass::Thigh => [0.0, 1.0, 0.0, 0.0],
            LimbClass::Leg => [0.0, 0.0, 1.0, 0.0],
            LimbClass::Foot => [0.0, 0.0, 0.0, 1.0],
            LimbClass::Zeros => [0.0; 4],
        }
    }
}

/// Which names a rule matches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NamePattern {
    /// Exactly this name.
    Exact(&'static str),
    /// `prefix` followed by a decimal index in `lo..=hi` (no sign, no leading zeros).
    Indexed { prefix: &'static str, lo: u32, hi: u32 },
}

impl NamePattern {
    /// Whether `name` matches.
    pub fn matches(&self, name: &str) -> bool {
        match *self {
            NamePattern::Exact(n) => n == name,
            NamePattern::Indexed { prefix, lo, hi } => match name.strip_prefix(prefix) {
                Some(digits) => parse_index(digits).is_some_and(|i| (lo..=hi).contains(&i)),
                None => false,
            },
        }
    }
}

fn parse_index(digits: &str) -> Option<u32> {
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) || (digits.len() > 1 && digits.starts_with('0')) {
        return None;
    }
    digits.parse().ok()
}

/// One rule of the table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IdRule {
    pub pattern: NamePattern,
    pub class: LimbClass,
}

const ANY: u32 = u32::MAX;

const fn exact(name: &'static str, class: LimbClass) -> IdRule {
    IdRule { pattern: NamePattern::Exact(name), class }
}

const fn indexed(prefix: &'static str, lo: u32, hi: u32, class: LimbClass) -> IdRule {
    IdRule { pattern: NamePattern::Indexed { prefix, lo, hi }, class }
}

/// The AMORPHEUS table of facts 7.4, keyed by body name without the
/// original's `agent1___`/`capN___` component prefix. The first matching rule wins.
pub static AMORPHEUS_IDS: &[IdRule] = &[
    // root
    exact("$ Torso", LimbClass::Root),
    exact("torso", LimbClass::Root),
    exact("torso_0", LimbClass::Root),
    exact("palm", LimbClass::Root),
    // thigh
    indexed("Aux 1_", 0, 9, LimbClass::Thigh),
    indexed("Aux 2_", 0, 9, LimbClass::Thigh),
    indexed("torso_", 1, 10, LimbClass::Thigh),
    indexed("d1_limb_", 0, 21, LimbClass::Thigh),
    exact("thigh", LimbClass::Thigh),
    exact("bthigh", LimbClass::Thigh),
    // leg
    indexed("$ Body 4_", 0, 9, LimbClass::Leg),
    indexed("$ Body 5_", 0, 9, LimbClass::Leg),
    indexed("d2_limb_", 0, ANY, LimbClass::Leg),
    indexed("thumb_middle_", 0, ANY, LimbClass::Leg),
    // foot
    indexed("d3_limb_", 0, ANY, LimbClass::Foot),
    exact("foot", LimbClass::Foot),
    // zeros
    exact("Ball", LimbClass::Zeros),
    exact("Ball_1", LimbClass::Zeros),
    exact("Ball_2", LimbClass::Zeros),
    exact("Target", LimbClass::Zeros),
    exact("Box", LimbClass::Zeros),
    exact("Z_Target", LimbClass::Zeros),
    exact("Z_Target_1", LimbClass::Zeros),
    exact("Z_Target_2", LimbClass::Zeros),
    indexed("d4_limb_", 0, ANY, LimbClass::Zeros),
    indexed("limb_end_", 0, ANY, LimbClass::Zeros),
];

/// Where a body sits in the agent tree, for the MuJoCo-unimal rule.
#[derive(Clone, Copy, Debug)]
pub struct TreePlace {
    /// Edges from the agent root (root = 0).
    pub depth: usize,
    /// No child bodies (an end effector).
    pub leaf: bool,
}

/// The limb class of a body name, or `None` when no rule knows the name (the
/// original raised an error there; mxt writes zeros and marks the node).
///
/// Lookup: strip an original component prefix (`agent1___`), look the name up
/// in [`AMORPHEUS_IDS`]; failing that, MuJoCo unimal names are mapped to the
/// names of the Brax conversion first: `torso/0` -> `torso_0`, and a limb
/// `limb/k` -> `limb_end_k` when it is a leaf, else `d{depth}_limb_k`.
pub fn limb_class(name: &str, place: Option<TreePlace>) -> Option<LimbClass> {
    let bare = strip_component_prefix(name);
    if let Some(c) = lookup(bare) {
        return Some(c);
    }
    let brax = unimal_brax_name(bare, place?)?;
    lookup(&brax)
}

fn lookup(name: &str) -> Option<LimbClass> {
    AMORPHEUS_IDS.iter().find(|r| r.pattern.matches(name)).map(|r| r.class)
}

fn strip_component_prefix(name: &str) -> &str {
    match name.split_once("___") {
        Some((component, rest)) if !component.is_empty() && !rest.is_empty() => rest,
        _ => name,
    }
}

fn unimal_brax_name(name: &str, place: TreePlace) -> Option<String> {
    if name == "torso/0" {
        return Some("torso_0".into());
    }
    let k = parse_index(name.strip_prefix("limb/")?)?;
    Some(if place.leaf { format!("limb_end_{k}") } else { format!("d{}_limb_{k}", place.depth) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn procedural_names_follow_the_table() {
        assert_eq!(limb_class("torso", None), Some(LimbClass::Root));
        assert_eq!(limb_class("agent1___torso_0", None), Some(LimbClass::Root));
        assert_eq!(limb_class("Aux 1_3", None), Some(LimbClass::Thigh));
        assert_eq!(limb_class("torso_4", None), Some(LimbClass::Thigh));
        assert_eq!(limb_class("$ Body 5_2", None), Some(LimbClass::Leg));
        assert_eq!(limb_class("cap1___Ball", None), Some(LimbClass::Zeros));
        assert_eq!(limb_class("Aux 1_10", None), None, "the original table stops at index 9");
        assert_eq!(limb_class("Aux 1_01", None), None);
        assert_eq!(limb_class("torso_11", None), None);
    }

    #[test]
    fn unimal_names_map_through_depth_and_leaves() {
        let inner = TreePlace { depth: 2, leaf: false };
        let leaf = TreePlace { depth: 3, leaf: true };
        assert_eq!(limb_class("torso/0", Some(TreePlace { depth: 0, leaf: false })), Some(LimbClass::Root));
        assert_eq!(limb_class("limb/7", Some(TreePlace { depth: 1, leaf: false })), Some(LimbClass::Thigh));
        assert_eq!(limb_class("limb/7", Some(inner)), Some(LimbClass::Leg));
        assert_eq!(limb_class("limb/7", Some(TreePlace { depth: 3, leaf: false })), Some(LimbClass::Foot));
        assert_eq!(limb_class("limb/7", Some(TreePlace { depth: 4, leaf: false })), Some(LimbClass::Zeros));
        assert_eq!(limb_class("limb/7", Some(leaf)), Some(LimbClass::Zeros));
        assert_eq!(limb_class("limb/x", Some(leaf)), None);
    }
}

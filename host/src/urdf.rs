//! Loading a serial 6-DoF chain from URDF (`urdf-rs`): the joints on the
//! path from a base link to a tip link, fixed joints folded into transforms.

use std::collections::HashMap;
use std::f64::consts::TAU;
use std::path::Path;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::chain::{RevoluteJoint, SerialChain};
use crate::robot::{JointLimits, Robot, DOF};

/// Acceleration limit used when the URDF gives none (URDF < 1.2 cannot), in
/// rad/s².
pub const DEFAULT_ACC_RAD_S2: f64 = 10.0;

/// Why a URDF could not become a Ballista robot.
#[derive(Debug, thiserror::Error)]
pub enum UrdfError {
    /// The file could not be read or parsed.
    #[error("cannot parse URDF: {0}")]
    Parse(String),
    /// A named link does not exist.
    #[error("link `{0}` not found in the URDF")]
    UnknownLink(String),
    /// The tip link is not below the base link.
    #[error("link `{tip}` is not a descendant of `{base}`")]
    NotConnected {
        /// Base link asked for.
        base: String,
        /// Tip link asked for.
        tip: String,
    },
    /// A joint type Ballista cannot plan for sits on the chain.
    #[error("joint `{joint}` is {kind}; only revolute, continuous and fixed joints are supported")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// The chain does not have six moving joints.
    #[error("chain from `{base}` to `{tip}` has {found} moving joints, expected 6")]
    WrongDof {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
        /// Moving joints found.
        found: usize,
    },
    /// A number in the file is unusable (NaN, zero axis, inverted limits).
    #[error("joint `{joint}`: {what}")]
    BadValue {
        /// Joint name.
        joint: String,
        /// What is wrong.
        what: String,
    },
}

fn origin(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [r, p, yaw] = pose.rpy.0;
    // URDF rpy is fixed-axis XYZ: R = Rz(yaw)·Ry(pitch)·Rx(roll).
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yaw),
    )
}

/// Loads the chain `base_link` → `tip_link` from a URDF file.
pub fn load_urdf_file(path: &Path, base_link: &str, tip_link: &str) -> Result<Robot, UrdfError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| UrdfError::Parse(format!("{}: {e}", path.display())))?;
    load_urdf_str(&text, base_link, tip_link)
}

/// Loads the chain `base_link` → `tip_link` from URDF text.
///
/// Continuous joints get ±2π position limits; joints without an
/// acceleration limit get [`DEFAULT_ACC_RAD_S2`]; jerk limits are 20× the
/// acceleration limits.
pub fn load_urdf_str(text: &str, base_link: &str, tip_link: &str) -> Result<Robot, UrdfError> {
    // Editors on some systems save UTF-8 with a byte-order mark.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let model = urdf_rs::read_from_string(text).map_err(|e| {
        UrdfError::Parse(
            match locate_bad_number(text).or_else(|| locate_bad_xml(text)) {
                Some(where_) => format!("{where_} ({e})"),
                None => e.to_string(),
            },
        )
    })?;
    for link in [base_link, tip_link] {
        if !model.links.iter().any(|l| l.name == link) {
            return Err(UrdfError::UnknownLink(link.to_string()));
        }
    }
    let by_child: HashMap<&str, &urdf_rs::Joint> = model
        .joints
        .iter()
        .map(|j| (j.child.link.as_str(), j))
        .collect();
    // Walk up from the tip, then reverse into base → tip order.
    let mut path = Vec::new();
    // A chain visits each joint at most once: more steps than joints means
    // the parent links form a loop, which is not a tree.
    let mut link = tip_link;
    while link != base_link {
        let joint = by_child.get(link).ok_or_else(|| UrdfError::NotConnected {
            base: base_link.to_string(),
            tip: tip_link.to_string(),
        })?;
        if path.len() == model.joints.len() {
            return Err(UrdfError::NotConnected {
                base: base_link.to_string(),
                tip: tip_link.to_string(),
            });
        }
        path.push(*joint);
        link = joint.parent.link.as_str();
    }
    path.reverse();

    let mut joints = Vec::new();
    let mut limits = JointLimits {
        lower_rad: vec![],
        upper_rad: vec![],
        vel_rad_s: vec![],
        acc_rad_s2: vec![],
        jerk_rad_s3: vec![],
    };
    let mut pending = Isometry3::identity();
    for joint in path {
        let bad = |what: String| UrdfError::BadValue {
            joint: joint.name.clone(),
            what,
        };
        let o = origin(&joint.origin);
        if !o.translation.vector.iter().all(|v| v.is_finite())
            || !o.rotation.coords.iter().all(|v| v.is_finite())
        {
            return Err(bad("origin is not finite".into()));
        }
        pending *= o;
        let (lower, upper) = match joint.joint_type {
            urdf_rs::JointType::Fixed => continue,
            urdf_rs::JointType::Revolute => (joint.limit.lower, joint.limit.upper),
            urdf_rs::JointType::Continuous => (-TAU, TAU),
            ref other => {
                return Err(UrdfError::UnsupportedJoint {
                    joint: joint.name.clone(),
                    kind: format!("{other:?}").to_lowercase(),
                })
            }
        };
        if !(lower.is_finite() && upper.is_finite() && lower < upper) {
            return Err(bad(format!("position limits [{lower}, {upper}] unusable")));
        }
        let velocity = joint.limit.velocity;
        if !(velocity.is_finite() && velocity > 0.0) {
            return Err(bad(format!("velocity limit {velocity} unusable")));
        }
        let acc = if joint.limit.acceleration.is_finite() && joint.limit.acceleration > 0.0 {
            joint.limit.acceleration
        } else {
            DEFAULT_ACC_RAD_S2
        };
        let axis = Vector3::from(joint.axis.xyz.0);
        if !axis.iter().all(|v| v.is_finite()) {
            return Err(bad(format!(
                "rotation axis [{}, {}, {}] is not finite",
                axis.x, axis.y, axis.z
            )));
        }
        let axis = Unit::try_new(axis, 1e-12).ok_or_else(|| bad("zero rotation axis".into()))?;
        joints.push(RevoluteJoint {
            name: joint.name.clone(),
            parent_T_joint: pending,
            axis,
        });
        pending = Isometry3::identity();
        limits.lower_rad.push(lower);
        limits.upper_rad.push(upper);
        limits.vel_rad_s.push(velocity);
        limits.acc_rad_s2.push(acc);
        limits.jerk_rad_s3.push(20.0 * acc);
    }
    if joints.len() != DOF {
        return Err(UrdfError::WrongDof {
            base: base_link.to_string(),
            tip: tip_link.to_string(),
            found: joints.len(),
        });
    }
    Ok(Robot {
        name: model.name.clone(),
        chain: SerialChain {
            joints,
            last_T_flange: pending,
        },
        limits,
        flange_T_tcp: Isometry3::identity(),
        ur_dh: None,
    })
}

/// The numeric attributes of URDF elements and how many numbers each holds.
const NUMERIC_ATTRIBUTES: &[(&str, &[(&str, usize)])] = &[
    ("origin", &[("xyz", 3), ("rpy", 3)]),
    ("axis", &[("xyz", 3)]),
    (
        "limit",
        &[
            ("lower", 1),
            ("upper", 1),
            ("effort", 1),
            ("velocity", 1),
            ("acceleration", 1),
        ],
    ),
    ("dynamics", &[("damping", 1), ("friction", 1)]),
    (
        "safety_controller",
        &[
            ("soft_lower_limit", 1),
            ("soft_upper_limit", 1),
            ("k_position", 1),
            ("k_velocity", 1),
        ],
    ),
    ("calibration", &[("rising", 1), ("falling", 1)]),
    ("mimic", &[("multiplier", 1), ("offset", 1)]),
    ("mass", &[("value", 1)]),
    (
        "inertia",
        &[
            ("ixx", 1),
            ("ixy", 1),
            ("ixz", 1),
            ("iyy", 1),
            ("iyz", 1),
            ("izz", 1),
        ],
    ),
    ("box", &[("size", 3)]),
    ("cylinder", &[("radius", 1), ("length", 1)]),
    ("sphere", &[("radius", 1)]),
    ("mesh", &[("scale", 3)]),
    ("color", &[("rgba", 4)]),
];

/// Where a URDF that `urdf-rs` refuses holds a number that is not one: the
/// first numeric attribute ([`NUMERIC_ATTRIBUTES`]) that does not parse as
/// its count of numbers, with its line and the joint, link or material it
/// belongs to. Only the top-level `<joint>`, `<link>` and `<material>`
/// elements are read, as `urdf-rs` reads only those (`<gazebo>` or
/// `<transmission>` blocks are skipped). `None` when every number parses
/// (the file is wrong in another way).
fn locate_bad_number(text: &str) -> Option<String> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(text);
    // Elements open around the next event (the root `<robot>` is depth 1).
    let mut depth = 0usize;
    // The open top-level element: its tag, and what it is called in a
    // message (`joint `j4``), for the three that `urdf-rs` reads.
    let mut top: Option<String> = None;
    loop {
        let at = usize::try_from(reader.buffer_position()).unwrap_or(usize::MAX);
        let (e, empty) = match reader.read_event() {
            Ok(Event::Start(e)) => (e, false),
            Ok(Event::Empty(e)) => (e, true),
            Ok(Event::End(_)) => {
                depth = depth.saturating_sub(1);
                if depth <= 1 {
                    top = None;
                }
                continue;
            }
            Ok(Event::Eof) | Err(_) => return None,
            Ok(_) => continue,
        };
        let level = depth;
        if !empty {
            depth += 1;
        }
        let tag = String::from_utf8_lossy(e.name().as_ref()).into_owned();
        let attribute = |key: &str| {
            e.attributes()
                .flatten()
                .find(|a| a.key.as_ref() == key.as_bytes())
                .and_then(|a| a.unescape_value().ok().map(|v| v.into_owned()))
        };
        if level == 1 {
            if !empty && matches!(tag.as_str(), "joint" | "link" | "material") {
                top = Some(format!(
                    "{tag} `{}`",
                    attribute("name").unwrap_or_else(|| "?".into())
                ));
            }
            continue;
        }
        let Some(owner) = top.as_deref().filter(|_| level >= 2) else {
            continue;
        };
        let Some((_, numeric)) = NUMERIC_ATTRIBUTES.iter().find(|(t, _)| *t == tag) else {
            continue;
        };
        for (key, count) in numeric.iter() {
            let Some(value) = attribute(key) else {
                continue;
            };
            let numbers: Vec<&str> = value.split_whitespace().collect();
            let bad = numbers.iter().find(|n| n.parse::<f64>().is_err());
            let what = match bad {
                Some(n) => format!("`{n}` is not a number"),
                None if numbers.len() != *count => {
                    format!("{} numbers where {count} belong", numbers.len())
                }
                None => continue,
            };
            let line = line_at(text, at);
            return Some(format!(
                "line {line}, {owner}, <{tag} {key}=\"{value}\">: {what}"
            ));
        }
    }
}

/// The 1-based line of byte offset `at` in `text`.
fn line_at(text: &str, at: usize) -> usize {
    1 + text.as_bytes()[..at.min(text.len())]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
}

/// Where a URDF stops being well-formed XML: the line of the first syntax
/// error (a mismatched or unclosed tag, a broken attribute), or, for a file
/// that ends early, the element still open at its end. `None` when the XML
/// is well-formed (the file is wrong in another way).
fn locate_bad_xml(text: &str) -> Option<String> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(text);
    // Open elements and the line each opened on.
    let mut open: Vec<(String, usize)> = Vec::new();
    loop {
        let at = usize::try_from(reader.buffer_position()).unwrap_or(usize::MAX);
        match reader.read_event() {
            Ok(Event::Start(e)) => open.push((
                String::from_utf8_lossy(e.name().as_ref()).into_owned(),
                line_at(text, at),
            )),
            Ok(Event::End(_)) => {
                open.pop();
            }
            Ok(Event::Eof) => {
                let (tag, line) = open.last()?;
                return Some(format!(
                    "the file ends at line {} with <{tag}> (line {line}) still open: is it \
                     truncated?",
                    line_at(text, text.trim_end().len())
                ));
            }
            Err(e) => {
                let at = usize::try_from(reader.error_position()).unwrap_or(usize::MAX);
                return Some(format!("line {}: malformed XML: {e}", line_at(text, at)));
            }
            Ok(_) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file cut short, or with a broken tag, is named by line.
    #[test]
    fn a_truncated_or_malformed_file_names_its_line() {
        let whole = "<robot name=\"r\">\n<link name=\"base_link\"/>\n<link name=\"l1\"/>\n\
                     <joint name=\"j1\" type=\"revolute\">\n<parent link=\"base_link\"/>\n\
                     <child link=\"l1\"/>\n<axis xyz=\"0 0 1\"/>\n\
                     <limit lower=\"-3\" upper=\"3\" effort=\"1\" velocity=\"1\"/>\n</joint>\n\
                     </robot>\n";
        // Whole, the file is read (and refused only for its one joint).
        let e = load_urdf_str(whole, "base_link", "l1").unwrap_err();
        assert!(matches!(e, UrdfError::WrongDof { found: 1, .. }), "{e}");
        let cut = &whole[..whole.find("<axis").unwrap()];
        let m = load_urdf_str(cut, "base_link", "l1")
            .unwrap_err()
            .to_string();
        let last_line = cut.lines().count();
        assert!(
            m.contains(&format!("the file ends at line {last_line} with <")),
            "{m}"
        );
        assert!(m.contains("truncated"), "{m}");
        let broken = whole.replacen("</joint>", "</jiont>", 1);
        let m = load_urdf_str(&broken, "base_link", "l1")
            .unwrap_err()
            .to_string();
        let line = 1 + broken[..broken.find("</jiont>").unwrap()]
            .matches('\n')
            .count();
        assert!(m.contains(&format!("line {line}: malformed XML")), "{m}");
    }

    /// Parent links that form a loop (l3 ↔ l4) are refused, not walked forever.
    #[test]
    fn a_loop_of_parent_links_is_an_error_not_a_hang() {
        let joint = |name: &str, parent: &str, child: &str| {
            format!(
                r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
                   <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
                   <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>"#
            )
        };
        let links: String = ["base_link", "l3", "l4", "tool0"]
            .iter()
            .map(|l| format!(r#"<link name="{l}"/>"#))
            .collect();
        let text = format!(
            r#"<robot name="loop">{links}{}{}{}</robot>"#,
            joint("a", "l4", "l3"),
            joint("b", "l3", "l4"),
            joint("c", "l4", "tool0"),
        );
        let e = load_urdf_str(&text, "base_link", "tool0").unwrap_err();
        assert!(matches!(e, UrdfError::NotConnected { .. }), "{e}");
    }

    /// A number that is not one is named by line, joint or link, element and
    /// attribute; `urdf-rs` alone says only "invalid float literal".
    #[test]
    fn a_bad_number_names_its_line_joint_and_attribute() {
        let text = |limit: &str, origin: &str, size: &str| {
            format!(
                "<robot name=\"r\">\n<link name=\"base_link\"><collision><geometry>\
                 <box size=\"{size}\"/></geometry></collision></link>\n<link name=\"l1\"/>\n\
                 <joint name=\"j1\" type=\"revolute\">\n<parent link=\"base_link\"/>\
                 <child link=\"l1\"/>\n<origin xyz=\"{origin}\" rpy=\"0 0 0\"/>\n\
                 <axis xyz=\"0 0 1\"/>\n<limit {limit} effort=\"1\" velocity=\"1\"/>\n</joint>\n</robot>"
            )
        };
        let message = |t: String| match load_urdf_str(&t, "base_link", "l1").unwrap_err() {
            UrdfError::Parse(m) => m,
            other => panic!("{other}"),
        };
        let good_limit = r#"lower="-3" upper="3""#;
        let m = message(text(r#"lower="-3" upper="3e""#, "0 0 0.1", "1 1 1"));
        assert!(
            m.starts_with(r#"line 8, joint `j1`, <limit upper="3e">: `3e` is not a number"#),
            "{m}"
        );
        let m = message(text(good_limit, "0 0", "1 1 1"));
        assert!(
            m.starts_with(r#"line 6, joint `j1`, <origin xyz="0 0">: 2 numbers where 3 belong"#),
            "{m}"
        );
        let m = message(text(good_limit, "0 0 0.1", "1 x 1"));
        assert!(
            m.starts_with(r#"line 2, link `base_link`, <box size="1 x 1">: `x`"#),
            "{m}"
        );
        // With a byte-order mark the lines are the same.
        let m = message(format!(
            "\u{feff}{}",
            text(r#"lower="-3" upper="3e""#, "0 0 0.1", "1 1 1")
        ));
        assert!(
            m.starts_with("line 8, joint `j1`, <limit upper=\"3e\">"),
            "{m}"
        );
        // A block urdf-rs skips is not blamed; the joint after it is.
        let with_gazebo = text(r#"lower="-3" upper="3e""#, "0 0 0.1", "1 1 1").replace(
            "<link name=\"l1\"/>",
            "<link name=\"l1\"/><gazebo><origin xyz=\"a b c\"/></gazebo>",
        );
        let m = message(with_gazebo);
        assert!(
            m.starts_with("line 8, joint `j1`, <limit upper=\"3e\">"),
            "{m}"
        );
        // The same file with good numbers loads as far as its chain.
        let e =
            load_urdf_str(&text(good_limit, "0 0 0.1", "1 1 1"), "base_link", "l1").unwrap_err();
        assert!(matches!(e, UrdfError::WrongDof { found: 1, .. }), "{e}");
    }
}

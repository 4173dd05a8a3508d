//! The parts of SRDF that copa uses: disabled collision pairs, planning groups and named states.

use std::path::Path;

use crate::error::{Result, RobotError};
use crate::model::Robot;

/// A pair of links never checked against each other.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DisabledPair {
    /// One link.
    pub link1: String,
    /// The other link.
    pub link2: String,
    /// Why (`Adjacent`, `Never`, `Default`, ...), as written.
    pub reason: String,
}

/// A named joint configuration of a group.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupState {
    /// The state's name (`ready`, `default`, ...).
    pub name: String,
    /// The group it belongs to.
    pub group: String,
    /// `(joint name, value)` in file order.
    pub values: Vec<(String, f64)>,
}

impl GroupState {
    /// The values of `joints`, in that order, or `None` when one is missing.
    #[must_use]
    pub fn values_of(&self, joints: &[String]) -> Option<Vec<f64>> {
        joints
            .iter()
            .map(|j| self.values.iter().find(|(n, _)| n == j).map(|(_, v)| *v))
            .collect()
    }
}

/// A planning group: its joints (after expanding subgroups) and chains as written.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// The group's name.
    pub name: String,
    /// Joint names listed directly in the group.
    pub joints: Vec<String>,
    /// `(base_link, tip_link)` of each `<chain>` element.
    pub chains: Vec<(String, String)>,
    /// Names of subgroups.
    pub subgroups: Vec<String>,
}

/// A semantic robot description.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Srdf {
    /// The robot's name.
    pub robot: String,
    /// Groups in file order.
    pub groups: Vec<Group>,
    /// Named states in file order.
    pub group_states: Vec<GroupState>,
    /// Pairs excluded from self-collision checking.
    pub disabled_collisions: Vec<DisabledPair>,
}

impl Srdf {
    /// Reads an SRDF file.
    ///
    /// # Errors
    /// [`RobotError::Io`] and the errors of [`Srdf::from_str`].
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| RobotError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_str(&text, &path.display().to_string())
    }

    /// Parses an SRDF document; `source_name` names it in errors.
    ///
    /// # Errors
    /// [`RobotError::Xml`] for malformed XML and [`RobotError::Srdf`] for a missing attribute or a
    /// value that is not a number.
    #[allow(clippy::should_implement_trait)] // it takes a source name as well
    pub fn from_str(text: &str, source_name: &str) -> Result<Self> {
        let doc = roxmltree::Document::parse(text).map_err(|e| {
            let pos = e.pos();
            RobotError::Xml {
                source_name: source_name.to_owned(),
                line: pos.row,
                column: pos.col,
                message: e.to_string(),
            }
        })?;
        let root = doc.root_element();
        let err = |node: roxmltree::Node, message: String| RobotError::Srdf {
            source_name: source_name.to_owned(),
            line: doc.text_pos_at(node.range().start).row,
            message,
        };
        if root.tag_name().name() != "robot" {
            return Err(err(
                root,
                format!(
                    "root element <{}>, expected <robot>",
                    root.tag_name().name()
                ),
            ));
        }
        let attr = |node: roxmltree::Node, name: &str| -> Result<String> {
            node.attribute(name).map(str::to_owned).ok_or_else(|| {
                err(
                    node,
                    format!("<{}> lacks the `{name}` attribute", node.tag_name().name()),
                )
            })
        };
        let mut srdf = Srdf {
            robot: root.attribute("name").unwrap_or_default().to_owned(),
            ..Srdf::default()
        };
        for node in root.children().filter(roxmltree::Node::is_element) {
            match node.tag_name().name() {
                "disable_collisions" => srdf.disabled_collisions.push(DisabledPair {
                    link1: attr(node, "link1")?,
                    link2: attr(node, "link2")?,
                    reason: node.attribute("reason").unwrap_or_default().to_owned(),
                }),
                "group" => {
                    let mut g = Group {
                        name: attr(node, "name")?,
                        joints: Vec::new(),
                        chains: Vec::new(),
                        subgroups: Vec::new(),
                    };
                    for c in node.children().filter(roxmltree::Node::is_element) {
                        match c.tag_name().name() {
                            "joint" => g.joints.push(attr(c, "name")?),
                            "chain" => g.chains.push((attr(c, "base_link")?, attr(c, "tip_link")?)),
                            "group" => g.subgroups.push(attr(c, "name")?),
                            _ => {}
                        }
                    }
                    srdf.groups.push(g);
                }
                "group_state" => {
                    let mut s = GroupState {
                        name: attr(node, "name")?,
                        group: attr(node, "group")?,
                        values: Vec::new(),
                    };
                    for c in node.children().filter(|c| c.has_tag_name("joint")) {
                        let name = attr(c, "name")?;
                        let text = attr(c, "value")?;
                        let value: f64 = text
                            .trim()
                            .parse()
                            .ok()
                            .filter(|v: &f64| v.is_finite())
                            .ok_or_else(|| {
                            err(c, format!("joint `{name}`: value {text:?} is not a number"))
                        })?;
                        s.values.push((name, value));
                    }
                    srdf.group_states.push(s);
                }
                _ => {}
            }
        }
        Ok(srdf)
    }

    /// The named state `name`, if present.
    #[must_use]
    pub fn state(&self, name: &str) -> Option<&GroupState> {
        self.group_states.iter().find(|s| s.name == name)
    }

    /// Checks that every link and joint the SRDF names exists in `robot`.
    ///
    /// # Errors
    /// [`RobotError::Srdf`] naming the first unknown link or joint.
    pub fn validate(&self, robot: &Robot) -> Result<()> {
        let bad = |message: String| RobotError::Srdf {
            source_name: robot.source_name().to_owned(),
            line: 0,
            message,
        };
        for d in &self.disabled_collisions {
            for l in [&d.link1, &d.link2] {
                if robot.link_index(l).is_err() {
                    return Err(bad(format!("disable_collisions names unknown link `{l}`")));
                }
            }
        }
        for s in &self.group_states {
            for (j, _) in &s.values {
                if robot.joint_index(j).is_none() {
                    return Err(bad(format!(
                        "group_state `{}` names unknown joint `{j}`",
                        s.name
                    )));
                }
            }
        }
        Ok(())
    }
}

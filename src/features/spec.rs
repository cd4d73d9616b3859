//! Observation features described as data: named inputs (a topic and its message type) and an
//! ordered list of terms (odometry fields, joints by name and field, the track-relative frame
//! of a car), each optionally normalised. The three tasks are presets of it
//! (`config::node::FeaturesConfig`), and a new robot is a YAML list of them (docs/ROBOTS.md).
//!
//! [`TermSpec`] is what a config says; [`FeatureSpec::resolve`] checks it against the inputs
//! and the robot description once (names, types, widths), so that computing an observation
//! ([`FeatureSpec::observation`]) only reads messages. Every value is checked: a non-finite
//! value, a wrong array length or a missing or unknown joint is a [`FeatureError`] naming the
//! topic and field. The hand-written task features (`pointmaze`, `kitchen`, `car`) stay as the
//! reference the presets are tested against, value for value.

use super::FeatureError;
use super::car::{CarFeatures, Track};
use crate::msgs::{JointState, Odometry};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// The message type of an input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputType {
    /// nav_msgs/msg/Odometry.
    Odometry,
    /// sensor_msgs/msg/JointState.
    JointState,
    /// nav_msgs/msg/Path (a track or route; latched).
    Path,
}

impl InputType {
    /// The ROS 2 type name.
    pub fn ros_name(self) -> &'static str {
        match self {
            Self::Odometry => "nav_msgs/msg/Odometry",
            Self::JointState => "sensor_msgs/msg/JointState",
            Self::Path => "nav_msgs/msg/Path",
        }
    }
}

/// Which JointState array a joints term reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointField {
    Position,
    Velocity,
    Effort,
}

impl JointField {
    fn name(self) -> &'static str {
        match self {
            Self::Position => "position",
            Self::Velocity => "velocity",
            Self::Effort => "effort",
        }
    }

    fn of(self, m: &JointState) -> &[f64] {
        match self {
            Self::Position => &m.position,
            Self::Velocity => &m.velocity,
            Self::Effort => &m.effort,
        }
    }
}

/// The joints a joints term reads, in observation order: `urdf` (the robot description's
/// movable joints, in its order) or a list of names.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum JointNames {
    /// `urdf`.
    Keyword(String),
    /// The names.
    List(Vec<String>),
}

/// What a joints term does with a joint the message has but the term does not list.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OtherJoints {
    /// Reject the message: robot and config disagree about the robot (the default).
    #[default]
    Error,
    /// Ignore it (a message that also carries joints another controller owns).
    Ignore,
}

/// `(value - mean) / std` per dimension; one value applies to every dimension.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalize {
    #[serde(default)]
    pub mean: Vec<f64>,
    #[serde(default)]
    pub std: Vec<f64>,
}

/// One term of the observation, as a config writes it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum TermSpec {
    /// Numeric fields of an Odometry input, by their ROS path (`pose.pose.position.x`,
    /// `pose.pose.orientation.w`, `twist.twist.angular.z`, ...).
    Odometry {
        input: String,
        fields: Vec<String>,
        #[serde(default)]
        normalize: Option<Normalize>,
    },
    /// One array (position, velocity or effort) of a JointState input, joints matched by name.
    Joints {
        input: String,
        field: JointField,
        names: JointNames,
        #[serde(default)]
        others: OtherJoints,
        #[serde(default)]
        normalize: Option<Normalize>,
    },
    /// A car on a track (CarRacing's 6 + 2 lookahead values): signed distance to the edges,
    /// heading error, body-frame velocities and yaw rate from an Odometry input, and the next
    /// centre-line points in the car's frame from a latched Path input.
    TrackFrame {
        odom: String,
        track: String,
        half_width: f64,
        lookahead: usize,
        #[serde(default = "one")]
        stride: usize,
    },
}

fn one() -> usize {
    1
}

/// The Odometry fields a term may read.
const ODOM_FIELDS: [&str; 13] = [
    "pose.pose.position.x",
    "pose.pose.position.y",
    "pose.pose.position.z",
    "pose.pose.orientation.x",
    "pose.pose.orientation.y",
    "pose.pose.orientation.z",
    "pose.pose.orientation.w",
    "twist.twist.linear.x",
    "twist.twist.linear.y",
    "twist.twist.linear.z",
    "twist.twist.angular.x",
    "twist.twist.angular.y",
    "twist.twist.angular.z",
];

/// Field `i` of [`ODOM_FIELDS`].
fn odom_field(m: &Odometry, i: usize) -> f64 {
    let (p, t) = (&m.pose.pose, &m.twist.twist);
    match i {
        0 => p.position.x,
        1 => p.position.y,
        2 => p.position.z,
        3 => p.orientation.x,
        4 => p.orientation.y,
        5 => p.orientation.z,
        6 => p.orientation.w,
        7 => t.linear.x,
        8 => t.linear.y,
        9 => t.linear.z,
        10 => t.angular.x,
        11 => t.angular.y,
        _ => t.angular.z,
    }
}

/// A message of an input, as the observation reads it (a Path input as its [`Track`]).
#[derive(Clone, Copy, Debug)]
pub enum InputRef<'a> {
    Odometry(&'a Odometry),
    JointState(&'a JointState),
    Track(&'a Track),
}

/// A message of an input, owned (a Path input as its [`Track`]). Held once per input (a latched
/// message, a bag's newest), so its size does not matter.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Value {
    Odometry(Odometry),
    JointState(JointState),
    Track(Track),
}

impl Value {
    /// The message as an observation reads it.
    pub fn as_ref(&self) -> InputRef<'_> {
        match self {
            Self::Odometry(m) => InputRef::Odometry(m),
            Self::JointState(m) => InputRef::JointState(m),
            Self::Track(t) => InputRef::Track(t),
        }
    }
}

/// An input as [`FeatureSpec::resolve`] sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct InputInfo {
    pub name: String,
    pub kind: InputType,
}

#[derive(Clone, Debug)]
enum Term {
    Odometry {
        input: usize,
        fields: Vec<usize>,
        normalize: Option<(Vec<f64>, Vec<f64>)>,
    },
    Joints {
        input: usize,
        field: JointField,
        names: Vec<String>,
        others: OtherJoints,
        normalize: Option<(Vec<f64>, Vec<f64>)>,
    },
    TrackFrame {
        odom: usize,
        track: usize,
        car: CarFeatures,
    },
}

impl Term {
    fn dim(&self) -> usize {
        match self {
            Self::Odometry { fields, .. } => fields.len(),
            Self::Joints { names, .. } => names.len(),
            Self::TrackFrame { car, .. } => car.dim(),
        }
    }
}

/// Resolved features: which inputs an observation reads and how.
#[derive(Clone, Debug)]
pub struct FeatureSpec {
    inputs: Vec<InputInfo>,
    terms: Vec<Term>,
}

impl FeatureSpec {
    /// Checks `terms` against `inputs` (names and types) and resolves `urdf` joint lists to
    /// `robot_joints` (`None`: no robot description); every error names the term and the value.
    pub fn resolve(
        inputs: &[InputInfo],
        terms: &[TermSpec],
        robot_joints: Option<&[String]>,
    ) -> Result<Self, String> {
        let mut seen = HashMap::new();
        for (i, input) in inputs.iter().enumerate() {
            if seen.insert(input.name.as_str(), i).is_some() {
                return Err(format!("input {:?} is named twice", input.name));
            }
        }
        let find = |k: usize, name: &str, want: InputType| -> Result<usize, String> {
            let &i = seen.get(name).ok_or_else(|| {
                format!(
                    "observation term {k}: no input named {name:?} (inputs: {})",
                    inputs
                        .iter()
                        .map(|i| i.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })?;
            if inputs[i].kind != want {
                return Err(format!(
                    "observation term {k}: input {name:?} is {:?}, this term reads {want:?}",
                    inputs[i].kind
                ));
            }
            Ok(i)
        };
        let normalize = |k: usize, n: &Option<Normalize>, dim: usize| match n {
            None => Ok(None),
            Some(n) => {
                let widen = |what: &str, v: &[f64], default: f64| -> Result<Vec<f64>, String> {
                    match v.len() {
                        0 => Ok(vec![default; dim]),
                        1 => Ok(vec![v[0]; dim]),
                        l if l == dim => Ok(v.to_vec()),
                        l => Err(format!(
                            "observation term {k}: normalize.{what} has {l} values for {dim}"
                        )),
                    }
                };
                let mean = widen("mean", &n.mean, 0.0)?;
                let std = widen("std", &n.std, 1.0)?;
                if let Some(s) = std.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
                    return Err(format!(
                        "observation term {k}: normalize.std must be finite and positive, not {s}"
                    ));
                }
                if mean.iter().any(|m| !m.is_finite()) {
                    return Err(format!(
                        "observation term {k}: normalize.mean must be finite"
                    ));
                }
                Ok(Some((mean, std)))
            }
        };
        let mut out = Vec::with_capacity(terms.len());
        for (k, t) in terms.iter().enumerate() {
            out.push(match t {
                TermSpec::Odometry {
                    input,
                    fields,
                    normalize: n,
                } => {
                    let input = find(k, input, InputType::Odometry)?;
                    let fields = fields
                        .iter()
                        .map(|f| {
                            ODOM_FIELDS.iter().position(|g| g == f).ok_or_else(|| {
                                format!(
                                    "observation term {k}: Odometry has no field {f:?} (fields: {})",
                                    ODOM_FIELDS.join(", ")
                                )
                            })
                        })
                        .collect::<Result<Vec<_>, _>>()?;
                    if fields.is_empty() {
                        return Err(format!("observation term {k}: no fields"));
                    }
                    let normalize = normalize(k, n, fields.len())?;
                    Term::Odometry {
                        input,
                        fields,
                        normalize,
                    }
                }
                TermSpec::Joints {
                    input,
                    field,
                    names,
                    others,
                    normalize: n,
                } => {
                    let input = find(k, input, InputType::JointState)?;
                    let names = match names {
                        JointNames::Keyword(w) if w == "urdf" => robot_joints
                            .ok_or_else(|| {
                                format!(
                                    "observation term {k}: names: urdf needs the robot \
                                     description (node.command.urdf)"
                                )
                            })?
                            .to_vec(),
                        JointNames::Keyword(w) => {
                            return Err(format!(
                                "observation term {k}: names is `urdf` or a list of joint names, not {w:?}"
                            ));
                        }
                        JointNames::List(l) => l.clone(),
                    };
                    if names.is_empty() {
                        return Err(format!("observation term {k}: no joints"));
                    }
                    let mut unique = std::collections::HashSet::new();
                    if let Some(d) = names.iter().find(|n| !unique.insert(n.as_str())) {
                        return Err(format!("observation term {k}: joint {d:?} is listed twice"));
                    }
                    let normalize = normalize(k, n, names.len())?;
                    Term::Joints {
                        input,
                        field: *field,
                        names,
                        others: *others,
                        normalize,
                    }
                }
                TermSpec::TrackFrame {
                    odom,
                    track,
                    half_width,
                    lookahead,
                    stride,
                } => {
                    if !(half_width.is_finite() && *half_width > 0.0) || *stride == 0 {
                        return Err(format!(
                            "observation term {k}: track_frame needs half_width > 0 and stride >= 1"
                        ));
                    }
                    Term::TrackFrame {
                        odom: find(k, odom, InputType::Odometry)?,
                        track: find(k, track, InputType::Path)?,
                        car: CarFeatures {
                            half_width: *half_width,
                            lookahead: *lookahead,
                            stride: *stride,
                        },
                    }
                }
            });
        }
        if out.is_empty() {
            return Err("the observation has no terms".into());
        }
        Ok(Self {
            inputs: inputs.to_vec(),
            terms: out,
        })
    }

    /// Width of the observation vector.
    pub fn dim(&self) -> usize {
        self.terms.iter().map(Term::dim).sum()
    }

    /// The joints the terms read from input `input`, in the order they first appear.
    pub fn joint_names(&self, input: usize) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for t in &self.terms {
            if let Term::Joints {
                input: i, names, ..
            } = t
                && *i == input
            {
                for n in names {
                    if !out.contains(n) {
                        out.push(n.clone());
                    }
                }
            }
        }
        out
    }

    /// The inputs, in the order [`Self::observation`] takes their messages.
    pub fn inputs(&self) -> &[InputInfo] {
        &self.inputs
    }

    /// The observation from one message of each input (`None`: none yet), `topics[i]` naming
    /// input `i` in errors.
    ///
    /// # Shapes
    /// `topics`, `messages`: `[inputs]`; returns `[self.dim()]`
    pub fn observation(
        &self,
        topics: &[&str],
        messages: &[Option<InputRef<'_>>],
    ) -> Result<Vec<f64>, FeatureError> {
        let topic = |i: usize| topics.get(i).copied().unwrap_or("?");
        let missing = |i: usize| FeatureError::Invalid {
            topic: topic(i).to_string(),
            reason: "no message yet".into(),
        };
        let wrong = |i: usize| FeatureError::Invalid {
            topic: topic(i).to_string(),
            reason: format!("not a {}", self.inputs[i].kind.ros_name()),
        };
        let odom = |i: usize| match messages.get(i).copied().flatten() {
            Some(InputRef::Odometry(m)) => Ok(m),
            Some(_) => Err(wrong(i)),
            None => Err(missing(i)),
        };
        let mut obs = Vec::with_capacity(self.dim());
        for term in &self.terms {
            let start = obs.len();
            let norm = match term {
                Term::Odometry {
                    input,
                    fields,
                    normalize,
                } => {
                    let m = odom(*input)?;
                    for &f in fields {
                        let value = odom_field(m, f);
                        if !value.is_finite() {
                            return Err(FeatureError::NonFinite {
                                topic: topic(*input).to_string(),
                                field: ODOM_FIELDS[f].to_string(),
                                value,
                            });
                        }
                        obs.push(value);
                    }
                    normalize
                }
                Term::Joints {
                    input,
                    field,
                    names,
                    others,
                    normalize,
                } => {
                    let m = match messages.get(*input).copied().flatten() {
                        Some(InputRef::JointState(m)) => m,
                        Some(_) => return Err(wrong(*input)),
                        None => return Err(missing(*input)),
                    };
                    joints(topic(*input), m, *field, names, *others, &mut obs)?;
                    normalize
                }
                Term::TrackFrame {
                    odom: o,
                    track,
                    car,
                } => {
                    let m = odom(*o)?;
                    let t = match messages.get(*track).copied().flatten() {
                        Some(InputRef::Track(t)) => t,
                        Some(_) => return Err(wrong(*track)),
                        None => return Err(missing(*track)),
                    };
                    obs.extend(car.observation(topic(*o), m, t)?);
                    &None
                }
            };
            if let Some((mean, std)) = norm {
                for (x, (m, s)) in obs[start..].iter_mut().zip(mean.iter().zip(std)) {
                    *x = (*x - m) / s;
                }
            }
        }
        Ok(obs)
    }
}

/// Appends `field` of `names` from `m`, matched by name (every listed joint must be there).
fn joints(
    topic: &str,
    m: &JointState,
    field: JointField,
    names: &[String],
    others: OtherJoints,
    obs: &mut Vec<f64>,
) -> Result<(), FeatureError> {
    let values = field.of(m);
    if values.len() != m.name.len() {
        return Err(FeatureError::WrongLength {
            topic: topic.to_string(),
            field: field.name().to_string(),
            got: values.len(),
            expected: m.name.len(),
        });
    }
    let mut index: HashMap<&str, usize> = HashMap::with_capacity(m.name.len());
    for (i, name) in m.name.iter().enumerate() {
        if index.insert(name.as_str(), i).is_some() {
            return Err(FeatureError::Invalid {
                topic: topic.to_string(),
                reason: format!("joint {name:?} appears twice"),
            });
        }
        if others == OtherJoints::Error && !names.iter().any(|j| j == name) {
            return Err(FeatureError::UnknownJoint {
                topic: topic.to_string(),
                joint: name.clone(),
            });
        }
    }
    for joint in names {
        let &i = index
            .get(joint.as_str())
            .ok_or_else(|| FeatureError::MissingJoint {
                topic: topic.to_string(),
                joint: joint.clone(),
            })?;
        let value = values[i];
        if !value.is_finite() {
            return Err(FeatureError::NonFinite {
                topic: topic.to_string(),
                field: format!("{} of {joint}", field.name()),
                value,
            });
        }
        obs.push(value);
    }
    Ok(())
}

#[cfg(test)]
mod tests;
